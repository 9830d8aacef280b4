"""Boundary matching φ between two closed polygons by dynamic programming (Photo Wake-Up §4.1).

Objective (the paper's Eq. for φ): minimise  Σ_i D(p_i, q_φ[i]) + T(φ[i], φ[i+1])  with
D = Euclidean distance and T = 1 when 0 ≤ φ[i+1] − φ[i] ≤ κ, ∞ otherwise; indices are
cyclic (φ[i % m] % n). T is a constant 1 on every allowed step, so it only constrains the
path. In unwrapped indices a matching is a path φ[0] = s ≤ φ[1] ≤ … ≤ φ[m−1] ≤ s + n with
steps in [0, κ], closed by the step from φ[m−1] back to φ[0] + n (also in [0, κ]): the
person's outline goes once around the template's outline.

The best start s is *found*, not assumed, exactly: optimal paths for different starts never
cross (swapping the tails of two crossing paths keeps both valid and costs the same), so the
path of a start between two solved starts lies between their paths (Maes 1990, cyclic string
correction). Starts are solved by bisection, one level of the bisection at a time, with all
the level's banded DPs vectorised together in a ragged flat layout, which costs about
O(m · n · log n) element operations instead of O(m · n²) for trying every start.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial.distance import cdist

KAPPA = 32  # the paper's maximum index step
_SPLIT = 4  # starts solved per open interval and level
_ALL_BELOW = 24  # intervals this short have all their starts solved in one level
_SLACK = 1.0 + 1e-9  # bound comparison margin against rounding (sums in another order)


def match_boundaries(p: np.ndarray, q: np.ndarray, kappa: int = KAPPA) -> tuple[np.ndarray, float]:
    """Optimal cyclic correspondence φ (m,) int64 in [0, n) from polygon `p` (m, 2) to `q` (n, 2).

    Returns ``(phi, cost)`` where cost = Σ_i ||p_i − q_φ[i]|| (the constant Σ T = m is left
    out). Both polygons must have the same orientation. Raises ValueError when m · κ < n (no
    path can go around q).
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    m, n = len(p), len(q)
    kappa = int(kappa)
    if m < 2 or n < 2 or kappa < 1:
        raise ValueError("matching needs two polygons of at least 2 points and kappa >= 1")
    if m * kappa < n:
        raise ValueError(f"cannot go around a {n}-point polygon with {m} steps of at most {kappa}")
    dist = cdist(p, q)
    full_lo = np.zeros((1, m), dtype=np.int64)
    full_hi = np.full((1, m), n, dtype=np.int64)
    path0, cost0 = _solve(dist, np.array([0]), full_lo, full_hi, kappa)
    paths = {0: path0[0], n: path0[0] + n}
    costs = {0: float(cost0[0])}
    bound = _BandBound(dist)
    best = costs[0]
    intervals = [(0, n)]
    while intervals:
        # Branch and bound: no start inside (a, b) can cost less than the sum over rows of
        # the smallest distance within the band [paths[a], paths[b]]; intervals whose bound
        # exceeds the best cost so far are dropped (exact: a start with the optimal cost is
        # never inside a dropped interval, so the optimum and its tie-break are kept).
        lower = bound(
            np.stack([paths[a] for a, _ in intervals]), np.stack([paths[b] for _, b in intervals])
        )
        intervals = [iv for iv, lb in zip(intervals, lower, strict=True) if lb <= best * _SLACK]
        # Split every open interval (a, b) at up to `_SPLIT - 1` starts, all bounded by the
        # paths of a and b; this cuts the number of levels (each a Python loop over rows).
        subs, pieces = [], []
        for a, b in intervals:
            parts = _SPLIT if b - a > _ALL_BELOW else b - a  # short: every start at once
            inner = np.unique(np.linspace(a, b, parts + 1).round().astype(np.int64))[1:-1]
            subs += [(a, b, int(s)) for s in inner]
            ends = [a, *(int(s) for s in inner), b]
            pieces += [(x, y) for x, y in itertools.pairwise(ends) if y - x > 1]
        if not subs:
            break
        mids = np.array([s for _, _, s in subs], dtype=np.int64)
        lo = np.stack([np.maximum(paths[a], s) for a, _, s in subs])
        hi = np.stack([np.minimum(paths[b], s + n) for _, b, s in subs])
        level_paths, level_costs = _solve(dist, mids, lo, hi, kappa)
        for k, (_, _, s) in enumerate(subs):
            paths[s] = level_paths[k]
            costs[s] = float(level_costs[k])
        best = min(best, float(level_costs.min()))
        # Bounds must be the paths of *adjacent* solved starts: the pieces between them.
        intervals = pieces
    start = min(costs, key=lambda s: (costs[s], s))
    return paths[start] % n, costs[start]


