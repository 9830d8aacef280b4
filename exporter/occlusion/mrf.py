"""Multi-label MRF energies on pixel graphs, minimised by α-expansion (Boykov et al. 2001).

E(L) = Σ_p U[p, L_p] + Σ_(p,q) w_pq · [L_p ≠ L_q]   (Potts, per-edge weights w_pq ≥ 0)

Each α-expansion move is a binary labelling (keep L_p, or switch to α) whose energy is
submodular for a metric pairwise term, solved exactly by one s-t min cut (PyMaxflow). The
edge weights carry both the paper's γ and, for the refinement, its contrast term
C(·)·exp(−β‖ΔI‖²), so both MRFs of Photo Wake-Up §4.2 use this one solver.
"""

from __future__ import annotations

import maxflow
import numpy as np

#: 8-neighbourhood offsets (drow, dcol), each unordered pair once.
OFFSETS_8 = ((0, 1), (1, 0), (1, 1), (1, -1))


def grid_edges(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """8-neighbour pixel pairs inside `mask`: (p, q) node ids (E,) each and lengths ‖p−q‖.

    Node ids number the pixels of `mask` in row-major order (as ``np.nonzero`` lists them).
    """
    mask = np.asarray(mask, dtype=bool)
    h, w = mask.shape
    ids = np.full((h, w), -1, dtype=np.int64)
    ids[mask] = np.arange(int(mask.sum()))
    ps, qs, ls = [], [], []
    for dr, dc in OFFSETS_8:
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = ids[r0:r1, c0:c1]
        b = ids[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        ok = (a >= 0) & (b >= 0)
        ps.append(a[ok])
        qs.append(b[ok])
        ls.append(np.full(int(ok.sum()), np.hypot(dr, dc)))
    return np.concatenate(ps), np.concatenate(qs), np.concatenate(ls)


def potts_energy(
    unary: np.ndarray, p: np.ndarray, q: np.ndarray, weights: np.ndarray, labels: np.ndarray
) -> float:
    """E(L) of a labelling (label indices into the unary's columns)."""
    data = unary[np.arange(len(labels)), labels].sum()
    return float(data + weights[labels[p] != labels[q]].sum())


def alpha_expansion(
    unary: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    weights: np.ndarray,
    init: np.ndarray | None = None,
    max_cycles: int = 10,
) -> np.ndarray:
    """Minimise the Potts energy above; returns (N,) label indices into unary's columns.

    ``unary`` (N, L) may hold +inf for forbidden labels (kept as a large finite cost).
    Cycles over the labels until no expansion lowers the energy or `max_cycles` is reached.
    """
    unary = np.asarray(unary, dtype=np.float64)
    n_labels = unary.shape[1]
    finite = np.isfinite(unary)
    big = (np.abs(unary[finite]).max() if finite.any() else 1.0) * 10 + weights.sum() + 1.0
    unary = np.where(finite, unary, big)
    weights = np.asarray(weights, dtype=np.float64)
    labels = np.argmin(unary, axis=1) if init is None else np.asarray(init, dtype=np.int64).copy()
    energy = potts_energy(unary, p, q, weights, labels)
    # A move tried on the labelling it would be tried on again gives the same rejected
    # candidate: skip it (the count of accepted moves identifies the labelling).
    accepted, tried = 0, np.full(n_labels, -1)
    for _ in range(max_cycles):
        improved = False
        for alpha in range(n_labels):
            if tried[alpha] == accepted:
                continue
            tried[alpha] = accepted
            cand = _expand(unary, p, q, weights, labels, alpha)
            e = potts_energy(unary, p, q, weights, cand)
            if e < energy - 1e-9 * max(1.0, abs(energy)):
                labels, energy, improved = cand, e, True
                accepted += 1
        if not improved:
            break
    return labels


def _expand(unary, p, q, weights, labels, alpha) -> np.ndarray:
    """One α-expansion move by min cut: x_p = 1 means p takes α (sink side)."""
    n = len(labels)
    u0 = unary[np.arange(n), labels]  # keep
    u1 = unary[:, alpha].copy()  # switch
    lp, lq = labels[p], labels[q]
    a = weights * (lp != lq)  # (keep, keep)
    b = weights * (lp != alpha)  # (keep, α)
    c = weights * (alpha != lq)  # (α, keep)
    # E = A + (C − A) x_p + (0 − C) x_q + (B + C − A) (1 − x_p) x_q   (D = 0)
    np.add.at(u1, p, c - a)
    np.add.at(u1, q, -c)
    pair = np.maximum(b + c - a, 0.0)  # ≥ 0 for the Potts metric
    g = maxflow.Graph[float](n, len(p))
    nodes = g.add_nodes(n).astype(np.int32)  # PyMaxflow copies wider ids: 3x slower edges
    d = u1 - u0
    g.add_grid_tedges(nodes, np.maximum(d, 0.0), np.maximum(-d, 0.0))
    keep = pair > 0
    g.add_edges(nodes[p[keep]], nodes[q[keep]], pair[keep], np.zeros(int(keep.sum())))
    g.maxflow()
    switch = g.get_grid_segments(nodes)
    out = labels.copy()
    out[switch] = alpha
    return out
