"""warp_part end to end on synthetic templates: identity, ellipse onto a sphere, holes, skin."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import trimesh

from exporter.character import PhotoCamera, Skin
from exporter.maps import normal_map, render
from exporter.warp import harmonic_fill, warp_part, warp_skin

SIZE = 200


def _camera() -> PhotoCamera:
    m = np.eye(4)
    m[:3, 3] = [0.0, 0.0, 4.0]
    return PhotoCamera(SIZE, SIZE, 400.0, (SIZE / 2, SIZE / 2), m)


def _sphere_view(side="front", centres=((0.0, 0.0),), r=0.6):
    pts, faces, n = [], [], 0
    for cx, cy in centres:
        s = trimesh.creation.icosphere(subdivisions=4, radius=r)
        pts.append(s.vertices + np.array([cx, cy, 0.0]))
        faces.append(s.faces + n)
        n += len(s.vertices)
    p, f = np.vstack(pts), np.vstack(faces)
    return render(p, f, _camera(), side), p


def _ellipse(axes, angle=0.0, centre=(100, 100)):
    m = np.zeros((SIZE, SIZE), np.uint8)
    cv2.ellipse(m, centre, axes, angle, 0, 360, 1, -1)
    return m.astype(bool)


def test_identical_silhouettes_give_the_identity():
    view, _ = _sphere_view()
    w = warp_part(view, view.mask, theta=0)
    rows, cols = np.nonzero(view.mask)
    xy = np.stack([cols + 0.5, rows + 0.5], 1)
    assert np.abs(w.f[rows, cols] - xy).max() < 1e-6
    assert not w.holes.any()
    assert np.allclose(w.normals[view.mask], normal_map(view)[view.mask], atol=1e-5)


def test_ellipse_onto_circle():
    view, _ = _sphere_view()  # circle of radius ~ 0.6 * 400 / 4 = 60 px (perspective: ~60.5)
    mask = _ellipse((85, 45), angle=20)
    w = warp_part(view, mask)
    rows, cols = np.nonzero(mask)
    f = w.f[rows, cols]
    assert np.isfinite(f).all()
    centre = np.array([100.0, 100.0])
    radius = np.sqrt(view.mask.sum() / np.pi)
    # The outline goes onto the circle, the inside stays inside, the centre near the centre.
    br, bc = np.nonzero(w.boundary)
    rb = np.linalg.norm(w.f[br, bc] - centre, axis=1)
    assert np.abs(rb - radius).max() < 2.0
    assert np.linalg.norm(f - centre, axis=1).max() < radius + 1.0
    assert np.linalg.norm(w.f[100, 100] - centre) < 2.0
    assert w.holes.sum() <= 0.005 * mask.sum()
    # Along the major axis f moves monotonically from one side of the circle to the other.
    t = np.linspace(-80, 80, 81)
    d = np.array([np.cos(np.radians(20)), np.sin(np.radians(20))])
    pr = np.round(centre[1] + t * d[1] - 0.5).astype(int)
    pc = np.round(centre[0] + t * d[0] - 0.5).astype(int)
    proj = (w.f[pr, pc] - centre) @ d
    assert np.all(np.diff(proj) > 0)
    # Warped normals are the sphere's normals where the ray through f(x) meets it.
    d = np.c_[(f[:, 0] - 100) / 400.0, -(f[:, 1] - 100) / 400.0, -np.ones(len(f))]
    o = np.array([0.0, 0.0, 4.0])
    a, b, c = (d * d).sum(1), 2 * d @ o, o @ o - 0.36
    t_hit = (-b - np.sqrt(np.maximum(b * b - 4 * a * c, 0))) / (2 * a)
    expect = (o + t_hit[:, None] * d) / 0.6
    inner = np.linalg.norm(f - centre, axis=1) < 0.8 * radius
    assert np.abs(w.normals[rows, cols][inner] - expect[inner]).max() < 0.02
    # Depth on the outline is the rim depth (~ camera distance), in the inside nearer.
    # (rim of a 0.6 m sphere 4 m away at depth 3.91; boundary pixels sit up to ~1 px inside it)
    zb = w.boundary_depth[w.boundary]
    assert zb.min() > 3.6 and zb.max() < 4.0
    assert abs(w.depth[100, 100] - 3.4) < 0.01


def test_back_side_reuses_the_matching_and_faces_away():
    front, _ = _sphere_view("front")
    back, _ = _sphere_view("back")
    mask = _ellipse((70, 50))
    wf = warp_part(front, mask)
    wb = warp_part(back, mask, reuse=wf)
    assert wb.side == "back" and np.array_equal(wb.f, wf.f, equal_nan=True)
    assert np.array_equal(wb.phi, wf.phi)
    assert (wb.normals[100, 100, 2] < -0.9) and (wf.normals[100, 100, 2] > 0.9)
    assert wb.depth[100, 100] > wf.depth[100, 100] + 1.0  # the far side of the sphere
    fresh = warp_part(back, mask)
    assert np.allclose(fresh.f[mask], wf.f[mask], atol=1e-5)


def _peanut():
    """A smooth peanut (no creases): its silhouette has a concave waist that warps leave."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    v = np.asarray(s.vertices) * np.array([0.95, 0.5, 0.5])
    v[:, 1:] *= (1 - 0.45 * np.exp(-((v[:, 0] / 0.3) ** 2)))[:, None]
    return render(v, s.faces, _camera(), "front"), v


