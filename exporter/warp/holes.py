"""Smooth hole filling: harmonic (Laplace) interpolation of a map over unknown pixels.

Photo Wake-Up fills the small regions where f(x) leaves the template silhouette with a smooth
fill of the warped normals and skin weights. Here the unknown pixels solve the discrete
Laplace equation (4-neighbour, restricted to the region) with the known pixels of the region
as Dirichlet values: the smoothest fill that meets the surrounding values continuously.
Unknown pixels in a connected piece with no known pixel get the mean of all known values.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla


def harmonic_fill(values: np.ndarray, known: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Fill `values` (H, W) or (H, W, C) at pixels of `region` that are not `known`.

    Returns a float64 copy where every unknown region pixel holds the harmonic interpolant of
    the known ones; pixels outside `region` are returned unchanged.
    """
    vals = np.asarray(values, dtype=np.float64)
    flat = vals.reshape(vals.shape[0], vals.shape[1], -1).copy()
    ur, uc, sol = harmonic_values(known, region, lambda r, c: flat[r, c], flat.shape[2])
    flat[ur, uc] = sol
    return flat.reshape(vals.shape)


def harmonic_values(
    known: np.ndarray,
    region: np.ndarray,
    value_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
    channels: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The harmonic fill of `harmonic_fill` at the unknown pixels only.

    `value_at(rows, cols)` gives the (N, `channels`) values of known pixels (only those
    next to unknown ones are asked for, and all of them when a piece is isolated), so the
    known values need not be an image. Returns ``(rows, cols, values (N, channels))`` of the
    unknown region pixels, in row-major order.
    """
    region = np.asarray(region, dtype=bool)
    known = np.asarray(known, dtype=bool) & region
    unknown = region & ~known
    ur, uc = np.nonzero(unknown)
    if len(ur) == 0:
        return ur, uc, np.zeros((0, channels))
    if not known.any():
        raise ValueError("harmonic_fill needs at least one known pixel in the region")
    h, w = region.shape
    index = np.full((h, w), -1, dtype=np.int64)
    index[ur, uc] = np.arange(len(ur))
    n = len(ur)
    diag = np.zeros(n)
    rhs = np.zeros((n, channels))
    ai, aj = [], []
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        rr, cc = ur + dr, uc + dc
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        rr_c, cc_c = np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)
        nb = inside & region[rr_c, cc_c]
        diag += nb
        nk = nb & known[rr_c, cc_c]
        if nk.any():  # one neighbour per direction: the rows are distinct
            rhs[np.flatnonzero(nk)] += value_at(rr_c[nk], cc_c[nk])
        nu = nb & unknown[rr_c, cc_c]
        ai.append(np.flatnonzero(nu))
        aj.append(index[rr_c[nu], cc_c[nu]])
    ai_, aj_ = np.concatenate(ai), np.concatenate(aj)
    lap = sp.csr_matrix((-np.ones(len(ai_)), (ai_, aj_)), shape=(n, n)) + sp.diags(diag)
    # Pieces with no known pixel anywhere around them are singular: pin them to the known mean.
    unknown_deg = np.bincount(ai_, minlength=n)
    count, labels = csgraph.connected_components(lap, directed=False)
    touches = np.zeros(count, dtype=bool)
    touches[labels[diag > unknown_deg]] = True
    isolated = ~touches[labels]
    if isolated.any():
        keep = sp.diags((~isolated).astype(np.float64))
        lap = keep @ lap + sp.diags(isolated.astype(np.float64))
        rhs[isolated] = value_at(*np.nonzero(known)).mean(0)
    solve = spla.factorized(lap.tocsc())
    sol = np.stack([solve(rhs[:, k]) for k in range(rhs.shape[1])], 1)
    return ur, uc, sol
