"""Meshing: closed manifold stitching, decimation budget + silhouette, skin and side transfer."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy import ndimage as ndi
from scipy.sparse.csgraph import connected_components

from exporter.errors import OperatingRangeError
from exporter.geometry import edge_face_pairs, face_normals
from exporter.grid import meshable_cells, stitch_grid
from exporter.surface import PixelSkin, SideInput, build_surface
from exporter.surface.parts import RIM_DEPTH_ITERATIONS
from exporter.surface.smooth import relax_creases
from exporter.surface.synthetic import (
    Ellipsoid,
    look_camera,
    person_ellipsoids,
    render_ellipsoids,
)

#: No optional denoising of the rim depth or normals (the defaults; spelled out because
#: these tests measure exactness).
EXACT = {"rim_depth_iterations": 0, "normal_sigma": 0.0}


def vertex_manifold(faces: np.ndarray) -> bool:
    """True when the faces around every vertex form one fan (no bow-tie vertices)."""
    tm = trimesh.Trimesh(np.zeros((faces.max() + 1, 3)), faces, process=False)
    adj, edges = tm.face_adjacency, tm.face_adjacency_edges
    n_corners = 3 * len(faces)
    rows, cols = [], []
    for end in (0, 1):
        v = edges[:, end]
        k1 = np.argmax(faces[adj[:, 0]] == v[:, None], axis=1)
        k2 = np.argmax(faces[adj[:, 1]] == v[:, None], axis=1)
        rows.append(adj[:, 0] * 3 + k1)
        cols.append(adj[:, 1] * 3 + k2)
    g = sp.coo_matrix(
        (np.ones(len(np.concatenate(rows))), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_corners, n_corners),
    )
    _, comp = connected_components(g, directed=False)
    pairs = np.unique(np.stack([faces.ravel(), comp], 1), axis=0)
    return len(pairs) == len(np.unique(faces))


def check_closed(points: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    tm = trimesh.Trimesh(points, faces, process=False)
    assert tm.is_watertight
    assert tm.is_winding_consistent
    assert tm.volume > 0
    assert vertex_manifold(faces)
    area = tm.area_faces
    assert area.min() > 1e-3 * np.median(area), "degenerate (needle or zero-area) faces"
    assert len(np.unique(np.sort(faces, 1), axis=0)) == len(faces)
    return tm


def _skin(h: int, w: int, k: int = 1) -> PixelSkin:
    return PixelSkin(np.zeros((h, w, k), np.int32), np.ones((h, w, k), np.float32))


def _sides(ells, cam, skin=None, back_cam=None):
    fv = render_ellipsoids(ells, cam, "front")
    bv = render_ellipsoids(ells, back_cam or cam, "back" if back_cam is None else "front")
    skin = skin or _skin(cam.height, cam.width)
    front = SideInput(fv.mask, fv.normals, fv.depth, skin, fv.labels)
    back = SideInput(
        bv.mask,
        bv.normals,
        bv.depth,
        skin,
        bv.labels,
        camera=back_cam,
        mirrored=back_cam is not None,
    )
    return front, back, fv, bv


def silhouette_iou(points, faces, camera, mask, supersample: int = 4) -> float:
    """IoU of the projected mesh and the mask, as areas (both drawn `supersample` x finer)."""
    k = supersample
    uv = camera.project(points.astype(np.float64)) * k - 0.5  # OpenCV: centres at integers
    img = np.zeros((mask.shape[0] * k, mask.shape[1] * k), np.uint8)
    tri = np.round(uv[faces] * 16).astype(np.int32)
    for t in tri:  # one by one: fillPoly on a list would fill overlaps by parity
        cv2.fillConvexPoly(img, t, 1, lineType=cv2.LINE_8, shift=4)
    got = img > 0
    big = np.kron(mask, np.ones((k, k), bool))
    return float((got & big).sum() / (got | big).sum())


@pytest.mark.parametrize("anchored", [False, True])
def test_sphere_stitched_mesh_is_closed_manifold(anchored):
    """Both rim depths: the exact maps' own, and the contour's (the part meshes' choice)."""
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 200, 200, 400.0)
    front, back, _, _ = _sides([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))], cam)
    kw = (
        {"anchor_contour": True, "rim_depth_iterations": RIM_DEPTH_ITERATIONS}
        if anchored
        else EXACT
    )
    m = build_surface(front, back, cam, triangles=4000, **kw)
    tm = check_closed(m.points, m.faces)
    assert tm.euler_number == 2
    assert len(m.faces) <= 4000
    assert tm.volume == pytest.approx(4 / 3 * np.pi * 0.5**3, rel=0.03)
    r = np.linalg.norm(m.points, axis=1)
    assert np.abs(r - 0.5).max() < 0.02
    # Normals point outwards.
    assert np.einsum("ij,ij->i", m.normals, m.points).min() > 0


