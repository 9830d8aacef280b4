"""Photo room on real data: mask IoU, keypoint error, bad inputs, the `analyze` command."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from testdata import DATA

from exporter.cli import main
from exporter.errors import InputError, OperatingRangeError, UsageError
from exporter.photo import keypoints as kpt
from exporter.photo.analyze import analyze, analyze_photo
from exporter.photo.annotations import read_annotations
from exporter.photo.image import Photo, read_mask, read_photo
from exporter.photo.mask import iou

ITEMS = sorted(p.parent for p in DATA.glob("*/*/image.*"))
PHOTOS = [d for d in ITEMS if d.parent.name == "photos"]
WITH_MASK = [d for d in ITEMS if (d / "mask.png").exists()]
WITH_KEYPOINTS = [d for d in PHOTOS if (d / "keypoints.json").exists()]


def _image(d: Path) -> Path:
    return next(d.glob("image.*"))


@functools.cache
def _analysis(d: Path, with_annotations: bool):
    ann = d / "keypoints.json" if with_annotations else None
    return analyze(_image(d), annotations=ann)


def _uses_annotations(d: Path) -> bool:
    """Shipped annotations where given; drawings always need them (no detector sees them)."""
    return d.parent.name == "drawings" or (d / "keypoints.json").exists()


def test_data_is_there():
    assert len(PHOTOS) >= 5 and len(WITH_MASK) >= 5


@pytest.mark.parametrize("d", WITH_MASK, ids=lambda d: d.name)
def test_refined_mask_matches_shipped_mask(d):
    result = _analysis(d, _uses_annotations(d))
    shipped = read_mask(d / "mask.png", result.subject.size)
    score = iou(result.subject.mask, shipped)
    print(f"\n{d.name}: mask IoU {score:.3f} ({result.mask_source})")
    assert score >= 0.9


@pytest.mark.parametrize(
    "d", [d for d in PHOTOS if (d / "mask.png").exists()], ids=lambda d: d.name
)
def test_automatic_mask_on_photos_matches_shipped_mask(d):
    """Without any annotations the detector's refined mask alone reaches the bar."""
    result = _analysis(d, False)
    score = iou(result.subject.mask, read_mask(d / "mask.png", result.subject.size))
    print(f"\n{d.name}: automatic mask IoU {score:.3f} ({result.mask_source})")
    assert score >= 0.9


def test_detector_mask_on_a_cut_out_render_without_its_alpha():
    """The woman render ships an alpha channel; hiding it exercises the detector + GrabCut."""
    d = DATA / "photos" / "pixabay_woman_standing_render"
    photo = read_photo(_image(d))
    opaque = Photo(photo.image, None, photo.path)
    result = analyze_photo(opaque)
    score = iou(result.subject.mask, read_mask(d / "mask.png", photo.size))
    print(f"\n{d.name} (alpha ignored): mask IoU {score:.3f} ({result.mask_source})")
    assert result.mask_source.endswith("GrabCut")
    assert score >= 0.9


@pytest.mark.parametrize("d", WITH_KEYPOINTS, ids=lambda d: d.name)
def test_detected_keypoints_near_shipped_keypoints(d):
    result = _analysis(d, False)
    assert result.keypoint_source == "mediapipe-pose-full"
    ref = read_annotations(d / "keypoints.json", result.subject.size).keypoints
    got = result.subject.keypoints
    # neck/head_top are derived differently per layout (MPII thorax, estimated head top)
    comparable = np.ones(kpt.K, bool)
    comparable[[kpt.INDEX["neck"], kpt.INDEX["head_top"]]] = False
    both = comparable & (ref[:, 2] > 0) & (got[:, 2] > 0)
    err = np.hypot(*(ref[both, :2] - got[both, :2]).T)
    height = kpt.person_height(ref)
    pct = 100 * err / height
    print(
        f"\n{d.name}: keypoint error mean {pct.mean():.2f} % / max {pct.max():.2f} % of "
        f"{height:.0f} px height over {both.sum()} points"
    )
    assert both.sum() >= 12
    assert pct.mean() < 5.0
    assert np.median(pct) < 5.0


