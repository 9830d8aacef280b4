"""Photo room pieces on synthetic data: keypoint helpers, mask clean-up, checks, background."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from testdata import DATA

from exporter.errors import OperatingRangeError
from exporter.photo import keypoints as kpt
from exporter.photo import mask as mk
from exporter.photo.analyze import analyze
from exporter.photo.annotations import read_annotations
from exporter.photo.checks import check_operating_range
from exporter.photo.image import read_photo
from exporter.photo.overlay import draw_overlay


def _standing(scale=1.0, x0=200.0, y0=50.0, turn=1.0) -> np.ndarray:
    """Keypoints of a frontal stick person ~400 px tall (`turn` < 1 narrows it sideways)."""
    pts = {
        "nose": (0, 40),
        "left_eye": (8, 32),
        "right_eye": (-8, 32),
        "left_ear": (16, 36),
        "right_ear": (-16, 36),
        "left_shoulder": (45, 90),
        "right_shoulder": (-45, 90),
        "left_elbow": (55, 160),
        "right_elbow": (-55, 160),
        "left_wrist": (60, 225),
        "right_wrist": (-60, 225),
        "left_hip": (25, 220),
        "right_hip": (-25, 220),
        "left_knee": (27, 310),
        "right_knee": (-27, 310),
        "left_ankle": (28, 395),
        "right_ankle": (-28, 395),
    }
    joints = {n: (x0 + x * turn * scale, y0 + y * scale, 1.0) for n, (x, y) in pts.items()}
    return kpt.from_named(joints, "coco17")


def _body_mask(kp: np.ndarray, shape=(500, 400)) -> np.ndarray:
    canvas = np.zeros(shape, np.uint8)
    for a, b in kpt.SKELETON_EDGES:
        pa, pb = kp[kpt.INDEX[a]], kp[kpt.INDEX[b]]
        if pa[2] > 0 and pb[2] > 0:
            cv2.line(canvas, tuple(map(int, pa[:2])), tuple(map(int, pb[:2])), 1, 24)
    c = kp[kpt.INDEX["nose"]]
    cv2.circle(canvas, (int(c[0]), int(c[1]) - 5), 30, 1, -1)
    return canvas > 0


def test_derived_keypoints_and_height():
    kp = _standing()
    np.testing.assert_allclose(kp[kpt.INDEX["neck"], :2], (200, 140))
    np.testing.assert_allclose(kp[kpt.INDEX["mid_hip"], :2], (200, 270))
    assert kpt.person_height(kp) == pytest.approx(395 - 32)  # eyes to ankles
    np.testing.assert_allclose(kpt.up_vector(kp), (0, -1))


def test_head_top_from_mask_and_without():
    kp = _standing()
    mask = _body_mask(kp)
    with_mask = kpt.estimate_head_top(kp, mask)
    top = with_mask[kpt.INDEX["head_top"]]
    rows = np.flatnonzero(mask[:, 200])
    assert top[2] > 0 and abs(top[1] - rows[0]) <= 1.5 and abs(top[0] - 200) < 1
    no_mask = kpt.estimate_head_top(kp)[kpt.INDEX["head_top"]]
    assert 0 < no_mask[2] < top[2] and no_mask[1] < kp[kpt.INDEX["left_eye"], 1]
    # no face points and no mask: nothing to go on, head top stays missing
    faceless = kp.copy()
    faceless[:5] = 0
    assert kpt.estimate_head_top(faceless)[kpt.INDEX["head_top"], 2] == 0


def test_checks_pass_a_frontal_person():
    kp = kpt.estimate_head_top(_standing())
    assert check_operating_range(kp, _body_mask(kp)) == []


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda kp: kp.__setitem__((slice(0, 5), 2), 0), "no head"),
        (lambda kp: kp.__setitem__(([15, 16], 2), 0), "cropped"),
        (lambda kp: kp.__setitem__(([13, 14, 15, 16], 2), 0), "ankles and knees"),
    ],
)
def test_checks_refuse_missing_parts(edit, words):
    kp = _standing()
    mask = _body_mask(kp)
    edit(kp)
    with pytest.raises(OperatingRangeError, match=words):
        check_operating_range(kp, mask)


def test_checks_turned_small_empty_and_border():
    side = _standing(turn=0.15)
    with pytest.raises(OperatingRangeError, match="turned sideways"):
        check_operating_range(side, _body_mask(side))
    three_quarter = _standing(turn=0.5)
    warns = check_operating_range(three_quarter, _body_mask(three_quarter))
    assert any("strongly turned" in w for w in warns)
    small = _standing(scale=0.4)
    with pytest.raises(OperatingRangeError, match="px tall"):
        check_operating_range(small, _body_mask(small))
    with pytest.raises(OperatingRangeError, match="mask is empty"):
        check_operating_range(_standing(), np.zeros((500, 400), bool))
    low = _standing(y0=95.0)
    warns = check_operating_range(low, _body_mask(low))
    assert any("bottom edge" in w for w in warns)
    one_foot = _standing()
    one_foot[kpt.INDEX["left_ankle"], 2] = 0
    assert any("left ankle" in w for w in check_operating_range(one_foot, _body_mask(one_foot)))


def test_mask_component_and_holes():
    m = np.zeros((200, 200), bool)
    m[20:180, 60:140] = True  # body
    m[5:15, 5:15] = True  # speck
    m[100:104, 90:94] = False  # small hole in the body
    m[60:70, 70:72] = False  # thin hole
    m[40:160, 100:130] = False  # big gap, as between an arm and the waist
    m[40:160, 130:140] = True
    kp = kpt.empty()
    kp[0] = (80, 30, 1.0)
    out = mk.clean(m, kp)
    assert not out[5:15, 5:15].any()  # speck dropped
    assert out[100:104, 90:94].all() and out[60:70, 70:72].all()  # small holes filled
    assert not out[50:150, 105:125].any()  # big hole kept


def test_person_component_prefers_the_keypoints():
    m = np.zeros((100, 200), bool)
    m[10:90, 10:90] = True  # bigger blob without keypoints
    m[20:80, 120:170] = True
    kp = kpt.empty()
    kp[:3] = [(130, 30, 1), (140, 50, 1), (150, 70, 1)]
    out = mk.person_component(m, kp)
    assert out[50, 140] and not out[50, 50]
    assert mk.person_component(m, None)[50, 50]


def test_iou():
    a = np.zeros((10, 10), bool)
    b = a.copy()
    a[:5] = True
    b[:, :5] = True
    assert mk.iou(a, b) == pytest.approx(25 / 75)
    assert mk.iou(a & False, b & False) == 1.0


def test_huge_photo_is_analysed_downscaled_but_kept_full_size(tmp_path):
    d = DATA / "photos" / "pifu_ryota"
    small = analyze(d / "image.png").subject
    big_img = cv2.resize(read_photo(d / "image.png").image, (2048, 2048), cv2.INTER_CUBIC)
    path = tmp_path / "big.png"
    cv2.imwrite(str(path), cv2.cvtColor(big_img, cv2.COLOR_RGB2BGR))
    big = analyze(path).subject
    assert big.image.shape == (2048, 2048, 3) and big.mask.shape == (2048, 2048)
    np.testing.assert_array_equal(big.image, big_img)  # the original, for texturing
    down = cv2.resize(big.mask.astype(np.uint8), (512, 512), interpolation=cv2.INTER_AREA) > 0
    assert mk.iou(down, small.mask) > 0.95
    ok = (small.keypoints[:, 2] > 0.5) & (big.keypoints[:, 2] > 0.5)
    assert np.median(np.abs(big.keypoints[ok, :2] / 4 - small.keypoints[ok, :2])) < 2


def test_overlay_draws_outline_and_skeleton():
    kp = kpt.estimate_head_top(_standing())
    mask = _body_mask(kp)
    img = np.full((500, 400, 3), 200, np.uint8)
    out = draw_overlay(img, mask, kp)
    assert out.shape == img.shape
    assert (out[~mask] < 200).all() or (out[~mask] != 200).any()  # background dimmed
    green = (out[..., 1] > 200) & (out[..., 0] < 80)
    assert green.sum() > 500  # the contour
    yellow = (out[..., 0] > 240) & (out[..., 1] > 190) & (out[..., 2] < 40)
    assert yellow[100:250, 195:205].any()  # the spine


def test_head_top_ignores_a_mask_leaking_upwards():
    kp = _standing(y0=150.0)
    mask = _body_mask(kp, shape=(600, 400))
    mask[0:200, 185:215] = True  # background stuck to the head, up to the frame's top
    top = kpt.estimate_head_top(kp, mask)[kpt.INDEX["head_top"]]
    eyes_y = kp[kpt.INDEX["left_eye"], 1]
    shoulder_w = 90.0
    assert eyes_y - top[1] <= 0.6 * shoulder_w + 1
    assert top[1] > 5


def test_head_top_against_the_mpii_annotation():
    d = DATA / "photos" / "mpii_060754485_man_by_truck"
    s = analyze(d / "image.jpg").subject
    ref = read_annotations(d / "keypoints.json", s.size).keypoints
    i = kpt.INDEX["head_top"]
    err = float(np.hypot(*(s.keypoints[i, :2] - ref[i, :2]))) / kpt.person_height(ref)
    print(f"\nmpii head_top estimate off by {100 * err:.2f} % of the person's height")
    assert err < 0.05
