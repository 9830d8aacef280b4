"""Mean-value coordinates (Floater 2003) and the MVC warp f(x) = Σ λ_i(x) q_i of Photo Wake-Up.

Weights use the numerically stable form of Hormann & Floater (2006): with d_i = p_i − x,
r_i = |d_i|, A_i = det(d_i, d_{i+1}) / 2 and D_i = d_i · d_{i+1},
tan(α_i / 2) = (r_i r_{i+1} − D_i) / (2 A_i) = 2 A_i / (r_i r_{i+1} + D_i) (each used where
it has no cancellation) and w_i = (tan(α_{i−1}/2) + tan(α_i/2)) / r_i,
λ = w / Σ w. Points on a vertex take that vertex's value and points on an edge the linear
interpolation along it (the limit of MVC there), so the warp is continuous up to and on the
boundary. Both polygon orientations work (the signs cancel in λ).

`mvc_interpolate` is the exact evaluation (blocked over points, memory bounded).
`mvc_warp_mask` evaluates all pixels of a region, by default with a far-field thinning of
the polygon per pixel tile (edges near the tile exact, far ones coarsened with a bounded
chord-to-distance ratio); its error against the exact evaluation is measured in
tests/test_warp_mvc.py and tools/bench_warp.py.
"""

from __future__ import annotations

import numpy as np

_BLOCK = 1 << 20  # point × vertex pairs per block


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
    """MVC interpolation for a block of points, summed edge by edge.

    Σ_i w_i v_i = Σ_i tan(α_i/2) (v_i / r_i + v_{i+1} / r_{i+1}), so per (point, edge) pair only
    a few elementwise array passes are needed (no BLAS: its threads crawl on a busy machine).
    Points where this
    is not finite (on a vertex or exactly on an edge) are redone by `_careful`.
    """
    ext = np.vstack([poly, poly[:1]])
    dx = ext[None, :, 0] - x[:, None, 0]  # (P, N + 1)
    dy = ext[None, :, 1] - x[:, None, 1]
    r = np.sqrt(dx * dx + dy * dy)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        det = dx[:, :-1] * dy[:, 1:] - dy[:, :-1] * dx[:, 1:]
        dot = dx[:, :-1] * dx[:, 1:] + dy[:, :-1] * dy[:, 1:]
        rr = r[:, :-1] * r[:, 1:]
        # tan(α/2) = det / (rr + dot) = (rr − dot) / det: the first has no cancellation when
        # dot >= 0, the second when dot < 0 (the rare pairs of an edge right next to x).
        t = det / (rr + dot)
        back = dot < 0
        if back.any():
            t[back] = (rr[back] - dot[back]) / det[back]
        g = 1.0 / r
        den = (t * (g[:, :-1] + g[:, 1:])).sum(1)
        res = np.empty((len(x), vals.shape[1]))
        vext = np.vstack([vals, vals[:1]])
        for c in range(vals.shape[1]):
            h = g * vext[None, :, c]
            res[:, c] = (t * (h[:, :-1] + h[:, 1:])).sum(1)
        res /= den[:, None]
    bad = ~np.all(np.isfinite(res), axis=1)
    if bad.any():
        res[bad] = _careful(x[bad], poly, vals)
    return res


def _careful(x: np.ndarray, poly: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """Points on (or numerically at) a vertex or an edge: the boundary's own values there."""
    out = np.empty((len(x), vals.shape[1]))
    nxt = np.roll(poly, -1, axis=0)
    vnext = np.roll(vals, -1, axis=0)
    for k, p in enumerate(x):
        d, dn = poly - p, nxt - p
        r, rn = np.hypot(d[:, 0], d[:, 1]), np.hypot(dn[:, 0], dn[:, 1])
        v = int(np.argmin(r))
        if r[v] <= 1e-12 * (1.0 + np.abs(poly).max()):
            out[k] = vals[v]
            continue
        # The edge whose segment passes closest to the point: interpolate linearly along it.
        seg = nxt - poly
        s = np.clip(((p - poly) * seg).sum(1) / np.maximum((seg * seg).sum(1), 1e-300), 0, 1)
        gap = np.hypot(*(poly + s[:, None] * seg - p).T)
        e = int(np.argmin(gap))
        tt = r[e] / (r[e] + rn[e])
        out[k] = (1 - tt) * vals[e] + tt * vnext[e]
    return out


def mvc_warp_mask(
    mask: np.ndarray,
    poly: np.ndarray,
    values: np.ndarray,
    *,
    theta: float = 0.1,
    tile: int = 16,
) -> np.ndarray:
    """MVC interpolant at the centre of every pixel of `mask`: (H, W, C) float32, NaN outside.

    Fast path with error control (``theta > 0``): pixels are taken tile by tile
    (`tile` × `tile`); for each tile, polygon vertices at distance δ from it are thinned to
    every 2^ℓ-th one with 2^ℓ · h ≤ θ · δ (h = mean edge length), so edges near the tile
    are exact and far ones are chords no longer than θ times their distance (a Barnes–Hut
    style far field). Error against the exact evaluation (``theta=0``) is about 0.1 px max
    at θ = 0.1 on a body outline (tests/test_warp_mvc.py, tools/bench_warp.py).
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
    if theta <= 0:
        out[rows, cols] = mvc_interpolate(np.stack([cols + 0.5, rows + 0.5], 1), poly, vals)
        return out
    spacing = float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).mean())
    index = np.arange(len(poly))
    tiles_x = -(-w // tile)
    key = (rows // tile) * tiles_x + cols // tile
    order = np.argsort(key, kind="stable")
    key, rows, cols = key[order], rows[order], cols[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    half_diag = tile / np.sqrt(2.0)
    for a, b in zip(starts, ends, strict=True):
        r, c = rows[a:b], cols[a:b]
        centre = np.array([(c[0] // tile + 0.5) * tile, (r[0] // tile + 0.5) * tile])
        delta = np.maximum(np.hypot(*(poly - centre).T) - half_diag, 0.0)
        level = np.floor(np.log2(np.maximum(theta * delta / spacing, 1.0))).astype(np.int64)
        keep = (index & ((1 << np.minimum(level, 30)) - 1)) == 0
        out[r, c] = _block(np.stack([c + 0.5, r + 0.5], 1), poly[keep], vals[keep])
    return out
