"""The z-buffer rasterizer against a brute-force loop and an analytic sphere."""

from __future__ import annotations

import numpy as np
import trimesh

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize, rasterize_box, rasterize_reference, rasterize_screen


def _camera(width=160, height=120, focal=200.0, distance=3.0) -> PhotoCamera:
    m = np.eye(4)
    m[:3, 3] = [0.0, 0.0, distance]  # at +Z looking down -Z at the origin
    return PhotoCamera(width, height, focal, (width / 2, height / 2), m)


def _two_spheres():
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    b = trimesh.creation.box(extents=(0.6, 0.4, 0.3))
    b.apply_transform(trimesh.transformations.rotation_matrix(0.5, [1, 1, 0]))
    pts = np.vstack(
        [a.vertices + np.array([-0.2, 0.0, 0.0]), b.vertices + np.array([0.35, 0.1, 0.3])]
    )
    faces = np.vstack([a.faces, b.faces + len(a.vertices)])
    return pts, faces


def test_matches_brute_force_nearest_and_farthest():
    pts, faces = _two_spheres()
    cam = _camera()
    for farthest in (False, True):
        fast = rasterize(pts, faces, cam, farthest=farthest)
        ref = rasterize_reference(
            cam.project(pts), cam.depth(pts), faces, cam.width, cam.height, farthest=farthest
        )
        assert np.array_equal(fast.mask, ref.mask)
        assert (fast.tri == ref.tri).mean() > 0.99
        m = fast.mask
        assert np.abs(fast.depth[m] - ref.depth[m]).max() < 1e-4
        same = m & (fast.tri == ref.tri)
        assert np.abs(fast.bary[same] - ref.bary[same]).max() < 1e-3
    near = rasterize(pts, faces, cam)
    far = rasterize(pts, faces, cam, farthest=True)
    assert np.all(far.depth[near.mask] >= near.depth[near.mask] - 1e-6)


def test_closed_mesh_culling_changes_nothing_but_the_work():
    pts, faces = _two_spheres()  # two closed, outward meshes, one partly in front of the other
    cam = _camera()
    for farthest in (False, True):
        full = rasterize(pts, faces, cam, farthest=farthest)
        culled = rasterize(pts, faces, cam, farthest=farthest, closed=True)
        assert np.array_equal(full.tri, culled.tri)  # ids index the caller's faces
        assert np.array_equal(full.depth, culled.depth)
        assert np.array_equal(full.bary, culled.bary)
    # Culling is real: with the faces turned inside out, only the far sides are drawn.
    near = rasterize(pts, faces, cam)
    inverted = rasterize(pts, faces[:, ::-1], cam, closed=True)
    m = near.mask
    assert np.array_equal(inverted.mask, m)
    assert (inverted.depth[m] > near.depth[m] + 0.05).mean() > 0.9


def test_the_box_raster_is_the_full_raster_bit_for_bit():
    """`rasterize_box` gives the full raster's box exactly (shifting the projected points by
    whole pixels is exact), also when the mesh runs off the image; outside it is empty."""
    pts, faces = _two_spheres()
    for cam in (_camera(), _camera(width=997, height=1301, focal=2101.3), _camera(focal=600.0)):
        for farthest in (False, True):
            full = rasterize(pts, faces, cam, farthest=farthest, closed=True)
            box, (x0, y0) = rasterize_box(pts, faces, cam, farthest=farthest, closed=True)
            h, w = box.tri.shape
            inside = (slice(y0, y0 + h), slice(x0, x0 + w))
            assert np.array_equal(full.tri[inside], box.tri)
            assert np.array_equal(full.bary[inside], box.bary)
            assert np.array_equal(full.depth[inside], box.depth)
            assert full.mask.sum() == box.mask.sum()
            if cam.focal_px < 500:  # the mesh is small in this image: a real box
                assert h * w < 0.6 * cam.width * cam.height


def test_sphere_depth_is_analytic():
    r = 0.5
    s = trimesh.creation.icosphere(subdivisions=5, radius=r)
    cam = _camera(200, 200, 300.0, 3.0)
    near = rasterize(s.vertices, s.faces, cam)
    far = rasterize(s.vertices, s.faces, cam, farthest=True)
    # Ray through each pixel centre: camera at (0,0,3), direction ((x-cx)/f, -(y-cy)/f, -1).
    jj, ii = np.meshgrid(np.arange(200) + 0.5, np.arange(200) + 0.5)
    d = np.stack([(jj - 100) / 300.0, -(ii - 100) / 300.0, -np.ones_like(jj)], -1)
    o = np.array([0.0, 0.0, 3.0])
    a = (d * d).sum(-1)
    b = 2 * (d @ o)
    c = o @ o - r * r
    disc = b * b - 4 * a * c
    hit = disc > 0
    t_near = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)  # depth = t because d_z = -1
    t_far = (-b + np.sqrt(np.maximum(disc, 0))) / (2 * a)
    inner = hit & (disc > 0.05 * disc.max())  # away from the grazing rim
    assert near.mask[inner].all()
    # The inscribed polyhedron lies inside the sphere: seen nearer-than-true never happens, and
    # the gap (sagitta of a subdivision-5 icosphere, stretched along oblique rays) stays small.
    err_near = near.depth[inner] - t_near[inner]
    err_far = t_far[inner] - far.depth[inner]
    assert err_near.min() > -1e-5 and err_far.min() > -1e-5
    assert err_near.max() < 2e-3 * r and err_far.max() < 2e-3 * r
    centre = hit & (disc > 0.5 * disc.max())
    assert np.abs(near.depth[centre] - t_near[centre]).max() < 5e-4 * r
    iou = (near.mask & hit).sum() / (near.mask | hit).sum()
    assert iou > 0.98


def test_perspective_correct_barycentrics_interpolate_3d_points():
    pts, faces = _two_spheres()
    cam = _camera()
    r = rasterize(pts, faces, cam)
    m = r.mask
    p3 = np.einsum("nk,nkc->nc", r.bary[m], pts[faces[r.tri[m]]])
    # The interpolated 3D point lies on the pixel's ray at the stored depth.
    ii, jj = np.nonzero(m)
    pix = np.stack([jj + 0.5, ii + 0.5], 1)
    back = cam.unproject(pix, r.depth[m].astype(np.float64))
    assert np.abs(p3 - back).max() < 1e-4


def test_orthographic_and_empty_and_behind_camera():
    xy = np.array([[10.0, 10.0], [50.0, 10.0], [10.0, 50.0]])
    r = rasterize_screen(xy, np.array([1.0, 2.0, 3.0]), [[0, 1, 2]], 64, 64, perspective=False)
    assert r.mask.sum() == sum(
        1
        for i in range(64)
        for j in range(64)
        if j + 0.5 >= 10 and i + 0.5 >= 10 and (j + 0.5) + (i + 0.5) <= 60
    )
    assert np.isclose(r.depth[10, 10], 1.0 + (0.5 / 40) + 2 * (0.5 / 40), atol=1e-5)
    assert np.isinf(r.depth[0, 0]) and r.tri[0, 0] == -1
    # A triangle behind the camera is dropped.
    pts = np.array([[0, 0, 4.0], [1, 0, 4.0], [0, 1, 4.0]])
    assert not rasterize(pts, [[0, 1, 2]], _camera()).mask.any()
    assert not rasterize(pts, np.zeros((0, 3), int), _camera()).mask.any()
