"""Front/back template views and the maps derived from them (depth, normals, labels, skin)."""

from __future__ import annotations

import numpy as np
import trimesh

from exporter.character import PhotoCamera, Skin
from exporter.maps import (
    depth_map,
    interpolate,
    label_map,
    locate,
    normal_map,
    part_mask,
    render,
    skin_at,
    skin_at_pixels,
)


def _camera(size=160, focal=400.0, distance=4.0) -> PhotoCamera:
    m = np.eye(4)
    m[:3, 3] = [0.0, 0.0, distance]
    return PhotoCamera(size, size, focal, (size / 2, size / 2), m)


def _sphere(r=0.5):
    s = trimesh.creation.icosphere(subdivisions=5, radius=r)
    return np.asarray(s.vertices), np.asarray(s.faces)


def _rays(cam: PhotoCamera):
    jj, ii = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    cx, cy = cam.principal
    return np.stack([(jj - cx) / cam.focal_px, -(ii - cy) / cam.focal_px, -np.ones_like(jj)], -1)


def test_sphere_normals_front_and_back_are_analytic():
    r = 0.5
    p, f = _sphere(r)
    cam = _camera()
    d = _rays(cam)
    o = np.array([0.0, 0.0, 4.0])
    a, b, c = (d * d).sum(-1), 2 * (d @ o), o @ o - r * r
    disc = b * b - 4 * a * c
    inner = disc > 0.1 * disc.max()
    for side, sgn in (("front", -1), ("back", 1)):
        view = render(p, f, cam, side)
        t = (-b + sgn * np.sqrt(np.maximum(disc, 0))) / (2 * a)
        hit = o + t[..., None] * d
        true_n = hit / r  # camera frame = world frame here
        n = normal_map(view)
        cos = (n[inner] * true_n[inner]).sum(-1)
        assert cos.min() > 0.9995, side
        assert np.abs(np.linalg.norm(n[inner], axis=-1) - 1).max() < 1e-5
        z = depth_map(view)
        assert np.abs(z[inner] - t[inner]).max() < 2e-3 * r
        assert np.isnan(z[~view.mask]).all()
        if side == "back":
            assert (n[inner][:, 2] < 0).all()
            nv = normal_map(view, frame="view")
            assert np.allclose(nv[inner][:, 2], -n[inner][:, 2])
        else:
            assert (n[inner][:, 2] > 0).all()
    front, back = render(p, f, cam, "front"), render(p, f, cam, "back")
    assert np.array_equal(front.mask, back.mask)  # same silhouette, pixel for pixel


def test_camera_frame_normals_follow_a_rotated_camera():
    p, f = _sphere()
    rot = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])  # camera on +X
    m = rot.copy()
    m[:3, 3] = [4.0, 0.0, 0.0]
    cam = PhotoCamera(160, 160, 400.0, (80.0, 80.0), m)
    n = normal_map(render(p, f, cam))
    assert n[80, 80, 2] > 0.999  # facing the camera in its own frame
    assert n[80, 110, 0] > 0.3 and n[50, 80, 1] > 0.3  # right is +x, up is +y


def test_labels_parts_and_skin_on_demand():
    p, f = _sphere()
    cam = _camera()
    view = render(p, f, cam)
    labels = (p[:, 0] > 0).astype(np.int16)  # right half of the image = label 1
    lab = label_map(view, labels)
    assert lab[80, 120] == 1 and lab[80, 40] == 0 and lab[0, 0] == -1
    assert part_mask(view, labels, [1])[80, 120] and not part_mask(view, labels, 1)[80, 40]
    # Two joints blending linearly with x; skin looked up at pixels matches the analytic blend.
    wx = np.clip((p[:, 0] + 0.5), 0, 1)
    skin = Skin(
        np.stack([np.zeros(len(p)), np.ones(len(p))], 1).astype(np.int32),
        np.stack([1 - wx, wx], 1).astype(np.float32),
    )
    rows, cols = np.nonzero(view.mask)
    s = skin_at_pixels(view, skin, rows, cols, max_influences=2)
    w1 = np.where(s.indices == 1, s.weights, 0).sum(1)
    hit = interpolate(view, p, view.tri[rows, cols], view.bary[rows, cols])
    assert np.abs(w1 - np.clip(hit[:, 0] + 0.5, 0, 1)).max() < 1e-5
    assert np.allclose(s.weights.sum(1), 1, atol=1e-6)
    assert np.all(s.weights[:, 0] >= s.weights[:, 1])
    one = skin_at(view, skin, view.tri[rows, cols], view.bary[rows, cols], max_influences=1)
    assert np.allclose(one.weights, 1)
    # locate at pixel centres reproduces the rasterized barycentrics.
    xy = np.stack([cols + 0.5, rows + 0.5], 1)
    t, b = locate(view, xy)
    assert np.array_equal(t, view.tri[rows, cols])
    assert np.abs(b - view.bary[rows, cols]).max() < 1e-4
    t, _ = locate(view, np.array([[-3.0, 5.0], [1.0, 1.0]]))
    assert (t == -1).all()


def test_faces_of_parts_render_a_part_alone():
    from exporter.maps import faces_of_parts

    p, f = _sphere()
    labels = (p[:, 2] < 0).astype(np.int16)  # the back half of the sphere is part 1
    sub = faces_of_parts(f, labels, [1])
    assert 0.4 < len(sub) / len(f) < 0.6
    cam = _camera()
    hidden = render(p, sub, cam)  # the back half alone, seen from the front
    assert hidden.mask.sum() > 0.9 * render(p, f, cam).mask.sum()
    assert (normal_map(hidden)[hidden.mask][:, 2] < 0.2).all()  # its inside faces the camera
