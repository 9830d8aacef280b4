"""Photo room: image decoding (orientation, bit depth, EXR, alpha) and annotation files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from testdata import DATA

from exporter.errors import InputError
from exporter.photo import keypoints as kpt
from exporter.photo.annotations import (
    load_subject,
    read_annotations,
    subject_json,
    subject_to_dict,
)
from exporter.photo.image import (
    Photo,
    downscaled,
    meaningful_alpha,
    read_mask,
    read_photo,
    shrunk_mask,
)
from exporter.photo.subject import Subject
from exporter.png import encode_png


def _write(path: Path, pixels: np.ndarray, fmt=oiio.UINT8, attrs: dict | None = None) -> Path:
    h, w = pixels.shape[:2]
    c = 1 if pixels.ndim == 2 else pixels.shape[2]
    spec = oiio.ImageSpec(w, h, c, fmt)
    for k, v in (attrs or {}).items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(np.ascontiguousarray(pixels.reshape(h, w, c)))
    out.close()
    return path


def _ramp(h=40, w=60) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 4, y * 6, (x + y) * 2], axis=2).astype(np.uint8)


def test_exif_orientation_is_applied(tmp_path):
    img = _ramp()
    plain = read_photo(_write(tmp_path / "a.jpg", img)).image
    rotated = read_photo(_write(tmp_path / "b.jpg", img, attrs={"Orientation": 6}))
    assert rotated.orientation == 6
    assert rotated.image.shape == (60, 40, 3)  # 90° clockwise: width and height swap
    assert np.abs(rotated.image.astype(int) - np.rot90(plain, -1)).mean() < 2


def test_16bit_png_and_tiff_become_8bit(tmp_path):
    img16 = (_ramp().astype(np.uint16) * 257).astype(np.uint16)
    for name in ("a.png", "a.tif"):
        got = read_photo(_write(tmp_path / name, img16, oiio.UINT16)).image
        assert got.dtype == np.uint8
        np.testing.assert_array_equal(got, _ramp())


def test_exr_linear_is_encoded_to_srgb(tmp_path):
    lin = np.full((8, 8, 3), 0.214041, np.float32)  # sRGB 0.5
    got = read_photo(_write(tmp_path / "a.exr", lin, oiio.HALF)).image
    assert np.all(np.abs(got.astype(int) - 128) <= 1)


def test_grey_and_rgba_alpha(tmp_path):
    grey = read_photo(_write(tmp_path / "g.png", _ramp()[..., 0])).image
    assert grey.shape == (40, 60, 3)
    rgba = np.zeros((40, 60, 4), np.uint8)
    rgba[..., :3] = 200
    rgba[10:30, 20:40, 3] = 255
    photo = read_photo(_write(tmp_path / "a.png", rgba))
    assert meaningful_alpha(photo.alpha)
    assert (photo.alpha >= 0.5).sum() == 20 * 20
    assert photo.image[15, 25].tolist() == [200, 200, 200]  # unpremultiplied colour
    assert not meaningful_alpha(np.ones((10, 10), np.float32))


def test_bad_images_raise_input_error(tmp_path):
    text = tmp_path / "notes.jpg"
    text.write_text("this is not a picture\n")
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    # a PNG whose header says 0 x 0 pixels
    zero = tmp_path / "zero.png"
    zero.write_bytes(
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x00\x00\x00\x00\x00\x08\x02\x00\x00\x00"
        b"\x00\x00\x00\x00\x00\x00\x00\x00IEND\xaeB`\x82"
    )
    for path, words in (
        (text, "cannot be read"),
        (empty, "empty file"),
        (zero, "zero.png"),
        (tmp_path / "missing.png", "does not exist"),
    ):
        with pytest.raises(InputError, match=words):
            read_photo(path)


def test_read_mask_resizes_same_aspect_and_rejects_other(tmp_path):
    m = np.zeros((20, 30), np.uint8)
    m[5:15, 10:20] = 255
    path = _write(tmp_path / "m.png", m)
    big = read_mask(path, (60, 40))
    assert big.shape == (40, 60) and big.sum() == 20 * 20
    with pytest.raises(InputError, match="size"):
        read_mask(path, (50, 50))


def test_8bit_masks_threshold_as_their_float_values(tmp_path):
    """8-bit masks are read as bytes: a grey level is in from 128 (0.502), an RGB pixel from
    a channel sum of 383 (mean 0.5007), an alpha channel from 128, as their floats were."""
    grey = np.array([[127, 128, 0, 255]], np.uint8)
    np.testing.assert_array_equal(read_mask(_write(tmp_path / "g.png", grey), (4, 1)), grey >= 128)
    rgb = np.array([[[127, 128, 127], [128, 127, 128], [0, 0, 0], [255, 255, 255]]], np.uint8)
    want = rgb.astype(np.float32).mean(axis=2) / 255 >= 0.5
    assert want.tolist() == [[False, True, False, True]]
    np.testing.assert_array_equal(read_mask(_write(tmp_path / "c.png", rgb), (4, 1)), want)
    rgba = np.zeros((10, 10, 4), np.uint8)
    rgba[..., 3] = 0
    rgba[2:8, 2:8, 3] = 128
    rgba[5, 5, 3] = 127
    got = read_mask(_write(tmp_path / "a.png", rgba), (10, 10))
    assert got.sum() == 35 and not got[5, 5]


def test_downscaled_copy_maps_points_by_the_factor():
    """A photo and its mask shrink together: a feature at (x, y) full-resolution pixels is at
    (x, y) * factor in the copy, and the mask keeps the pixels it covers at least half."""
    h, w, f = 900, 600, 0.3
    image = np.zeros((h, w, 3), np.uint8)
    image[300:600, 200:400] = 255
    mask = image[..., 0] > 0
    small = downscaled(Photo(image, None, "p"), f)
    assert small.size == (round(w * f), round(h * f))
    ys, xs = np.nonzero(small.image[..., 0] >= 128)
    assert (xs.min(), xs.max() + 1, ys.min(), ys.max() + 1) == (60, 120, 90, 180)
    np.testing.assert_array_equal(shrunk_mask(mask, f), small.image[..., 0] >= 128)


def _subject(w=320, h=480) -> Subject:
    rng = np.random.default_rng(1)
    kp = kpt.empty()
    kp[:, 0] = rng.uniform(0, w, kpt.K)
    kp[:, 1] = rng.uniform(0, h, kpt.K)
    kp[:, 2] = rng.uniform(0.2, 1.0, kpt.K)
    kp[kpt.INDEX["left_heel"]] = 0  # one missing keypoint
    mask = np.zeros((h, w), bool)
    mask[50:400, 100:200] = True
    return Subject(np.zeros((h, w, 3), np.uint8), mask, kp, "test", ("a warning",))


def test_subject_json_round_trip(tmp_path):
    sub = _subject()
    photo = tmp_path / "photo.png"
    photo.write_bytes(encode_png(sub.image))
    (tmp_path / "mask.png").write_bytes(encode_png(sub.mask))
    (tmp_path / "subject.json").write_text(subject_json(sub, "photo.png", "mask.png"))
    ann = read_annotations(tmp_path / "subject.json", sub.size)
    np.testing.assert_allclose(ann.keypoints, sub.keypoints, atol=1e-3)
    assert ann.mask_path == tmp_path / "mask.png"
    back = load_subject(tmp_path / "subject.json")
    np.testing.assert_array_equal(back.mask, sub.mask)
    np.testing.assert_allclose(back.keypoints, sub.keypoints, atol=1e-3)
    assert back.warnings == sub.warnings
    # annotations made on a half-size copy are scaled to the photo
    half = read_annotations(tmp_path / "subject.json", (sub.size[0] * 2, sub.size[1] * 2))
    np.testing.assert_allclose(half.keypoints[:, :2], sub.keypoints[:, :2] * 2, atol=2e-3)


def test_subject_schema_is_enforced(tmp_path):
    doc = subject_to_dict(_subject(), None, None)
    doc["keypoints"]["tail"] = [1, 2, 1]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="not a valid subject file"):
        read_annotations(bad)
    doc = subject_to_dict(_subject(), None, None)
    doc["version"] = 7
    bad.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="version"):
        read_annotations(bad)


@pytest.mark.parametrize(
    ("folder", "original"),
    [
        ("photos/coco_000000000785_skier", "annotation_coco.json"),
        ("photos/mpii_060754485_man_by_truck", "annotation_mpii.json"),
        ("drawings/ad_char1", "char_cfg.yaml"),
        ("drawings/ad_char3", "char_cfg.yaml"),
    ],
)
def test_original_annotation_files_match_shipped_keypoints(folder, original):
    d = DATA / folder
    a = read_annotations(d / "keypoints.json")
    b = read_annotations(d / original)
    assert a.layout == b.layout
    np.testing.assert_allclose(a.keypoints, b.keypoints, atol=1e-4)
    assert (a.keypoints[:, 2] > 0).sum() >= 14


def test_shipped_keypoint_files_map_to_canonical_names():
    mpii = read_annotations(DATA / "photos/mpii_060754485_man_by_truck/keypoints.json").keypoints
    assert mpii[kpt.INDEX["head_top"]].tolist()[:2] == pytest.approx([591.3663, 117.4341])
    assert mpii[kpt.INDEX["mid_hip"]].tolist()[:2] == [709.0, 429.0]  # pelvis
    assert mpii[kpt.INDEX["nose"], 2] == 0  # MPII has no face points
    ad = read_annotations(DATA / "drawings/ad_char2/keypoints.json").keypoints
    assert ad[kpt.INDEX["right_wrist"]].tolist()[:2] == [21.0, 150.0]  # right_hand
    assert ad[kpt.INDEX["left_ankle"]].tolist()[:2] == [199.0, 380.0]  # left_foot
    coco = read_annotations(DATA / "photos/pixabay_businessman_suit/keypoints.json").keypoints
    ls, rs = coco[kpt.INDEX["left_shoulder"]], coco[kpt.INDEX["right_shoulder"]]
    np.testing.assert_allclose(coco[kpt.INDEX["neck"], :2], (ls[:2] + rs[:2]) / 2)


def _inverse(kp: np.ndarray, layout: str) -> np.ndarray:
    """Canonical keypoints written in a foreign layout's order (for round trips)."""
    names = kpt.LAYOUT_NAMES[layout]
    renames = kpt._RENAMES[layout]
    out = np.zeros((len(names), 3))
    for i, n in enumerate(names):
        if n in renames:
            out[i] = kp[kpt.INDEX[renames[n]]]
    return out