def _folded_edges(points: np.ndarray, faces: np.ndarray, degrees: float = 150.0) -> int:
    _, pairs = edge_face_pairs(faces)
    fn = face_normals(np.asarray(points, np.float64), np.asarray(faces, np.int64), unit=True)
    cos = np.einsum("ij,ij->i", fn[pairs[:, 0]], fn[pairs[:, 1]])
    return int(np.count_nonzero(cos < np.cos(np.radians(degrees))))


def _inward_tilted(side: SideInput) -> SideInput:
    """`side` with the normals within 3 px of the rim tilted inward (as the warp hands the
    inner side of a leg): integrated, they run the front behind the back there."""
    near = side.mask & (ndi.distance_transform_edt(side.mask) <= 3)
    n = np.array(side.normals, np.float64)
    n[near, :2] *= -1.0
    return replace(side, normals=n)


def _tilted_sphere(contour_band: float):
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 200, 200, 400.0)
    front, back, _, _ = _sides([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))], cam)
    kw = {"anchor_contour": True, "rim_depth_iterations": RIM_DEPTH_ITERATIONS}
    tilted = (_inward_tilted(front), _inward_tilted(back))
    return build_surface(*tilted, cam, 4000, contour_band=contour_band, **kw)


def _crossed_pixels(m) -> int:
    """Pixels where the integrated front depth lies behind the back's."""
    return int(np.count_nonzero((m.front_depth > m.back_depth)[m.domain]))


def test_contour_band_keeps_inward_tilted_rim_normals_from_crossing():
    """Blended towards the contour's normal, the inward-tilted normals beside the rim no
    longer take the integrated front behind the back."""
    crossed = [_crossed_pixels(_tilted_sphere(band)) for band in (0.0, 3.0)]
    assert crossed[0] > 3000  # measured 4376
    assert crossed[1] <= crossed[0] // 4  # measured 788


def test_front_behind_back_is_parted_into_a_wedge():
    """Where the integrated front runs behind the back, the two sheets are pushed apart
    into a wedge instead of meeting in one sheet that folds along the rim."""
    m = _tilted_sphere(0.0)
    assert _crossed_pixels(m) > 3000  # the integrated maps do cross (measured 4376)
    check_closed(m.points, m.faces)
    assert _folded_edges(m.points, m.faces) <= 10  # measured 3; 142 met in one sheet


def test_undecimated_grid_is_closed_on_awkward_masks():
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[:120, :120]
    noisy = ((xx - 60) ** 2 / 3 + (yy - 60) ** 2 < 45**2) ^ (rng.random((120, 120)) < 0.04)
    disk = (xx - 40) ** 2 + (yy - 40) ** 2 < 20**2
    thin = (np.abs(xx - 60) < 1.5) | disk | (np.abs(xx - yy) < 2)
    for mask in (noisy, thin):
        dom = meshable_cells(mask)
        g = stitch_grid(dom)
        z = np.select([g.vertex_side == 0, g.vertex_side == 1], [1.0, -1.0], 0.0)
        pts = np.stack([g.cols, -g.rows, z], 1).astype(float)
        tm = trimesh.Trimesh(pts, g.faces, process=False)
        assert tm.is_watertight and tm.is_winding_consistent
        assert vertex_manifold(g.faces)
        assert dom.pixels.sum() > 0.8 * mask.sum() or mask is thin