def test_holes_are_filled_smoothly():
    view, pts = _peanut()
    mask = _ellipse((95, 60))  # convex: covers the waist, where f leaves the template
    w = warp_part(view, mask)
    assert w.holes.any() and not (w.holes & ~mask).any()
    n = w.normals[mask]
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)
    assert np.isfinite(w.depth[mask]).all()
    # Smooth: away from the outline (where the rim itself is steep), steps between neighbouring
    # pixels in and at the edge of the holes are no larger than the template's own steps
    # elsewhere (no seams), and small on average.
    hole = w.holes
    inner = cv2.erode(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    for axis in (0, 1):
        step = np.linalg.norm(w.normals - np.roll(w.normals, 1, axis=axis), axis=-1)
        pair = inner & np.roll(inner, 1, axis=axis)
        at_hole = pair & (hole | np.roll(hole, 1, axis=axis))
        known = pair & ~hole & ~np.roll(hole, 1, axis=axis)
        assert step[at_hole].max() <= step[known].max() + 1e-6
        assert step[at_hole].mean() < 0.1
    # Skin in holes: weights sum to 1 and stay within the ring's range (maximum principle).
    wx = np.clip((pts[:, 0] + 1) / 2, 0, 1)
    skin = Skin(
        np.stack([np.zeros(len(pts)), np.ones(len(pts))], 1).astype(np.int32),
        np.stack([1 - wx, wx], 1).astype(np.float32),
    )
    rows, cols = np.nonzero(mask)
    s = warp_skin(w, view, skin, rows, cols, max_influences=2)
    assert np.allclose(s.weights.sum(1), 1, atol=1e-5)
    assert np.all(s.weights[:, 0] >= s.weights[:, 1] - 1e-7)
    w1 = np.where(s.indices == 1, s.weights, 0).sum(1)
    in_hole = w.holes[rows, cols]
    assert 0.3 < w1[in_hole].mean() < 0.7  # the waist sits between the two lobes


def test_harmonic_fill_is_linear_exact_and_bounded():
    h, wd = 50, 60
    yy, xx = np.mgrid[:h, :wd].astype(float)
    lin = 2 * xx - 3 * yy
    known = np.ones((h, wd), bool)
    known[10:30, 15:40] = False
    region = np.ones((h, wd), bool)
    out = harmonic_fill(np.where(known, lin, 0), known, region)
    assert np.abs(out - lin).max() < 1e-9
    rnd = np.random.default_rng(0).uniform(0, 1, (h, wd))
    out = harmonic_fill(rnd, known, region)
    ring = known & ~np.pad(known, 1)[1:-1, 1:-1]  # whatever is known bounds the fill
    assert out[~known].min() >= rnd[known].min() and out[~known].max() <= rnd[known].max()
    del ring
    lap = 4 * out[1:-1, 1:-1] - out[:-2, 1:-1] - out[2:, 1:-1] - out[1:-1, :-2] - out[1:-1, 2:]
    assert np.abs(lap[~known[1:-1, 1:-1]]).max() < 1e-9


def test_part_labels_and_errors():
    view, pts = _sphere_view()
    labels = (pts[:, 0] > 0).astype(np.int16)  # label 1 = right half in the image
    mask = _ellipse((30, 50), centre=(135, 100))
    w = warp_part(view, mask, [1], vertex_labels=labels)
    assert w.labels == (1,)
    assert (w.template_mask & (np.arange(SIZE) < 98)[None, :]).sum() == 0
    assert np.nanmin(w.f[..., 0]) > 97
    with pytest.raises(ValueError):
        warp_part(view, np.zeros((SIZE, SIZE), bool))
    with pytest.raises(ValueError):
        warp_part(view, np.ones((10, 10), bool))
    with pytest.raises(ValueError):
        warp_part(view, mask, [1])  # labels without vertex labels
    two = _ellipse((20, 20), centre=(50, 100)) | _ellipse((20, 20), centre=(150, 100))
    with pytest.raises(ValueError, match="separate pieces"):
        warp_part(view, two)
    speck = _ellipse((60, 40))
    speck[5, 5] = True  # a stray pixel is tolerated
    assert warp_part(view, speck).mask[5, 5]


def test_harmonic_values_are_the_fill_at_the_unknown_pixels():
    from exporter.warp.holes import harmonic_values

    rng = np.random.default_rng(5)
    region = rng.random((40, 50)) < 0.85
    known = region & (rng.random((40, 50)) < 0.4)
    vals = rng.random((40, 50, 3))
    full = harmonic_fill(vals, known, region)
    rows, cols, sol = harmonic_values(known, region, lambda r, c: vals[r, c], 3)
    assert np.array_equal(np.c_[rows, cols], np.argwhere(region & ~known))
    assert np.array_equal(sol, full[rows, cols])
    assert np.array_equal(full[~(region & ~known)], vals[~(region & ~known)])