def test_openpose_body25_round_trip(tmp_path):
    kp = _subject().keypoints
    values = _inverse(kp, "body25")
    doc = {"version": 1.3, "people": [{"pose_keypoints_2d": values.ravel().tolist()}]}
    path = tmp_path / "openpose.json"
    path.write_text(json.dumps(doc))
    got = read_annotations(path)
    assert got.layout == "body25"
    mapped = [kpt.INDEX[n] for n in set(kpt._RENAMES["body25"].values())]
    np.testing.assert_allclose(got.keypoints[mapped], kp[mapped], atol=1e-4)
    doc["people"][0]["pose_keypoints_2d"] = values[:18].ravel().tolist()  # COCO-18 model
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="BODY_25"):
        read_annotations(path)


def test_mediapipe33_normalised_round_trip(tmp_path):
    kp = _subject().keypoints
    w, h = 320, 480
    values = _inverse(kp, "mediapipe33")
    marks = [{"x": x / w, "y": y / h, "z": 0.0, "visibility": c} for x, y, c in values]
    path = tmp_path / "mp.json"
    path.write_text(json.dumps({"landmarks": marks}))
    got = read_annotations(path, (w, h))
    mapped = [kpt.INDEX[n] for n in set(kpt._RENAMES["mediapipe33"].values())]
    np.testing.assert_allclose(got.keypoints[mapped], kp[mapped], atol=1e-3)


