"""Debug renderer: framing, views, lighting direction, per-vertex colours, textures."""

from __future__ import annotations

import numpy as np
import trimesh

from exporter.character import PhotoCamera
from exporter.render import _same_position, grid, shaded, view_rotation


def _sphere():
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    return np.asarray(s.vertices), np.asarray(s.faces)


def test_sphere_front_is_framed_round_and_lit_from_upper_left():
    p, f = _sphere()
    img = shaded(p, f, size=128)
    assert img.shape == (128, 128, 3) and img.dtype == np.uint8
    fg = np.any(img != 255, axis=2)
    area = fg.sum() / (np.pi * (128 / 2 / 1.05) ** 2)
    assert 0.95 < area < 1.03
    grey = img[..., 0].astype(float)
    assert grey[40, 40] > grey[88, 88]  # key light from the upper left


def test_views_rotate_about_y():
    r = view_rotation("side")
    assert np.allclose(r @ [1, 0, 0], [0, 0, 1])  # the viewer sits on +X
    assert np.allclose(view_rotation("back") @ [0, 0, 1], [0, 0, -1])
    assert np.allclose(view_rotation(0.0), np.eye(3))
    # A box longer along Z looks wide from the side and narrow from the front.
    b = trimesh.creation.box(extents=(0.2, 1.0, 1.0))
    front = np.any(shaded(b.vertices, b.faces, view="front", size=100) != 255, axis=2)
    side = np.any(shaded(b.vertices, b.faces, view="side", size=100) != 255, axis=2)
    assert side.sum() > 3 * front.sum()


def test_vertex_colours_texture_and_camera():
    p, f = _sphere()
    colors = np.where(p[:, :1] > 0, [[1.0, 0, 0]], [[0, 0, 1.0]])
    img = shaded(p, f, size=64, colors=colors)
    assert img[32, 50, 0] > 100 and img[32, 50, 2] < 30  # +x is on the right: red
    assert img[32, 14, 2] > 100 and img[32, 14, 0] < 30
    uvs = np.stack([(p[:, 0] + 1) / 2, (p[:, 1] + 1) / 2], 1)
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:4] = (0, 255, 0)  # top half green (v up => +y)
    img = shaded(p, f, size=64, uvs=uvs, texture=tex)
    assert img[12, 32, 1] > 100 and img[52, 32, 1] < 30
    m = np.eye(4)
    m[:3, 3] = [0, 0, 5]
    cam = PhotoCamera(80, 60, 100.0, (40.0, 30.0), m)
    img = shaded(p, f, camera=cam)
    assert img.shape == (60, 80, 3) and (img[30, 40] != 255).any() and (img[2, 2] == 255).all()
    assert grid([img, img[..., 0]], 2).shape == (60, 160, 3)
    sheet = grid([img, None, img], 2)  # None: an empty cell, the next image on a new row
    assert sheet.shape == (120, 160, 3)
    assert (sheet[:60, 80:] == 255).all() and (sheet[60:, :80] == img).all()


def test_perspective_views_frame_the_mesh():
    b = trimesh.creation.box(extents=(0.4, 1.8, 0.3))
    for view in ("front", "side", "back"):
        img = shaded(b.vertices, b.faces, view=view, size=(100, 120), fov_deg=30.0)
        fg = np.any(img != 255, axis=2)
        rows = np.nonzero(fg.any(1))[0]
        assert img.shape == (120, 100, 3)
        assert rows[0] > 0 and rows[-1] < 119 and (rows[-1] - rows[0]) > 100  # framed, not cut


def test_texture_on_more_pixels_than_cv2_remap_takes_in_one_row():
    p, f = _sphere()
    uvs = np.stack([(p[:, 0] + 1) / 2, (p[:, 1] + 1) / 2], 1)
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:4] = (0, 255, 0)
    img = shaded(p, f, size=256, uvs=uvs, texture=tex)  # ~47k covered pixels > 32767
    assert img[60, 128, 1] > 100 and img[200, 128, 1] < 30


def test_a_mesh_split_at_a_uv_seam_shades_as_the_welded_one():
    # Every built character is split where UV charts meet (front and back copies of the rim
    # vertices): its renders must not show a crease line along that seam.
    p, f = _sphere()
    left = (p[f].mean(1)[:, 0] < 0)[:, None]
    split = np.where(left, f, f + len(p))  # the right half's faces use copies of the points
    points = np.concatenate([p, p])
    welded = shaded(p, f, view="front", size=96)
    assert np.array_equal(shaded(points, split, view="front", size=96), welded)


def test_positions_whose_hashes_collide_stay_apart():
    # Two points that differ only in y and z, with z chosen so their 64-bit position hashes
    # are equal: the exact check must keep them in two groups.
    a = np.array([[0.25, 0.5, 0.75]])
    bits = a.view(np.int64).copy()
    y2 = np.array([0.125]).view(np.int64)
    k = 0x42B2AE3D27D4EB4F  # the hash's multiplier of y (array products wrap silently)
    bits[:, 2] ^= (bits[:, 1] * k) ^ (y2 * k)
    bits[:, 1] = y2
    pts = np.concatenate([a, bits.view(np.float64), a])
    inverse, first = _same_position(pts)
    assert inverse[0] == inverse[2] != inverse[1] and len(first) == 2
