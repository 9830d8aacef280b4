"""Mean-value coordinates (Floater 2003) and the MVC warp f(x) = Σ λ_i(x) q_i of Photo Wake-Up.

Weights use the numerically stable form of Hormann & Floater (2006): with d_i = p_i − x,
r_i = |d_i|, A_i = det(d_i, d_{i+1}) / 2 and D_i = d_i · d_{i+1},
tan(α_i / 2) = (r_i r_{i+1} − D_i) / (2 A_i) = 2 A_i / (r_i r_{i+1} + D_i) (each used where
it has no cancellation) and w_i = (tan(α_{i−1}/2) + tan(α_i/2)) / r_i,
λ = w / Σ w. Points on a vertex take that vertex's value and points on an edge the linear
interpolation along it (the limit of MVC there), so the warp is continuous up to and on the
boundary. Both polygon orientations work (the signs cancel in λ).

`mvc_interpolate` is the exact evaluation (blocked over points, memory bounded).
`mvc_warp_mask` is the fast path for all pixels of a region: exact within a band along the
boundary, bilinear interpolation of exact values on a coarse grid inside (MVC interpolants
are smooth away from the boundary); its error against the exact evaluation is measured in
tests/test_warp_mvc.py and tools/bench_warp.py.
"""

from __future__ import annotations

import cv2
import numpy as np

_BLOCK = 1 << 20  # point × vertex pairs per block
_ON_EDGE = 1e-10  # |sin α| below this (and cos α < 0) means the point lies on the edge


def mvc_weights(x: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(P, N) mean-value coordinates of points `x` (P, 2) w.r.t. polygon `poly` (N, 2)."""
    return mvc_interpolate(x, poly, np.eye(len(poly)))


def mvc_interpolate(x: np.ndarray, poly: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Σ_i λ_i(x) values_i for points `x` (P, 2): returns (P, C) for `values` (N, C)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    poly = np.asarray(poly, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    squeeze = values.ndim == 1
    vals = values[:, None] if squeeze else values
    n = len(poly)
    out = np.empty((len(x), vals.shape[1]), dtype=np.float64)
    step = max(1, _BLOCK // n)
    for a in range(0, len(x), step):
        out[a : a + step] = _block(x[a : a + step], poly, vals)
    return out[:, 0] if squeeze else out


def _block(x: np.ndarray, poly: np.ndarray, vals: np.ndarray) -> np.ndarray:
    d = poly[None, :, :] - x[:, None, :]  # (P, N, 2)
    r = np.hypot(d[..., 0], d[..., 1])
    dn = np.roll(d, -1, axis=1)
    rn = np.roll(r, -1, axis=1)
    det = d[..., 0] * dn[..., 1] - d[..., 1] * dn[..., 0]  # 2 A_i
    dot = (d * dn).sum(-1)  # D_i
    rr = r * rn
    on_vertex = r <= 1e-12 * (1.0 + np.abs(poly).max())
    on_edge = (np.abs(det) <= _ON_EDGE * np.maximum(rr, 1e-300)) & (dot < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        # tan(α/2) = det / (rr + dot) = (rr − dot) / det: use the form without cancellation.
        tan_half = np.where(dot >= 0, det / (rr + dot), (rr - dot) / det)
        tan_half = np.where(on_edge | on_vertex | np.roll(on_vertex, -1, axis=1), 0.0, tan_half)
        w = (np.roll(tan_half, 1, axis=1) + tan_half) / r
    w = np.where(np.isfinite(w), w, 0.0)
    res = (w @ vals) / w.sum(1, keepdims=True)
    # Exact boundary cases: on an edge, interpolate linearly; on a vertex, take its value.
    special = on_edge.any(1) | on_vertex.any(1)
    if special.any():
        rows = np.flatnonzero(special)
        for p in rows:
            vtx = np.flatnonzero(on_vertex[p])
            if len(vtx):
                res[p] = vals[vtx[0]]
                continue
            e = np.flatnonzero(on_edge[p])[0]
            e1 = (e + 1) % len(poly)
            t = r[p, e] / (r[p, e] + r[p, e1])
            res[p] = (1 - t) * vals[e] + t * vals[e1]
    return res


def mvc_warp_mask(
    mask: np.ndarray,
    poly: np.ndarray,
    values: np.ndarray,
    *,
    grid: int = 4,
    band: float | None = None,
) -> np.ndarray:
    """MVC interpolant at the centre of every pixel of `mask`: (H, W, C) float32, NaN outside.

    Exact for pixels within `band` pixels of the region's edge (default 3 × the larger of
    `grid` and the polygon's mean edge length, where MVC still ripples at the scale of the
    boundary samples); elsewhere
    bilinear interpolation of exact values at the nodes of a `grid`-pixel lattice. ``grid=1``
    evaluates every pixel exactly.
    """
    mask = np.asarray(mask, dtype=bool)
    poly = np.asarray(poly, dtype=np.float64)
    vals = np.asarray(values, dtype=np.float64)
    vals = vals[:, None] if vals.ndim == 1 else vals
    h, w = mask.shape
    out = np.full((h, w, vals.shape[1]), np.nan, dtype=np.float32)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return out
    if grid <= 1:
        out[rows, cols] = mvc_interpolate(np.stack([cols + 0.5, rows + 0.5], 1), poly, vals)
        return out
    if band is None:
        spacing = float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).mean())
        band = 3.0 * max(grid, spacing)
    dist = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    near = mask & (dist <= band)
    fr, fc = np.nonzero(mask & ~near)
    if len(fr):
        # Lattice nodes at pixel centres (g·k + 0.5) covering the far pixels' cells.
        g = grid
        r0, c0 = fr.min() // g * g, fc.min() // g * g
        nr = (fr.max() - r0) // g + 2
        nc = (fc.max() - c0) // g + 2
        cell_r, cell_c = (fr - r0) // g, (fc - c0) // g
        need = np.zeros((nr, nc), dtype=bool)
        for dr in (0, 1):
            for dc in (0, 1):
                need[cell_r + dr, cell_c + dc] = True
        nodes_r, nodes_c = np.nonzero(need)
        node_xy = np.stack([c0 + nodes_c * g + 0.5, r0 + nodes_r * g + 0.5], 1)
        node_val = np.zeros((nr, nc, vals.shape[1]))
        node_val[nodes_r, nodes_c] = mvc_interpolate(node_xy, poly, vals)
        tr = ((fr - r0) % g / g)[:, None]
        tc = ((fc - c0) % g / g)[:, None]
        v = (
            node_val[cell_r, cell_c] * (1 - tr) * (1 - tc)
            + node_val[cell_r, cell_c + 1] * (1 - tr) * tc
            + node_val[cell_r + 1, cell_c] * tr * (1 - tc)
            + node_val[cell_r + 1, cell_c + 1] * tr * tc
        )
        out[fr, fc] = v
    nr_, nc_ = np.nonzero(near)
    out[nr_, nc_] = mvc_interpolate(np.stack([nc_ + 0.5, nr_ + 0.5], 1), poly, vals)
    return out
