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

import cv2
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
    """MVC interpolation for a block of points.

    w_i = (tan(α_{i−1}/2) + tan(α_i/2)) / r_i per (point, vertex) pair, in a few in-place
    elementwise passes; Σ_i w_i [v_i, 1] by einsum (no BLAS: its threads crawl on a busy
    machine). Points where this is not finite (on a vertex or exactly on an edge) are
    redone by `_careful`.
    """
    ext = np.vstack([poly, poly[:1]])
    dx = ext[None, :, 0] - x[:, None, 0]  # (P, N + 1)
    dy = ext[None, :, 1] - x[:, None, 1]
    r = dx * dx
    r += dy * dy
    np.sqrt(r, out=r)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        det = dx[:, :-1] * dy[:, 1:]
        det -= dy[:, :-1] * dx[:, 1:]
        dot = dx[:, :-1] * dx[:, 1:]
        dot += dy[:, :-1] * dy[:, 1:]
        rr = r[:, :-1] * r[:, 1:]
        # tan(α/2) = det / (rr + dot) = (rr − dot) / det: the first has no cancellation when
        # dot >= 0, the second when dot < 0 (the rare pairs of an edge right next to x).
        back = dot < 0
        t = rr + dot
        np.divide(det, t, out=t)
        if back.any():
            t[back] = (rr[back] - dot[back]) / det[back]
        w = np.empty_like(t)  # tan(α_{i−1}/2) + tan(α_i/2), over the N vertices
        w[:, 1:] = t[:, :-1]
        w[:, 0] = t[:, -1]
        w += t
        w /= r[:, :-1]
        sums = np.einsum("pn,nc->pc", w, np.hstack([vals, np.ones((len(vals), 1))]))
        res = sums[:, :-1] / sums[:, -1:]
    bad = ~np.all(np.isfinite(res), axis=1)
    if bad.any():
        res[bad] = _careful(x[bad], poly, vals)
    return res


def _careful(x: np.ndarray, poly: np.ndarray, vals: np.ndarray) -> np.ndarray:
    """Points on (or numerically at) a vertex or an edge: the boundary's own values there."""
    nxt = np.roll(poly, -1, axis=0)
    vnext = np.roll(vals, -1, axis=0)
    d = poly[None, :, :] - x[:, None, :]  # (B, N, 2)
    dn = nxt[None, :, :] - x[:, None, :]
    r = np.hypot(d[..., 0], d[..., 1])
    rn = np.hypot(dn[..., 0], dn[..., 1])
    k = np.arange(len(x))
    v = np.argmin(r, axis=1)
    on_vertex = r[k, v] <= 1e-12 * (1.0 + np.abs(poly).max())
    # Else the edge whose segment passes closest to the point: interpolate linearly along it.
    seg = nxt - poly
    s = ((-d) * seg[None]).sum(-1) / np.maximum((seg * seg).sum(1), 1e-300)[None]
    s = np.minimum(np.maximum(s, 0.0), 1.0)
    foot = d + s[..., None] * seg[None]  # edge point minus x
    e = np.argmin(np.hypot(foot[..., 0], foot[..., 1]), axis=1)
    tt = (r[k, e] / (r[k, e] + rn[k, e]))[:, None]
    out = (1 - tt) * vals[e] + tt * vnext[e]
    out[on_vertex] = vals[v[on_vertex]]
    return out


#: Pixels at least this far (pixels, Euclidean) from outside the mask are interpolated from
#: the fast-path values on the lattice of every second pixel (see `mvc_warp_mask`).
INTERIOR_PX = 8.0
#: 4-point cubic interpolation weights halfway between two lattice nodes (exact for cubics).
_HALF = np.array([-1.0, 9.0, 9.0, -1.0]) / 16.0
_HALF_OFFSETS = (-3, -1, 1, 3)
#: The lattice nodes are evaluated with this fraction of θ: the cubics mix the far-field
#: errors of nodes in neighbouring tiles, which tighter nodes keep below the θ error.
NODE_THETA = 0.5


