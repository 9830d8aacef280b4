"""Working resolution: crop + scale independent of the photo's size, camera consistency."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.errors import OperatingRangeError
from exporter.surface.synthetic import look_camera, person_ellipsoids, render_ellipsoids
from exporter.surface.working import PERSON_PX, to_working, working_frame


@pytest.mark.parametrize("photo_height", [380, 1500])
def test_working_frame_fixes_person_height_and_keeps_the_camera(photo_height):
    k = photo_height / 1000.0
    cam = look_camera((0.3, 0.9, 4.0), (0.0, 0.9, 0.0), int(700 * k), photo_height, 2000.0 * k)
    full = render_ellipsoids(person_ellipsoids(), cam, "front")
    frame = working_frame(full.mask, cam)
    wc = frame.camera
    assert (wc.width, wc.height) == (frame.width, frame.height)
    work = render_ellipsoids(person_ellipsoids(), wc, "front")
    rows = np.flatnonzero(work.mask.any(1))
    assert abs((rows[-1] + 1 - rows[0]) - PERSON_PX) <= 2
    assert rows[0] > 10 and rows[-1] < frame.height - 10  # margin all round
    # The working camera is the photo camera seen through the crop.
    p = np.array([[0.0, 1.6, 0.0], [0.2, 0.3, 0.1], [-0.3, 1.1, -0.05]])
    assert np.allclose(wc.project(p), frame.to_working(cam.project(p)), atol=1e-6)
    assert np.allclose(frame.to_photo(frame.to_working(cam.project(p))), cam.project(p))
    # Resampling the photo mask gives the mask rendered at working resolution.
    m = to_working(full.mask, frame)
    assert m.shape == work.mask.shape
    iou = (m & work.mask).sum() / (m | work.mask).sum()
    assert iou > 0.97


def test_empty_mask_is_an_operating_range_error():
    cam = look_camera((0.0, 0.9, 4.0), (0.0, 0.9, 0.0), 100, 100, 200.0)
    with pytest.raises(OperatingRangeError):
        working_frame(np.zeros((100, 100), bool), cam)