@pytest.fixture(scope="module")
def person():
    cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 280, 520, 1150.0)
    h, w = cam.height, cam.width
    # Two-joint skin blending with height, 6 influences per pixel over 53 joints.
    rng = np.random.default_rng(0)
    idx = np.broadcast_to(rng.permutation(53)[:6], (h, w, 6)).astype(np.int32).copy()
    t = (np.arange(h, dtype=np.float32) / h)[:, None]
    wts = np.zeros((h, w, 6), np.float32)
    wts[..., 0] = t
    wts[..., 1] = 1 - t
    wts[..., 2:] = 0.01 * rng.random((h, w, 4))
    skin = PixelSkin(idx, wts)
    front, back, fv, bv = _sides(person_ellipsoids(), cam, skin)
    mesh = build_surface(front, back, cam, triangles=12000)
    return cam, fv, bv, idx, mesh


def test_person_mesh_closed_budget_and_silhouette(person, record_property):
    cam, fv, _, _, m = person
    check_closed(m.points, m.faces)
    assert 0.9 * 12000 <= len(m.faces) <= 12000
    iou = silhouette_iou(m.points, m.faces, cam, fv.mask)
    record_property("silhouette_iou", iou)
    assert iou >= 0.97


def test_person_skin_is_top4_normalised_and_follows_pixels(person):
    cam, _, _, idx, m = person
    s = m.skin
    assert s.indices.shape == (len(m.points), 4) and s.indices.dtype == np.int32
    assert s.weights.dtype == np.float32
    assert np.allclose(s.weights.sum(1), 1.0, atol=1e-6)
    assert np.all(np.diff(s.weights, axis=1) <= 1e-7) and s.weights.min() >= 0
    assert set(np.unique(s.indices)) <= set(idx[0, 0].tolist())
    # Main joint: joint 0 (weight t) dominates in the lower half of the image.
    v = cam.project(m.points.astype(np.float64))[:, 1] / cam.height
    main_is_0 = s.indices[:, 0] == idx[0, 0, 0]
    far = np.abs(v - 0.5) > 0.1
    assert np.mean(main_is_0[far] == (v[far] > 0.5)) > 0.98


def test_person_sides_labels_and_pixels(person):
    cam, fv, bv, _, m = person
    tm = trimesh.Trimesh(m.points, m.faces, process=False)
    view = tm.triangles_center - cam.world_from_camera[:3, 3]
    facing = np.einsum("ij,ij->i", tm.face_normals, view) < 0
    assert np.mean(facing == (m.face_side == 0)) > 0.97
    assert 0.4 < np.mean(m.face_side == 0) < 0.6
    # Pixel coordinates land on the vertex's part label (both sides through one camera).
    # (Rim vertices sit on the silhouette's edge, between pixels: left out.)
    px = np.floor(m.pixel).astype(int)
    inside = (px[:, 0] >= 0) & (px[:, 0] < cam.width) & (px[:, 1] >= 0) & (px[:, 1] < cam.height)
    inside &= m.vertex_side != 2
    lab_f = fv.labels[px[inside, 1], px[inside, 0]]
    lab_b = bv.labels[px[inside, 1], px[inside, 0]]
    ok = (m.part_labels[inside] == lab_f) | (m.part_labels[inside] == lab_b)
    assert np.mean(ok) > 0.95
    assert m.front_depth.shape == fv.mask.shape and np.isfinite(m.front_depth[m.domain]).all()