@pytest.mark.parametrize("d", ITEMS, ids=lambda d: d.name)
def test_every_item_analyses_to_a_valid_subject(d):
    result = _analysis(d, _uses_annotations(d))
    s = result.subject
    assert s.mask.shape == s.image.shape[:2] and s.mask.any()
    assert s.keypoints.shape == (kpt.K, 3)
    for name in ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "neck", "mid_hip"):
        assert s.keypoint(name)[2] > 0, name
    assert s.keypoint("head_top")[2] > 0  # estimated when the layout lacks it
    # the head top sits above the neck and inside (or on) the mask
    assert s.keypoint("head_top")[1] < s.keypoint("neck")[1]
    x, y = s.keypoint("head_top")[:2].astype(int)
    assert s.mask[max(0, y - 2) : y + 3, max(0, x - 2) : x + 3].any()


def test_detector_and_annotations_agree_on_the_mask():
    d = DATA / "photos" / "coco_000000000785_skier"
    a, b = _analysis(d, True), _analysis(d, False)
    assert iou(a.subject.mask, b.subject.mask) > 0.95
    assert a.keypoint_source == "annotations (coco17)"


def test_analysis_is_deterministic():
    d = DATA / "photos" / "pifu_ryota"
    a = analyze(_image(d)).subject
    b = _analysis(d, False).subject
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(a.keypoints, b.keypoints)


# ---- bad input, synthesised -------------------------------------------------------------


def _save(path: Path, rgb: np.ndarray) -> Path:
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return path


def _landscape(h=480, w=720) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    sky = np.stack([120 + 0 * x, 170 + 0 * x, 235 - y * 0.1], axis=2)
    hills = 300 + 40 * np.sin(x / 90.0) + 20 * np.sin(x / 23.0 + 1)
    ground = np.stack([60 + 0.05 * y, 130 + 0.05 * x / 7, 50 + 0 * x], axis=2)
    img = np.where((y > hills)[..., None], ground, sky)
    rng = np.random.default_rng(0)
    return np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)


def test_no_person_blank_and_landscape(tmp_path):
    blank = _save(tmp_path / "blank.png", np.full((400, 300, 3), 128, np.uint8))
    land = _save(tmp_path / "landscape.jpg", _landscape())
    for path in (blank, land):
        with pytest.raises(OperatingRangeError, match="no person"):
            analyze(path)


def test_two_equal_people_is_ambiguous(tmp_path):
    ryota = read_photo(_image(DATA / "photos" / "pifu_ryota")).image
    twice = _save(tmp_path / "twins.png", np.hstack([ryota, ryota]))
    with pytest.raises(OperatingRangeError, match="2 people of similar size"):
        analyze(twice)
    left = analyze(twice, person=1).subject
    right = analyze(twice, person=2).subject
    w = ryota.shape[1]
    assert left.mask[:, w:].sum() == 0 and right.mask[:, :w].sum() == 0
    shift = right.keypoints[:, 0] - left.keypoints[:, 0]  # the same body, one photo width on
    assert abs(np.median(shift) - w) < 2 and np.abs(shift - w).max() < 8
    with pytest.raises(UsageError, match="person: 3"):
        analyze(twice, person=3)


def test_smaller_second_person_is_a_warning(tmp_path):
    ryota = read_photo(_image(DATA / "photos" / "pifu_ryota")).image
    small = np.zeros_like(ryota)
    small[256:, 128:384] = cv2.resize(ryota, (256, 256), interpolation=cv2.INTER_AREA)
    path = _save(tmp_path / "pair.png", np.hstack([ryota, small]))
    s = analyze(path).subject
    assert any("found 2 people" in w for w in s.warnings)
    assert s.mask[:, 512:].sum() == 0  # the large one was chosen


def test_cropped_body_is_refused(tmp_path):
    d = DATA / "photos" / "pixabay_businessman_suit"
    knees_y = int(read_annotations(d / "keypoints.json").keypoints[kpt.INDEX["left_knee"], 1])
    img = read_photo(_image(d)).image[: knees_y - 40]
    with pytest.raises(OperatingRangeError, match="cropped"):
        analyze(_save(tmp_path / "crop.png", img))


def test_tiny_person_is_refused(tmp_path):
    ryota = read_photo(_image(DATA / "photos" / "pifu_ryota")).image
    tiny = cv2.resize(ryota, (200, 200), interpolation=cv2.INTER_AREA)  # person ~170 px tall
    with pytest.raises(OperatingRangeError, match="px tall"):
        analyze(_save(tmp_path / "tiny.png", tiny))


