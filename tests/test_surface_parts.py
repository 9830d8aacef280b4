"""Part meshes' inputs (`exporter.surface.parts`): an arm's contour at its centre line's
depth, and a part's side along another part rounded off."""

from __future__ import annotations

import numpy as np

from exporter.occlusion.layout import Part
from exporter.surface.parts import PartWarps, centre_depth, rounded_at
from exporter.warp import PartWarp


def _warp(mask: np.ndarray, side: str, normals: np.ndarray, depth: np.ndarray) -> PartWarp:
    h, w = mask.shape
    return PartWarp(
        side=side,
        labels=None,
        mask=mask,
        template_mask=mask,
        boundary=np.zeros_like(mask),
        f=np.zeros((h, w, 2), np.float32),
        polygon=np.zeros((0, 2)),
        template_polygon=np.zeros((0, 2)),
        phi=np.zeros(0, np.int64),
        kappa_samples=1,
        tri=np.full((h, w), -1, np.int32),
        bary=np.zeros((h, w, 3), np.float32),
        normals=normals.astype(np.float32),
        depth=depth.astype(np.float32),
        holes=np.zeros_like(mask),
    )


def test_a_sheared_tube_gets_one_contour_depth_across_it():
    mask = np.zeros((40, 120), bool)
    mask[10:21, 10:110] = True  # a horizontal tube, 11 px wide, axis on row 15
    rows = np.arange(40, dtype=np.float64)[:, None] * np.ones((1, 120))
    front = np.where(mask, 2.0 + 0.01 * rows, np.nan)  # the template's edges 10 cm apart
    back = front + 0.05
    n = np.zeros((40, 120, 3))
    z = centre_depth(_warp(mask, "front", n, front), _warp(mask, "back", n, back))
    axis = 2.0 + 0.01 * 15 + 0.025
    np.testing.assert_allclose(z[10, 30:90], axis, atol=1e-6)
    np.testing.assert_allclose(z[20, 30:90], axis, atol=1e-6)
    assert np.isnan(z[~mask]).all()


def test_the_side_along_another_part_turns_towards_it_and_fades_inside():
    mask = np.zeros((60, 80), bool)
    mask[5:55, 5:75] = True
    other = np.zeros_like(mask)
    other[5:55, 39:41] = True  # another part's strip between two halves of this one
    mask &= ~other
    facing = np.zeros((60, 80, 3))
    facing[..., 2] = 1.0
    depth = np.full(mask.shape, 2.0)
    part = Part("body", mask, (0,))
    warps = (_warp(mask, "front", facing, depth), _warp(mask, "back", -facing, depth))
    out = rounded_at(PartWarps(part, (None, None), warps), other, radius=10.0)
    front, back = (w.normals.astype(np.float64) for w in out.warps)
    # beside the border: nearly grazing, pointing at it (left half: +x, right half: -x)
    assert front[30, 38, 0] > 0.9 and front[30, 41, 0] < -0.9
    assert 0.0 < front[30, 38, 2] < 0.45 and -0.45 < back[30, 38, 2] < 0.0
    # beyond the radius: the warped normals as they were
    np.testing.assert_allclose(front[30, 20], (0.0, 0.0, 1.0), atol=1e-6)
    np.testing.assert_allclose(back[30, 60], (0.0, 0.0, -1.0), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(front[mask], axis=1), 1.0, atol=1e-5)
    # a part beside no other is returned as it is
    far = PartWarps(part, (None, None), warps)
    assert rounded_at(far, np.zeros_like(other), radius=10.0) is far
