"""Head pose correction (`exporter.warp.fiducials`): exact at the fiducials, zero on the head's
border and outside it, smooth, and skipped (with a reason) when it should not run."""

from __future__ import annotations

import numpy as np

from exporter.warp.fiducials import MAX_SHIFT, align_face, face_offset

H, W = 120, 100


def _disk(cx=50.0, cy=60.0, r=40.0) -> np.ndarray:
    yy, xx = np.mgrid[:H, :W]
    return np.hypot(xx + 0.5 - cx, yy + 0.5 - cy) <= r


def _identity() -> np.ndarray:
    yy, xx = np.mgrid[:H, :W]
    return np.stack([xx + 0.5, yy + 0.5], -1).astype(np.float32)


FACE = np.array([[50.0, 70.0], [40.0, 55.0], [60.0, 55.0]])  # nose, left eye, right eye
NAMES = ("nose", "left_eye", "right_eye")


def test_exact_at_the_fiducials_and_zero_on_the_border():
    region = _disk()
    target = FACE + np.array([[0.0, 6.0], [1.0, 5.0], [-1.0, 5.0]])  # the template face is lower
    fa = align_face(_identity(), region, NAMES, FACE, target)
    assert fa.offset is not None and fa.skipped is None
    np.testing.assert_allclose(fa.before_px, np.linalg.norm(target - FACE, axis=1), atol=1e-4)
    assert fa.after_px.max() < 0.02
    mag = np.linalg.norm(fa.offset, axis=2)
    assert np.all(mag[~region] == 0)
    border = region & ~np.pad(region, 1)[2:, 1:-1] | region & ~np.pad(region, 1)[:-2, 1:-1]
    assert mag[border].max() < 0.05  # fades to zero on the outline: the silhouette stays
    # Smooth: no pixel-to-pixel jump larger than a fraction of the shift.
    assert np.abs(np.diff(fa.offset, axis=0)).max() < 0.6
    assert np.abs(np.diff(fa.offset, axis=1)).max() < 0.6
    assert fa.report()["applied"]


def test_no_mismatch_means_no_change():
    fa = align_face(_identity(), _disk(), NAMES, FACE, FACE)
    assert fa.offset is not None and np.abs(fa.offset).max() < 1e-5


def test_skipped_without_fiducials_or_with_a_wrong_detection():
    f = _identity()
    none = align_face(f, _disk(), (), np.zeros((0, 2)), np.zeros((0, 2)))
    assert none.offset is None and "no facial fiducials" in none.skipped
    far = FACE + np.array([0.0, MAX_SHIFT * 80 + 5])  # beyond MAX_SHIFT of the head
    wrong = align_face(f, _disk(), NAMES, FACE, far)
    assert wrong.offset is None and "wrong detection" in wrong.skipped
    assert wrong.report()["applied"] is False and wrong.report()["skipped"]
    edge = np.array([[50.0, 20.5]])  # on the outline of the head disk
    assert face_offset(_disk(), edge, np.array([[1.0, 0.0]])) is None
