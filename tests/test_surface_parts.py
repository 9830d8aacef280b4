"""Part meshes' inputs (`exporter.surface.parts`): an arm's contour at its centre line's
depth, and a part's side along another part rounded off; their assembly: a piece wholly
behind what it touches in the image joined to it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from exporter.character import PhotoCamera, Skin
from exporter.occlusion.layout import Part
from exporter.surface.build import SkinnedMesh
from exporter.surface.parts import PartWarps, centre_depth, joined, rounded_at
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


def _slab(
    camera: PhotoCamera, cols: slice, front: float, back: float, rows: slice = slice(10, 20)
) -> SkinnedMesh:
    """A piece over `rows` and `cols` of a 30 x 80 image: a front and a back vertex per
    pixel at camera depths `front` and `back` (faces do not matter here)."""
    domain = np.zeros((30, 80), bool)
    domain[rows, cols] = True
    rows, cs = np.nonzero(domain)
    pixel = np.tile(np.stack([cs + 0.5, rows + 0.5], 1), (2, 1))
    depth = np.repeat([front, back], len(rows))
    n = len(pixel)
    return SkinnedMesh(
        points=camera.unproject(pixel, depth).astype(np.float32),
        faces=np.zeros((0, 3), np.int32),
        normals=np.zeros((n, 3), np.float32),
        skin=Skin(np.zeros((n, 1), np.int32), np.ones((n, 1), np.float32)),
        part_labels=np.zeros(n, np.int16),
        face_side=np.zeros(0, np.int8),
        vertex_side=np.repeat([0, 1], len(rows)).astype(np.int8),
        pixel=pixel.astype(np.float32),
        front_depth=np.where(domain, front, np.nan).astype(np.float32),
        back_depth=np.where(domain, back, np.nan).astype(np.float32),
        domain=domain,
    )


def test_a_piece_behind_what_it_touches_is_moved_forward_to_abut_it():
    camera = PhotoCamera(80, 30, 500.0, (40.0, 15.0), np.eye(4))
    body = _slab(camera, slice(0, 20), 2.0, 2.3)
    body = replace(body, skin=Skin(np.full_like(body.skin.indices, 5), body.skin.weights))
    hand = _slab(camera, slice(20, 30), 3.0, 3.1)  # beside the body, 0.7 m behind its back
    sleeve = _slab(camera, slice(30, 40), 3.5, 3.6)  # beside the hand only
    front = _slab(camera, slice(15, 25), 1.8, 1.9)  # over the body, in front of it
    apart = _slab(camera, slice(60, 70), 5.0, 5.1)  # touching nothing
    # below the body, behind it by half its own thickness: beside it in 3D too
    arm = _slab(camera, slice(0, 10), 2.35, 2.45, rows=slice(20, 30))
    out = joined([body, hand, sleeve, front, apart, arm], camera)
    assert out[0] is body and out[3] is front and out[4] is apart and out[5] is arm
    z = [camera.depth(m.points.astype(np.float64)) for m in out]
    np.testing.assert_allclose(z[1][: len(z[1]) // 2], 2.3, atol=1e-5)  # at the body's back
    np.testing.assert_allclose(z[1][len(z[1]) // 2 :], 2.4, atol=1e-5)  # its shape kept
    np.testing.assert_allclose(z[2][: len(z[2]) // 2], 2.4, atol=1e-5)  # at the hand's back
    np.testing.assert_allclose(out[1].front_depth[10:20, 20:30], 2.3, atol=1e-5)
    np.testing.assert_allclose(camera.project(out[1].points.astype(np.float64)), hand.pixel)
    # the moved pieces move with what they abut, not with their own part's bones
    assert (out[1].skin.indices == 5).all() and (out[2].skin.indices == 5).all()