def test_user_mask_and_annotations_replace_automatic_results(tmp_path):
    d = DATA / "photos" / "coco_000000000785_skier"
    box = np.zeros((425, 640), np.uint8)
    box[40:395, 280:500] = 255
    mask = tmp_path / "box.png"
    cv2.imwrite(str(mask), box)
    s = analyze(_image(d), annotations=d / "annotation_coco.json", mask=mask).subject
    assert s.mask.sum() == (395 - 40) * (500 - 280)
    assert s.source == "keypoints: annotations (coco17); mask: mask file"
    empty = tmp_path / "empty.png"
    cv2.imwrite(str(empty), np.zeros((425, 640), np.uint8))
    with pytest.raises(OperatingRangeError, match="mask is empty"):
        analyze(_image(d), mask=empty)


# ---- the command --------------------------------------------------------------------------


def test_cli_writes_outputs_and_round_trips(tmp_path, capsys):
    d = DATA / "photos" / "pixabay_woman_standing_render"
    out = tmp_path / "analysis"
    assert main(["analyze", str(_image(d)), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["mask.png", "overlay.png", "subject.json"]
    doc = json.loads((out / "subject.json").read_text())
    assert doc["format"] == "wakeup.subject" and doc["mask"] == "mask.png"
    assert set(doc["keypoints"]) <= set(kpt.KEYPOINT_NAMES)
    overlay = cv2.imread(str(out / "overlay.png"))
    assert overlay.shape == (640, 384, 3)
    # existing output needs --overwrite
    assert main(["analyze", str(_image(d)), "--out", str(out)]) == 4
    # the written subject fed back as the user's annotations gives the same result
    again = tmp_path / "again"
    code = main(
        ["analyze", str(_image(d)), "--out", str(again), "--annotations", str(out / "subject.json")]
    )
    assert code == 0
    doc2 = json.loads((again / "subject.json").read_text())
    for name, xyc in doc["keypoints"].items():
        np.testing.assert_allclose(doc2["keypoints"][name][:2], xyc[:2], atol=1e-3)
    m1, m2 = cv2.imread(str(out / "mask.png"), 0), cv2.imread(str(again / "mask.png"), 0)
    np.testing.assert_array_equal(m1, m2)
    assert "keypoints" in capsys.readouterr().out


def test_cli_errors_have_exit_codes(tmp_path, capsys):
    bad = tmp_path / "bad.jpg"
    bad.write_text("not an image")
    out = tmp_path / "o"
    assert main(["analyze", str(bad), "--out", str(out)]) == InputError.exit_code
    assert "cannot be read as an image" in capsys.readouterr().err
    blank = _save(tmp_path / "blank.png", np.full((300, 300, 3), 200, np.uint8))
    assert main(["analyze", str(blank), "--out", str(out)]) == OperatingRangeError.exit_code
    assert "no person" in capsys.readouterr().err
    assert not out.exists()  # nothing half-written
    photo = _image(DATA / "photos" / "pifu_ryota")
    assert main(["analyze", str(photo), "--out", str(out), "--person", "0"]) == 2


def test_cli_shows_warnings(tmp_path, capsys):
    d = DATA / "photos" / "mpii_060754485_man_by_truck"
    out = tmp_path / "o"
    assert (
        main(
            [
                "analyze",
                str(_image(d)),
                "--out",
                str(out),
                "--annotations",
                str(d / "annotation_mpii.json"),
            ]
        )
        == 0
    )
    assert "wakeup: warning: the person touches the bottom edge" in capsys.readouterr().err


class _BlindBackend:
    """A detector that never sees anyone (another backend behind the same interface)."""

    name = "blind"

    def detect(self, image):
        return []


def test_annotations_without_detector_use_the_skeleton():
    d = DATA / "photos" / "pixabay_woman_standing_render"
    photo = read_photo(_image(d))
    ann = read_annotations(d / "keypoints.json", photo.size)
    result = analyze_photo(Photo(photo.image, None, photo.path), ann, backend=_BlindBackend())
    score = iou(result.subject.mask, read_mask(d / "mask.png", photo.size))
    print(f"\n{d.name} (no detector, skeleton GrabCut): mask IoU {score:.3f}")
    assert result.mask_source == "GrabCut from the annotated skeleton"
    assert any("no person matching" in w for w in result.subject.warnings)
    assert score >= 0.9
    with pytest.raises(OperatingRangeError, match="no person"):
        analyze_photo(photo, backend=_BlindBackend())