class _BandBound:
    """Lower bounds of the matching cost of any start between two solved ones: per row, the
    smallest distance inside the band of unwrapped template indices, summed (a sparse table
    of range minima over each row of the distances, unwrapped twice around)."""

    def __init__(self, dist: np.ndarray) -> None:
        m = dist.shape[0]
        ext = np.concatenate([dist, dist, dist[:, :1]], axis=1)  # φ in [0, 2n]
        width = ext.shape[1]
        levels = int(np.floor(np.log2(width))) + 1
        table = np.empty((levels, m, width))
        table[0] = ext
        span = 1
        for j in range(1, levels):
            np.minimum(
                table[j - 1, :, : width - span],
                table[j - 1, :, span:],
                out=table[j, :, : width - span],
            )
            table[j, :, width - span :] = table[j - 1, :, width - span :]
            span *= 2
        self._flat = table.reshape(-1)
        self._m, self._width = m, width
        self._log2 = np.zeros(width + 1, dtype=np.int64)
        self._log2[2:] = np.floor(np.log2(np.arange(2, width + 1))).astype(np.int64)

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(I,) bounds for bands lo, hi (I, m) of unwrapped indices, lo <= hi."""
        j = self._log2[hi - lo + 1]
        row = (j * self._m + np.arange(self._m)) * self._width
        left = self._flat[row + lo]
        right = self._flat[row + hi - (1 << j) + 1]
        return np.minimum(left, right).sum(axis=1)


def _solve(
    dist: np.ndarray, starts: np.ndarray, lo: np.ndarray, hi: np.ndarray, kappa: int
) -> tuple[np.ndarray, np.ndarray]:
    """Banded DPs for K starts at once: row i of start k ranges over [lo[k, i], hi[k, i]].

    Returns the optimal paths (K, m) in unwrapped indices and their costs (K,).
    """
    m, n = dist.shape
    k_count = len(starts)
    lo = lo.astype(np.int64).copy()
    hi = hi.astype(np.int64).copy()
    lo[:, 0] = hi[:, 0] = starts
    # Reachability: at most κ per step from the start, and κ per step to close at s + n.
    steps = np.arange(m, dtype=np.int64)
    lo = np.maximum(lo, starts[:, None] + n - kappa * (m - steps[None, :]))
    hi = np.minimum(hi, starts[:, None] + kappa * steps[None, :])
    lo[:, -1] = np.maximum(lo[:, -1], starts + n - kappa)  # closing step back to s + n
    hi[:, -1] = np.minimum(hi[:, -1], starts + n)
    width = np.maximum(hi - lo + 1, 0)  # (K, m)
    if np.any(width == 0):
        raise ValueError("empty band in boundary matching (inconsistent bounds)")
    # Global flat layout: row i, start k occupies seg[k, i] .. seg[k, i] + width[k, i].
    row_len = width.sum(0)  # (m,)
    row_start = np.concatenate([[0], np.cumsum(row_len)])
    seg = row_start[None, :-1] + np.concatenate(
        [np.zeros((1, m), np.int64), np.cumsum(width, 0)[:-1]], 0
    )
    total = int(row_start[-1])
    # Linear (k, i) cell index of every element; 1-D takes are much faster than 2-D indexing.
    cell = np.repeat(
        (np.arange(k_count)[None, :] * m + np.arange(m)[:, None]).reshape(-1), width.T.reshape(-1)
    )
    lo_f, hi_f = lo.reshape(-1), hi.reshape(-1)
    phi = np.arange(total) + (lo - seg).reshape(-1).take(cell)
    # Predecessor window φ' in [φ − κ, φ] ∩ [lo, hi] of the previous row, as a range of the
    # previous row's flat slice, answered with a sparse table (two lookups per element).
    levels = int(np.floor(np.log2(kappa + 1))) + 1
    log2 = np.zeros(kappa + 2, dtype=np.int64)
    log2[2:] = np.floor(np.log2(np.arange(2, kappa + 2))).astype(np.int64)
    first = int(row_start[1])
    pc = cell[first:] - 1  # the same start's cell in the previous row
    pr = phi[first:]
    a_lo = np.maximum(pr - kappa, lo_f.take(pc))
    b_hi = np.minimum(pr, hi_f.take(pc))
    ok = b_hi >= a_lo
    j = log2.take(np.where(ok, b_hi - a_lo + 1, 1))
    # Per previous cell: φ' sits at offset + φ' in its row's slice, level j j·length later.
    offset = (seg - row_start[None, :-1] - lo).reshape(-1)
    length = np.broadcast_to(row_len, (k_count, m)).reshape(-1)
    base = offset.take(pc) + length.take(pc) * j
    left = np.where(ok, base + a_lo, 0)
    right = np.where(ok, base + b_hi - (1 << j) + 1, 0)
    wrapped = np.where(pr >= n, pr - n, pr)
    row_at = np.broadcast_to((np.arange(m) + 1) * n, (k_count, m)).reshape(-1)  # next row's
    unary = np.where(ok, dist.reshape(-1).take(row_at.take(pc) + wrapped), np.inf)
    cost = np.empty(total, dtype=np.float64)
    cost[: row_len[0]] = dist[0, starts % n]
    # Sparse table of the previous row: level j holds min(prev[c : c + 2**j]) for the c
    # where that range stays in the row (a lookup never reads past it, so the tail is left
    # unset); one buffer for every row.
    table = np.empty(levels * int(row_len.max()))
    for i in range(1, m):
        prev = cost[row_start[i - 1] : row_start[i]]
        t = len(prev)
        table[:t] = prev
        span = 1
        for j in range(1, levels):
            if span >= t:
                break
            np.minimum(
                table[(j - 1) * t : j * t - span],
                table[(j - 1) * t + span : j * t],
                out=table[j * t : (j + 1) * t - span],
            )
            span *= 2
        e0, e1 = row_start[i] - row_start[1], row_start[i + 1] - row_start[1]
        low = table.take(left[e0:e1])
        np.minimum(low, table.take(right[e0:e1]), out=low)
        np.add(unary[e0:e1], low, out=cost[row_start[i] : row_start[i + 1]])
    # Backtrack all K paths together. The costs are laid out again with κ +inf pads before,
    # between and after the cells (k, i), so every candidate φ[i − 1] in [φ[i] − κ, φ[i]]
    # outside its band reads a pad (the band's ends are within κ of φ[i]): (k, i, φ) sits at
    # base[k, i] + φ.
    last = cost[row_start[m - 1] :]
    kk = np.repeat(np.arange(k_count), width[:, -1])
    order = np.lexsort((np.arange(len(last)), last, kk))  # per k: smallest cost, then index
    first = np.searchsorted(kk[order], np.arange(k_count))
    best_pos = order[first]
    best_val = last[best_pos].astype(np.float64)
    if not np.all(np.isfinite(best_val)):
        raise ValueError("no valid boundary matching within the bounds")
    ordinal = np.arange(m)[None, :] * k_count + np.arange(k_count)[:, None]  # cells in layout
    padded = np.full(total + kappa * (m * k_count + 1), np.inf)
    padded[np.arange(total) + kappa * (ordinal.reshape(-1).take(cell) + 1)] = cost
    base = (seg + kappa * (ordinal + 1) - lo).T.copy()  # (m, K)
    steps = np.arange(kappa + 1)
    path = np.empty((m, k_count), dtype=np.int64)
    path[-1] = lo[:, -1] + (best_pos - (seg[:, -1] - row_start[m - 1]))
    for i in range(m - 1, 0, -1):
        cand = padded.take((base[i - 1] + path[i])[:, None] - steps)  # (K, κ + 1)
        np.subtract(path[i], cand.argmin(axis=1), out=path[i - 1])
    return path.T.copy(), best_val
