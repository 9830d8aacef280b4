"""The LiteRT detector against MediaPipe's own: recorded reference, live comparison, pieces."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from exporter.errors import WakeupError
from exporter.photo import blazepose as bp
from exporter.photo import cvwarp
from exporter.photo.analyze import analyze
from exporter.photo.detect import default_backend
from exporter.photo.image import analysis_scale, read_mask, read_photo, resize
from exporter.photo.mask import iou

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "detect_reference"
ENTRIES = {p.stem: json.loads(p.read_text()) for p in sorted(REFERENCE.glob("*.json"))}
HAS_MEDIAPIPE = importlib.util.find_spec("mediapipe") is not None
needs_mediapipe = pytest.mark.skipif(not HAS_MEDIAPIPE, reason="mediapipe (dev group) missing")

MAX_KEYPOINT_PX = 1.5  # visible keypoints, full-resolution pixels
MIN_MASK_IOU = 0.99


def test_reference_covers_every_photo_and_drawing():
    images = sorted(ROOT.glob("tests/data/photos/*/image.*")) + sorted(
        ROOT.glob("tests/data/drawings/*/image.*")
    )
    assert len(images) == 9
    recorded = {e["image"] for e in ENTRIES.values()}
    assert {str(p.relative_to(ROOT)) for p in images} <= recorded
    assert "samples/person/image.png" in recorded


@functools.cache
def _analysis(image: str):
    try:
        return analyze(ROOT / image)
    except WakeupError as e:
        return e


@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_default_backend_reproduces_the_recorded_reference(name):
    ref = ENTRIES[name]
    got = _analysis(ref["image"])
    if not ref["accepted"]:
        assert isinstance(got, WakeupError), f"{name}: accepted, the reference refused"
        assert type(got).__name__ == ref["error"] and got.exit_code == ref["exit_code"]
        return
    assert not isinstance(got, WakeupError), f"{name}: refused ({got}), the reference accepted"
    assert (got.people, got.chosen) == (ref["people"], ref["chosen"])
    assert got.keypoint_source == ref["keypoint_source"]
    assert got.mask_source == ref["mask_source"]
    assert list(got.subject.warnings) == ref["warnings"]
    want = np.array(ref["keypoints"])
    have = got.subject.keypoints
    visible = want[:, 2] > 0.5
    err = np.hypot(*(have[visible, :2] - want[visible, :2]).T)
    score = iou(got.subject.mask, read_mask(REFERENCE / f"{name}.png", got.subject.size))
    print(f"\n{name}: keypoints max {err.max():.3f} px over {visible.sum()}, mask IoU {score:.4f}")
    assert err.max() <= MAX_KEYPOINT_PX
    assert np.abs(have[:, 2] - want[:, 2]).max() < 0.02
    assert score >= MIN_MASK_IOU


def _work_image(image: str) -> np.ndarray:
    photo = read_photo(ROOT / image)
    return resize(photo.image, analysis_scale(photo.size))


@needs_mediapipe
@pytest.mark.parametrize("name", sorted(ENTRIES))
def test_both_backends_find_the_same_people(name):
    from exporter.photo.mediapipe_reference import mediapipe_backend

    image = _work_image(ENTRIES[name]["image"])
    ours = sorted(default_backend().detect(image), key=lambda p: p.centre[0])
    theirs = sorted(mediapipe_backend().detect(image), key=lambda p: p.centre[0])
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        both = (a.keypoints[:, 2] > 0.5) & (b.keypoints[:, 2] > 0.5)
        err = np.hypot(*(a.keypoints[both, :2] - b.keypoints[both, :2]).T)
        assert err.max() <= MAX_KEYPOINT_PX
        assert iou(a.probability > 0.5, b.probability > 0.5) >= MIN_MASK_IOU
        assert abs(a.score - b.score) < 0.02


@needs_mediapipe
def test_shipped_models_equal_the_wheels():
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        from copy_pose_models import TARGET, wheel_models
    finally:
        sys.path.pop(0)
    assert TARGET == bp.MODELS
    for name, source in wheel_models().items():
        shipped = hashlib.sha256((bp.MODELS / name).read_bytes()).hexdigest()
        assert shipped == hashlib.sha256(source.read_bytes()).hexdigest(), name


def test_models_ship_with_a_notice():
    assert {p.name for p in bp.MODELS.glob("*.tflite")} == {
        "pose_detection.tflite",
        "pose_landmark_full.tflite",
        "selfie_segmentation.tflite",
    }
    assert "Apache" in (bp.MODELS / "NOTICE").read_text()


def test_native_logs_are_quiet(capfd):
    image = _work_image(ENTRIES["pifu_ryota"]["image"])
    bp._interpreter.cache_clear()  # creating the interpreters is what logs
    assert default_backend().detect(image)
    assert capfd.readouterr().err == ""


# ---- the pieces ------------------------------------------------------------------------


def test_anchor_grid():
    anchors = bp.ssd_anchors()
    assert anchors.shape == (2254, 2)
    # stride 8: 28x28 cells, two anchors per cell, in row-major order
    np.testing.assert_allclose(anchors[:4], [[0.5 / 28, 0.5 / 28]] * 2 + [[1.5 / 28, 0.5 / 28]] * 2)
    # stride 32: 7x7 cells, six anchors per cell (three layers share the grid)
    np.testing.assert_allclose(anchors[-6:], [[6.5 / 7, 6.5 / 7]] * 6)
    assert 1568 + 392 + 294 == len(anchors)


@pytest.mark.parametrize(
    ("scale_point", "degrees"), [((0, -1), 0.0), ((1, 0), 90.0), ((-1, 0), -90.0), ((0, 1), 180)]
)
def test_roi_turns_the_body_axis_upright(scale_point, degrees):
    """Hip centre at (100, 200); the second keypoint 50 px away towards the head.

    A head to the right needs the crop turned 90 degrees clockwise (positive) to stand up.
    """
    dx, dy = scale_point
    points = np.array([[100, 200], [100 + 50 * dx, 200 + 50 * dy]]) / [400.0, 300.0]
    roi = bp.pose_roi(points.astype(np.float32), (400, 300))
    assert (roi.cx, roi.cy) == pytest.approx((100, 200))
    assert (roi.width, roi.height) == pytest.approx((2 * 50 * 1.25,) * 2)
    got = math.degrees(roi.rotation)
    assert min(abs(got - degrees), abs(abs(got - degrees) - 360)) < 1e-4


def test_pad_roi_letterboxes_to_the_tensor_shape():
    f = np.float32
    rect, pad = bp._pad_roi(bp.RotatedRect(f(50), f(40), f(100), f(80), f(0)), (224, 224))
    assert (rect.width, rect.height) == (100.0, 100.0)
    np.testing.assert_allclose(pad, [0, 0.1, 0, 0.1], atol=1e-7)
    rect, pad = bp._pad_roi(bp.RotatedRect(f(40), f(50), f(80), f(100), f(0)), (256, 128))
    assert (rect.width, rect.height) == (200.0, 100.0)
    np.testing.assert_allclose(pad, [0.3, 0, 0.3, 0], atol=1e-7)


def test_warps_are_opencvs_bilinear_warps():
    """Within a grey level of this OpenCV's (SIMD) warps, exact on whole-pixel shifts.

    The image is smooth gradients: where this OpenCV puts a sample 1/32 px elsewhere, it
    changes by less than a grey level; next to the zero border it may change by more, so
    only samples well inside the frame are compared.
    """
    ys, xs = np.mgrid[0:61, 0:83]
    image = np.stack([xs * 3, ys * 4, (xs + ys) * 3 // 2], -1).astype(np.uint8)
    to_source = np.vstack([cv2.getRotationMatrix2D((40.0, 30.0), 17.0, 1.3), [0, 0, 1]])
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    cover = cvwarp.warp_affine_f32(np.ones((61, 83), np.float32), to_source[:2], (70, 50))
    inside = cv2.erode((cover == 1).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    outside = cover == 0
    assert 0.3 < inside.mean() < 0.9 and outside.mean() > 0.05
    for replicate, border in ((False, cv2.BORDER_CONSTANT), (True, cv2.BORDER_REPLICATE)):
        ours = cvwarp.warp_perspective_u8(image, to_source, (70, 50), replicate)
        cv = cv2.warpPerspective(image, to_source, (70, 50), flags=flags, borderMode=border)
        assert np.abs(ours.astype(int) - cv)[inside].max() <= 1
        if replicate:  # beyond the frame: the nearest edge pixel
            assert np.abs(ours.astype(int) - cv)[outside].max() <= 1
        else:
            assert not ours[outside].any()
    shift = np.array([[1.0, 0, 3], [0, 1, -2], [0, 0, 1]])
    moved = cvwarp.warp_perspective_u8(image, shift, (83, 61), replicate=False)
    np.testing.assert_array_equal(moved[2:, :80], image[:59, 3:])
    assert not moved[:2].any() and not moved[:, 80:].any()

    grey = ((xs + ys) / 200).astype(np.float32)
    ours = cvwarp.warp_affine_f32(grey, to_source[:2], (70, 50))
    cv = cv2.warpAffine(grey, to_source[:2], (70, 50), flags=flags)
    assert np.abs(ours - cv)[inside].max() < 1e-3