def test_coco_visibility_and_unknown_layouts(tmp_path):
    values = np.zeros((17, 3))
    values[:, :2] = np.arange(34).reshape(17, 2)
    values[:, 2] = 2
    values[3, 2] = 0
    values[4, 2] = 1
    path = tmp_path / "coco.json"
    path.write_text(json.dumps({"annotations": [{"keypoints": values.ravel().tolist()}]}))
    kp = read_annotations(path).keypoints
    assert kp[3, 2] == 0 and kp[4, 2] == 0.5 and kp[0, 2] == 1.0
    path.write_text(json.dumps({"something": "else"}))
    with pytest.raises(InputError, match="not recognised"):
        read_annotations(path)
    path.write_text("{not json")
    with pytest.raises(InputError, match="cannot be parsed"):
        read_annotations(path)
    path.write_text(json.dumps({"format": "coco17", "joints": {"tail": [1, 2]}}))
    with pytest.raises(InputError, match="not part of the coco17"):
        read_annotations(path)


def test_multi_person_files_pick_the_largest_or_the_asked_one(tmp_path):
    a = np.zeros((17, 3))
    a[:, :2] = 10
    a[:, 2] = 2
    b = a.copy()
    b[:, :2] = 200
    doc = {
        "annotations": [
            {"keypoints": a.ravel().tolist(), "area": 100.0, "num_keypoints": 17},
            {"keypoints": b.ravel().tolist(), "area": 900.0, "num_keypoints": 17},
        ]
    }
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(doc))
    assert read_annotations(path).keypoints[0, 0] == 200  # largest
    assert read_annotations(path, person=1).keypoints[0, 0] == 10
    with pytest.raises(InputError, match="--person 3"):
        read_annotations(path, person=3)


def test_8bit_photos_read_as_their_bytes(tmp_path):
    """8-bit RGB and grey photos without alpha come back byte for byte (read as bytes, the
    values the float round trip gives)."""
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    grey = rng.integers(0, 256, (20, 30), dtype=np.uint8)
    np.testing.assert_array_equal(read_photo(_write(tmp_path / "rgb.png", rgb)).image, rgb)
    got = read_photo(_write(tmp_path / "grey.png", grey)).image
    np.testing.assert_array_equal(got, np.repeat(grey[..., None], 3, axis=2))


def test_an_image_encoded_by_two_threads_at_once_is_encoded_once(monkeypatch):
    import threading
    import time

    import exporter.png as png

    calls = []
    encode = png._encode

    def slow(img):
        calls.append(1)
        time.sleep(0.2)
        return encode(img)

    monkeypatch.setattr(png, "_encode", slow)
    image = np.random.default_rng(9).integers(0, 256, (64, 48, 3), dtype=np.uint8)
    out: list[bytes] = []
    threads = [threading.Thread(target=lambda: out.append(encode_png(image))) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len(set(out)) == 1 and len(out) == 3
    assert not png._ENCODING
