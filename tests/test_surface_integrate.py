"""Normal integration: analytic shapes, and the paper's not-flatter-than-warped-depth check."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage as ndi

from exporter.errors import OperatingRangeError
from exporter.surface import PixelSkin, SideInput, build_surface
from exporter.surface.integrate import integrate_depth, log_depth_gradients
from exporter.surface.synthetic import Ellipsoid, look_camera, person_ellipsoids, render_ellipsoids


def _rim(mask: np.ndarray) -> np.ndarray:
    return mask & ~ndi.binary_erosion(mask)


@pytest.mark.parametrize("side", ["front", "back"])
@pytest.mark.parametrize(
    "shape",
    [
        Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.5)),
        Ellipsoid((0.1, -0.05, 0.0), (0.45, 0.3, 0.25), roll_deg=30.0),
    ],
)
def test_integrated_depth_matches_analytic_shape(side, shape, record_property):
    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 320, 320, 560.0)
    v = render_ellipsoids([shape], cam, side)
    z = integrate_depth(v.mask, _rim(v.mask), v.normals, v.depth, cam.focal_px, cam.principal)
    err_mm = np.abs(z - v.depth)[v.mask] * 1000.0
    record_property("mean_mm", float(err_mm.mean()))
    record_property("max_mm", float(err_mm.max()))
    # Pixels are ~5.4 mm here. Edge slopes from mean normals are exact on circular arcs,
    # so the sphere is exact to rounding; the ellipsoid keeps a sub-millimetre error.
    assert err_mm.mean() < 1.0
    assert err_mm.max() < 5.0
    assert np.isnan(z[~v.mask]).all()


def test_perspective_gradients_match_finite_differences():
    cam = look_camera((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), 200, 200, 300.0)
    v = render_ellipsoids([Ellipsoid((0.2, 0.1, 0.0), (0.4, 0.35, 0.3))], cam, "front")
    gx, gy = log_depth_gradients(v.normals, cam.focal_px, cam.principal, v.mask)
    g = np.log(v.depth)
    inner = ndi.binary_erosion(v.mask, iterations=15)
    fd_x = np.gradient(g, axis=1)[inner]
    fd_y = np.gradient(g, axis=0)[inner]
    assert np.abs(gx[inner] - fd_x).max() < 0.05 * np.abs(fd_x).max() + 1e-5
    assert np.abs(gy[inner] - fd_y).max() < 0.05 * np.abs(fd_y).max() + 1e-5


def test_wide_angle_sphere_is_exact():
    """Strong perspective (90 degree view, close): log-depth integration stays exact."""
    cam = look_camera((0.0, 0.0, 1.6), (0.0, 0.0, 0.0), 300, 300, 150.0)
    v = render_ellipsoids([Ellipsoid((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))], cam, "front")
    z = integrate_depth(v.mask, _rim(v.mask), v.normals, v.depth, cam.focal_px, cam.principal)
    # An orthographic model is off by centimetres here (the rays fan out by +-40 degrees).
    assert np.abs(z - v.depth)[v.mask].max() < 1e-4


def test_no_boundary_is_an_operating_range_error():
    m = np.zeros((8, 8), bool)
    with pytest.raises(OperatingRangeError):
        integrate_depth(m, m, np.zeros((8, 8, 3)), np.ones((8, 8)), 100.0, (4.0, 4.0))


def _stretched(a: np.ndarray, cx: float, factor: float) -> np.ndarray:
    """Sample `a` at f(x) = (cx + (x - cx) / factor, y): the inverse warp of a widening."""
    w = a.shape[1]
    xs = cx + (np.arange(w) + 0.5 - cx) / factor - 0.5
    i = np.clip(np.round(xs).astype(int), 0, w - 1)
    return a[:, i]


def test_integrated_depth_is_not_flatter_than_warped_template_depth(record_property):
    """Paper Fig. 3: a silhouette wider than the template must not give a flat body."""
    cam = look_camera((0.0, 1.0, 4.5), (0.0, 1.0, 0.0), 300, 460, 1000.0)
    ells = person_ellipsoids()
    sides = []
    for side in ("front", "back"):
        v = render_ellipsoids(ells, cam, side)
        cx = cam.principal[0]
        mask = _stretched(v.mask, cx, 1.3)
        h, w = mask.shape
        skin = PixelSkin(np.zeros((h, w, 1), np.int32), np.ones((h, w, 1), np.float32))
        sides.append(
            SideInput(
                mask=mask,
                normals=_stretched(v.normals, cx, 1.3),
                template_depth=_stretched(v.depth, cx, 1.3),
                skin=skin,
                labels=_stretched(v.labels, cx, 1.3),
            )
        )
    integ = build_surface(*sides, cam, triangles=5000)
    flat = build_surface(*sides, cam, triangles=5000, integrate=False)
    # Head row and torso row through their centres.
    rows = [round(r) for r in cam.project(np.array([[0, 1.62, 0], [0, 1.22, 0]]))[:, 1]]
    for name, r in zip(("head", "torso"), rows, strict=True):
        zi = integ.front_depth[r][np.isfinite(integ.front_depth[r])]
        zf = flat.front_depth[r][np.isfinite(flat.front_depth[r])]
        ri, rf = np.ptp(zi), np.ptp(zf)
        record_property(f"{name}_range_integrated_mm", float(ri * 1000))
        record_property(f"{name}_range_template_mm", float(rf * 1000))
        assert ri > 1.1 * rf, (name, ri, rf)


def test_depth_solver_matches_a_direct_double_precision_solve():
    """The red-black Schur complement with single-precision factors, refined, gives the
    double-precision least-squares solution of the full system."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from exporter.surface.integrate import DepthSolver

    yy, xx = np.mgrid[:90, :120]
    domain = ((xx - 60) / 50.0) ** 2 + ((yy - 45) / 38.0) ** 2 <= 1.0
    domain[40:50, 20:30] = False  # a hole: a second boundary loop
    boundary = domain & ~ndi.binary_erosion(domain)
    rng = np.random.default_rng(3)
    qx = rng.normal(0.0, 0.01, (90, 119))
    qy = rng.normal(0.0, 0.01, (89, 120))
    bd = np.where(boundary, rng.uniform(2.0, 2.2, domain.shape), np.nan)
    z = DepthSolver(domain, boundary).solve(qx, qy, bd)
    # Reference: the normal equations of all edge rows, Dirichlet rows eliminated, spsolve.
    idx = np.full(domain.shape, -1)
    idx[domain] = np.arange(domain.sum())
    hz, vt = domain[:, :-1] & domain[:, 1:], domain[:-1] & domain[1:]
    i0 = np.r_[idx[:, :-1][hz], idx[:-1][vt]]
    i1 = np.r_[idx[:, 1:][hz], idx[1:][vt]]
    q = np.r_[qx[hz], qy[vt]]
    e = np.arange(len(q))
    a = sp.csr_matrix((np.r_[np.ones(len(e)), -np.ones(len(e))], (np.r_[e, e], np.r_[i1, i0])))
    fixed = boundary[domain]
    g = np.zeros(domain.sum())
    g[fixed] = np.log(bd[boundary])
    af, ab = a[:, ~fixed], a[:, fixed]
    g[~fixed] = spla.spsolve((af.T @ af).tocsc(), af.T @ (q - ab @ g[fixed]))
    ref = np.full(domain.shape, np.nan)
    ref[domain] = np.exp(g)
    assert np.nanmax(np.abs(z - ref) / ref) < 1e-10
    assert np.array_equal(np.isnan(z), ~domain)