def test_mirrored_back_camera_asymmetric_scene():
    """Back view through a camera behind the person, image flipped: the paper's convention."""
    ells = [*person_ellipsoids(), Ellipsoid((-0.08, 1.25, -0.12), (0.12, 0.16, 0.08), 1)]
    cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 280, 520, 1150.0)
    back_cam = look_camera((0.0, 0.9, -4.2), (0.0, 0.9, 0.0), 280, 520, 1150.0)
    front, back, fv, bv = _sides(ells, cam, back_cam=back_cam)
    m = build_surface(front, back, cam, triangles=8000, **EXACT)
    check_closed(m.points, m.faces)
    err = np.abs(m.back_depth - bv.depth)[m.domain[:, ::-1]]
    assert np.nanmedian(err) < 0.001
    # The backpack (the only thing behind z = -0.14; the torso ends at -0.12) sits at the
    # person's right (x < 0). Its height is underestimated: integrating normals cannot make
    # the depth step at its occluding contour (the paper's self-occlusion case).
    behind = m.points[:, 2] < -0.14
    assert behind.sum() > 20 and np.all(m.points[behind, 0] < 0.05)
    assert silhouette_iou(m.points, m.faces, cam, fv.mask) >= 0.97
    # Back vertices carry back-image (mirrored) coordinates: they see the back camera.
    b = m.vertex_side == 1
    assert np.allclose(m.pixel[b], back_cam.project(m.points[b].astype(np.float64)), atol=1e-3)


def test_empty_or_tiny_silhouette_is_an_operating_range_error():
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 40, 40, 100.0)
    m = np.zeros((40, 40), bool)
    m[10:12, 10:30] = True  # one cell thick: cannot be a closed surface
    s = SideInput(m, np.zeros((40, 40, 3)), np.ones((40, 40)), _skin(40, 40))
    with pytest.raises(OperatingRangeError):
        build_surface(s, s, cam)


def test_deterministic_and_budget_is_a_usage_error():
    from exporter.errors import UsageError

    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 120, 120, 240.0)
    front, back, _, _ = _sides([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.4, 0.3))], cam)
    a = build_surface(front, back, cam, triangles=2000)
    b = build_surface(front, back, cam, triangles=2000)
    for field in ("points", "faces", "normals", "pixel", "face_side", "part_labels"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(a.skin.weights, b.skin.weights)
    with pytest.raises(UsageError):
        build_surface(front, back, cam, triangles=10)


def test_pixels_without_skin_weights_take_the_nearest():
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 120, 120, 240.0)
    idx = np.zeros((120, 120, 2), np.int32)
    idx[..., 1] = 7
    w = np.zeros((120, 120, 2), np.float32)
    w[:, :60] = (1.0, 0.0)  # the right half of the image has no weights at all
    skin = PixelSkin(idx, w)
    front, back, _, _ = _sides([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.4, 0.3))], cam, skin)
    m = build_surface(front, back, cam, triangles=2000)
    assert np.allclose(m.skin.weights.sum(1), 1.0, atol=1e-6)
    assert np.all(m.skin.indices[:, 0] == 0)