def mvc_warp_mask(
    mask: np.ndarray,
    poly: np.ndarray,
    values: np.ndarray,
    *,
    theta: float = 0.1,
    tile: int = 16,
    interior_px: float = INTERIOR_PX,
) -> np.ndarray:
    """MVC interpolant at the centre of every pixel of `mask`: (H, W, C) float32, NaN outside.

    Fast path with error control (``theta > 0``), two parts. Far field: pixels are taken
    tile by tile (`tile` × `tile`); for each tile, polygon vertices at distance δ from it
    are thinned to every 2^ℓ-th one with 2^ℓ · h ≤ θ · δ (h = mean edge length), so edges
    near the tile are exact and far ones are chords no longer than θ times their distance
    (a Barnes–Hut style far field). Interior: the interpolant is smooth (harmonic-like)
    away from the boundary, so pixels at least `interior_px` from outside the mask are not
    evaluated but interpolated, with 4-point cubics (tensor products on odd/odd pixels),
    from the pixels of even row and column around them, which are evaluated with the
    tighter far field θ · `NODE_THETA` (the cubics mix the errors of nodes from
    neighbouring tiles; tighter nodes keep the result below the plain θ error). On a body
    outline at θ = 0.1 the error against the exact evaluation (``theta=0``) is about
    0.06 px max, 0.005 px mean, at three quarters of the time of evaluating every pixel
    at θ (which gives 0.10 px max, 0.02 px mean; tests/test_warp_mvc.py,
    tools/bench_warp.py). ``interior_px=inf`` evaluates every pixel at θ.
    """
    mask = np.asarray(mask, dtype=bool)
    poly = np.asarray(poly, dtype=np.float64)
    vals = np.asarray(values, dtype=np.float64)
    vals = vals[:, None] if vals.ndim == 1 else vals
    h, w = mask.shape
    out = np.full((h, w, vals.shape[1]), np.nan, dtype=np.float32)
    if not mask.any():
        return out
    if theta <= 0:
        rows, cols = np.nonzero(mask)
        out[rows, cols] = mvc_interpolate(np.stack([cols + 0.5, rows + 0.5], 1), poly, vals)
        return out
    m8 = mask.astype(np.uint8)
    interior = cv2.distanceTransform(m8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) >= interior_px
    lattice = np.zeros((h, w), dtype=bool)
    lattice[::2, ::2] = True
    # Lattice pixels within the stencils (±3 pixels) of the interior pixels are evaluated.
    stencil = cv2.dilate(interior.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    nodes = mask & lattice & stencil
    _far_field(out, np.nonzero(mask & ~interior & ~nodes), poly, vals, theta, tile)
    _far_field(out, np.nonzero(nodes), poly, vals, theta * NODE_THETA, tile)
    _interpolate_interior(out, interior & ~lattice)
    missing = mask & np.isnan(out[..., 0])
    if missing.any():  # cannot happen for a mask; kept as a guard for odd inputs
        _far_field(out, np.nonzero(missing), poly, vals, theta, tile)
    return out


def _far_field(out, pixels, poly, vals, theta: float, tile: int) -> None:
    """The tiled far-field fast path at `pixels` (rows, cols), written into `out`."""
    rows, cols = pixels
    if len(rows) == 0:
        return
    w = out.shape[1]
    spacing = float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).mean())
    index = np.arange(len(poly))
    tiles_x = -(-w // tile)
    key = (rows // tile) * tiles_x + cols // tile
    order = np.argsort(key, kind="stable")
    key, rows, cols = key[order], rows[order], cols[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    half_diag = tile / np.sqrt(2.0)
    # The thinning of every tile at once: (T, N) vertices kept per tile.
    cx = (cols[starts] // tile + 0.5) * tile
    cy = (rows[starts] // tile + 0.5) * tile
    delta = np.maximum(
        np.hypot(poly[:, 0] - cx[:, None], poly[:, 1] - cy[:, None]) - half_diag, 0.0
    )
    level = np.floor(np.log2(np.maximum(theta * delta / spacing, 1.0))).astype(np.int64)
    keep = (index & ((1 << np.minimum(level, 30)) - 1)) == 0
    xy = np.stack([cols + 0.5, rows + 0.5], 1)
    res = np.empty((len(key), vals.shape[1]))
    for t, (a, b) in enumerate(zip(starts, ends, strict=True)):
        res[a:b] = _block(xy[a:b], poly[keep[t]], vals[keep[t]])
    out[rows, cols] = res


def _interpolate_interior(out: np.ndarray, where: np.ndarray) -> None:
    """Fill `where` pixels (none on the even/even lattice) from the lattice values in `out`:
    4-point cubics halfway between nodes along rows, columns, or both."""
    rows, cols = np.nonzero(where)
    odd_r, odd_c = rows % 2 == 1, cols % 2 == 1
    for sel, dr, dc in (
        (odd_r & ~odd_c, _HALF_OFFSETS, (0,)),
        (~odd_r & odd_c, (0,), _HALF_OFFSETS),
        (odd_r & odd_c, _HALF_OFFSETS, _HALF_OFFSETS),
    ):
        r, c = rows[sel], cols[sel]
        wr = _HALF if len(dr) == 4 else np.ones(1)
        wc = _HALF if len(dc) == 4 else np.ones(1)
        acc = np.zeros((len(r), out.shape[2]))
        for a, oa in zip(wr, dr, strict=True):
            for b, ob in zip(wc, dc, strict=True):
                acc += (a * b) * out[r + oa, c + ob]
        out[r, c] = acc