@pytest.mark.parametrize("side", ["front", "back"])
def test_contour_steps_reach_the_rim_pixel_centres_of_a_sphere(side):
    """From the sphere's occluding contour inwards to each rim pixel centre: the contour's
    depth plus the step is the sphere's depth there, where the contour's depth alone is
    centimetres off (the ledges a pixel staircase would leave on a wall). Exact (a circular
    arc's chord) once the pixel is far enough in for the grazing clamp not to bind."""
    from exporter.surface.integrate import contour_log_depth_steps

    cam = look_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 320, 320, 560.0)
    radius, dist = 0.5, 3.0
    v = render_ellipsoids([Ellipsoid((0.0, 0.0, 0.0), (radius,) * 3)], cam, side)
    rows, cols = np.nonzero(_rim(v.mask))
    centre = np.asarray(cam.principal)
    r_img = cam.focal_px * radius / np.sqrt(dist**2 - radius**2)
    radial = np.stack([cols + 0.5, rows + 0.5], 1) - centre
    outward = radial / np.linalg.norm(radial, axis=1, keepdims=True)
    contour_xy = centre + r_img * outward
    z_contour = (dist**2 - radius**2) / dist  # camera depth of the tangent circle
    q = contour_log_depth_steps(
        v.normals, v.mask, rows, cols, contour_xy, outward, cam.focal_px, cam.principal
    )
    truth = v.depth[rows, cols]
    stepped = np.abs(z_contour * np.exp(q) - truth) * 1000.0
    anchored = np.abs(z_contour - truth) * 1000.0
    assert np.median(anchored) > 20.0  # mm: what a rim pixel anchored on the contour is off
    assert np.median(stepped) < 0.2 * np.median(anchored)
    inside = np.linalg.norm(radial, axis=1) < r_img - 0.5  # pixels: clamp not binding
    assert inside.sum() > 100
    assert stepped[inside].max() < 0.5