def test_interior_premerge_keeps_a_closed_manifold_and_the_surface():
    """2x2 interior blocks contracted before decimation: closed, consistent, same shape."""
    from exporter.grid import merge_interior_blocks

    cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 280, 520, 1150.0)
    fv = render_ellipsoids(person_ellipsoids(), cam, "front")
    dom = meshable_cells(fv.mask)
    g = stitch_grid(dom)
    pts = np.c_[g.cols, g.rows, np.where(g.vertex_side == 1, -1.0, 1.0)].astype(float)
    pts[g.vertex_side == 2, 2] = 0.0
    merged, faces, vmap = merge_interior_blocks(g, dom, pts, g.faces)
    assert len(merged) < 0.5 * len(pts) and len(faces) < 0.5 * len(g.faces)
    assert np.array_equal(np.unique(vmap), np.arange(len(merged)))
    assert np.bincount(vmap).max() == 4  # blocks of four pixels, one side each
    in_block = np.bincount(vmap)[vmap] > 1
    assert in_block.any() and np.all(g.vertex_side[in_block] != 2)  # rim vertices kept
    tm = trimesh.Trimesh(merged, faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and vertex_manifold(faces)
    # The full build with and without it: both closed, same silhouette and depth.
    front, back, fv, _ = _sides(person_ellipsoids(), cam)
    a = build_surface(front, back, cam, triangles=6000, **EXACT)
    b = build_surface(front, back, cam, triangles=6000, premerge=False, **EXACT)
    for m in (a, b):
        check_closed(m.points, m.faces)
        assert silhouette_iou(m.points, m.faces, cam, fv.mask) >= 0.97
    assert len(a.faces) <= 6000 and len(b.faces) <= 6000
    assert len(faces) >= 3 * 6000 and not np.array_equal(a.points, b.points)  # it was used
    assert np.array_equal(a.front_depth, b.front_depth, equal_nan=True)
    # The two decimated surfaces render to the same depth, front and back (pixel size ~4 mm).
    from exporter.maps import render

    for view_side in ("front", "back"):
        da = render(a.points.astype(float), a.faces, cam, view_side).depth
        db = render(b.points.astype(float), b.faces, cam, view_side).depth
        both = np.isfinite(da) & np.isfinite(db) & fv.mask
        diff_mm = np.abs(da[both] - db[both]) * 1000.0
        assert np.median(diff_mm) < 0.5 and np.percentile(diff_mm, 95) < 3.0, view_side


def test_relax_creases_keeps_pixels_and_lowers_a_ridge():
    """A row of a flat grid pulled towards the camera makes a ridge sharper than 90 degrees;
    relaxed along the camera rays it goes, every vertex keeps its pixel and the vertices
    off the ridge stay put."""
    eye = np.array([0.0, 0.0, 3.0])
    n = 9
    x, y = np.meshgrid(np.linspace(-0.2, 0.2, n), np.linspace(-0.2, 0.2, n))
    points = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    faces = np.concatenate(
        [np.stack([i, i + 1, i + n + 1], -1), np.stack([i, i + n + 1, i + n], -1)]
    ).reshape(-1, 3)
    ridge = np.arange(n * n) // n == n // 2
    ray = points - eye
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    points[ridge] -= 0.07 * ray[ridge]  # a ridge of about 110 degrees, no fold
    assert _max_dihedral_deg(points, faces) > 90
    out = relax_creases(points, faces, eye)
    assert _max_dihedral_deg(out, faces) < 90
    moved = (out - eye) / np.linalg.norm(out - eye, axis=1, keepdims=True)
    np.testing.assert_allclose(moved, ray, atol=1e-12)  # same pixel
    np.testing.assert_array_equal(out[~ridge], points[~ridge])
    free = relax_creases(points, faces, eye, on_ray=np.zeros(len(points), bool))
    assert _max_dihedral_deg(free, faces) < 90
    assert np.abs(free[ridge, :2] - points[ridge, :2]).max() > 1e-3  # off its ray
    np.testing.assert_array_equal(free[~ridge], points[~ridge])


def _max_dihedral_deg(points: np.ndarray, faces: np.ndarray) -> float:
    _, pairs = edge_face_pairs(faces)
    n = face_normals(points, faces, unit=True)
    cos = np.einsum("ij,ij->i", n[pairs[:, 0]], n[pairs[:, 1]])
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())


def test_prior_pulls_a_flattened_front_towards_the_template_depth():
    """Normals of a flattened front (an ellipsoid 0.15 m deep) over a sphere's silhouette
    integrate to a flat front; with the template-depth prior (the sphere's depth) the front
    stands ahead of its rim as the sphere does, in part where the prior fades out inside."""
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 200, 200, 400.0)
    front, back, fv, _ = _sides([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))], cam)
    flat = render_ellipsoids([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.15))], cam, "front")
    flat_front = replace(front, normals=flat.normals)
    inside = ndi.distance_transform_edt(fv.mask)
    t = np.clip(inside / (0.5 * inside.max()), 0.0, 1.0)

    def relief(prior: np.ndarray | None) -> float:
        side = replace(flat_front, prior=prior)
        z = build_surface(side, back, cam, triangles=4000, **EXACT).front_depth
        return float(np.nanmax(z) - z[100, 100])  # rim (farthest) minus the centre

    sphere = float(np.nanmax(fv.depth) - fv.depth[100, 100])
    none, whole, faded = relief(None), relief(np.ones(fv.mask.shape)), relief(t * t * (3 - 2 * t))
    assert none < 0.5 * sphere
    assert whole == pytest.approx(sphere, rel=0.05)
    assert none < faded < whole
