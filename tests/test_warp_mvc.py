"""Mean-value coordinates: Lagrange, linear precision, continuity at edges, fast path error."""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi

from exporter.warp.contour import outer_boundary, resample, signed_area
from exporter.warp.mvc import mvc_interpolate, mvc_warp_mask, mvc_weights


def _star(n=60, centre=(100.0, 90.0)):
    t = 2 * np.pi * np.arange(n) / n
    r = 60 + 20 * np.cos(5 * t)  # non-convex
    return np.c_[centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)]


def test_partition_of_unity_lagrange_and_linear_precision():
    poly = _star()
    rng = np.random.default_rng(1)
    x = rng.uniform(60, 140, (500, 2))
    lam = mvc_weights(x, poly)
    assert np.allclose(lam.sum(1), 1, atol=1e-12)
    assert np.allclose(mvc_weights(poly, poly), np.eye(len(poly)), atol=1e-12)
    # Identity for identical polygons and exact reproduction of any affine map.
    assert np.abs(mvc_interpolate(x, poly, poly) - x).max() < 1e-9
    a = np.array([[1.3, -0.4], [0.2, 0.7]])
    b = np.array([5.0, -3.0])
    assert np.abs(mvc_interpolate(x, poly, poly @ a.T + b) - (x @ a.T + b)).max() < 1e-9
    # Also for the opposite orientation and for points outside the polygon.
    out = np.array([[0.0, 0.0], [250.0, 30.0]])
    rev = poly[::-1]
    assert np.abs(mvc_interpolate(out, rev, rev @ a.T + b) - (out @ a.T + b)).max() < 1e-8


def test_continuous_up_to_and_on_an_edge():
    poly = _star()
    vals = np.random.default_rng(2).normal(size=(len(poly), 3))
    i = 7
    mid = 0.3 * poly[i] + 0.7 * poly[i + 1]
    target = 0.3 * vals[i] + 0.7 * vals[i + 1]
    edge = poly[i + 1] - poly[i]
    inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
    if signed_area(poly) < 0:
        inward = -inward
    prev = None
    for d in [1e-1, 1e-2, 1e-3, 1e-5, 1e-7, 1e-9, 1e-11, 0.0]:
        v = mvc_interpolate((mid + d * inward)[None], poly, vals)[0]
        err = np.abs(v - target).max()
        assert err <= 50 * d + 1e-9, (d, err)
        if prev is not None:
            assert np.abs(v - prev).max() <= 50 * max(d, 1e-12) * 10 + 1e-9
        prev = v
    # Exactly on a vertex.
    assert np.allclose(mvc_interpolate(poly[3:4], poly, vals), vals[3])


def _ellipse_mask(h=240, w=260):
    m = np.zeros((h, w), np.uint8)
    cv2.ellipse(m, (130, 120), (110, 70), 15, 0, 360, 1, -1)
    return m.astype(bool)


def _wobbly_warp():
    """(mask, polygon, target, exact f): a strongly non-linear warp, the ellipse outline onto
    a wobbly circle, with its exact (θ = 0) inverse warp."""
    mask = _ellipse_mask()
    poly = resample(outer_boundary(mask), 300)
    t = 2 * np.pi * np.arange(300) / 300
    target = np.c_[130 + 70 * np.cos(t) * (1 + 0.2 * np.sin(3 * t)), 120 + 70 * np.sin(t)]
    return mask, poly, target, mvc_warp_mask(mask, poly, target, theta=0)


def test_fast_path_error_against_exact():
    mask, poly, target, exact = _wobbly_warp()
    fast = mvc_warp_mask(mask, poly, target)
    err = np.linalg.norm(fast - exact, axis=-1)[mask]
    # Measured: max ~0.015 px, mean ~0.003 px (of a ~140 px wide warp).
    assert err.max() < 0.1 and err.mean() < 0.01
    assert np.isnan(fast[~mask]).all() and np.isfinite(fast[mask]).all()
    finer = np.linalg.norm(mvc_warp_mask(mask, poly, target, theta=0.05) - exact, axis=-1)[mask]
    coarse = np.linalg.norm(mvc_warp_mask(mask, poly, target, theta=0.3) - exact, axis=-1)[mask]
    assert finer.mean() < err.mean() < coarse.mean()
    assert coarse.max() < 2.0


def test_interior_interpolation_is_not_worse_than_evaluating_every_pixel():
    """The cubic interior (from nodes at θ/2) beats the plain far field at every pixel."""
    mask, poly, target, exact = _wobbly_warp()
    for theta in (0.1, 0.3):
        fast = mvc_warp_mask(mask, poly, target, theta=theta)
        every = mvc_warp_mask(mask, poly, target, theta=theta, interior_px=np.inf)
        err = np.linalg.norm(fast - exact, axis=-1)[mask]
        err_every = np.linalg.norm(every - exact, axis=-1)[mask]
        # Measured at θ = 0.1: 0.015 / 0.0026 px (max / mean) against 0.035 / 0.0050 px.
        assert err.max() <= err_every.max() and err.mean() <= err_every.mean()
        assert np.isfinite(fast[mask]).all() and np.isnan(fast[~mask]).all()
    # Pixels near the boundary are evaluated as before (no interpolation there).
    band = mask & ~ndi.binary_erosion(mask, iterations=6) & ~_even_even(mask.shape)
    a = mvc_warp_mask(mask, poly, target)[band]
    b = mvc_warp_mask(mask, poly, target, interior_px=np.inf)[band]
    assert np.abs(a - b).max() < 1e-4


def _even_even(shape):
    out = np.zeros(shape, bool)
    out[::2, ::2] = True
    return out
