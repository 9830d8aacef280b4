"""Taubin (lambda/mu) smoothing of the jagged silhouette rim and a band around it.

A binary silhouette gives a stair-cased rim (paper, end of Sec. 4.2: Laplacian smoothing of
the jagged boundary). The stairs are in the image plane, so that is where we smooth: the rim
loops along themselves (each rim vertex with its two rim neighbours), then a band of rings
inside while the rim is held (`smooth_pixels`). Taubin's alternating positive/negative
steps remove the stairs without shrinking the silhouette.
"""

from __future__ import annotations

import cv2
import numpy as np
import scipy.sparse as sp

TAUBIN_LAMBDA = 0.5
TAUBIN_MU = -0.53


def adjacency(edges: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric 0/1 vertex adjacency (n, n) from edges (E, 2)."""
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    a = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    a.sum_duplicates()
    a.data[:] = 1.0
    return a


def _umbrella(edges: np.ndarray, n: int) -> sp.csr_matrix:
    """Row-normalised adjacency (mean of neighbours) from undirected edges (E, 2)."""
    a = adjacency(edges, n)
    deg = np.asarray(a.sum(1)).ravel()
    deg[deg == 0] = 1.0
    return sp.diags(1.0 / deg) @ a


def taubin(
    points: np.ndarray,
    edges: np.ndarray,
    movable: np.ndarray,
    iterations: int,
    lam: float = TAUBIN_LAMBDA,
    mu: float = TAUBIN_MU,
) -> np.ndarray:
    """Taubin-smooth the `movable` (V,) bool vertices over `edges`; others stay put."""
    p = points.astype(np.float64, copy=True)
    if iterations <= 0 or not movable.any():
        return p
    avg = _umbrella(edges, len(p))
    sel = np.flatnonzero(movable)
    avg_sel = avg[sel]
    for _ in range(iterations):
        for f in (lam, mu):
            p[sel] += f * (avg_sel @ p - p[sel])
    return p


def unique_counts(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique values of an int array and their counts (sort-based: fast for 1e5+)."""
    s = np.sort(keys)
    first = np.empty(len(s), bool)
    first[:1] = True
    first[1:] = s[1:] != s[:-1]
    return s[first], np.diff(np.append(np.flatnonzero(first), len(s)))


def _edge_keys(faces: np.ndarray) -> tuple[np.ndarray, int]:
    f = np.asarray(faces, np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = int(f.max()) + 1
    return np.minimum(a, b) * n + np.maximum(a, b), n


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2) of a triangle mesh."""
    keys, n = _edge_keys(faces)
    u, _ = unique_counts(keys)
    return np.stack([u // n, u % n], 1)


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges (E, 2) used by exactly one face of an open mesh."""
    keys, n = _edge_keys(faces)
    u, count = unique_counts(keys)
    u = u[count == 1]
    return np.stack([u // n, u % n], 1)


def _faces_near(xy: np.ndarray, faces: np.ndarray, rim: np.ndarray, rings: int) -> np.ndarray:
    """The faces with a vertex within `rings` pixels (Chebyshev) of a rim vertex.

    Grid neighbours are at most one pixel apart, so these contain every face around the
    vertices within `rings` - 1 edges of the rim: all that the smoothing below touches.
    """
    ij = np.floor(xy).astype(np.int64)
    ij -= ij.min(0)
    shape = tuple(ij.max(0)[::-1] + 1)
    img = np.zeros(shape, np.uint8)
    img[ij[rim, 1], ij[rim, 0]] = 1
    k = 2 * rings + 1
    near = cv2.dilate(img, np.ones((k, k), np.uint8)).astype(bool)[ij[:, 1], ij[:, 0]]
    return faces[near[faces].any(axis=1)]


def smooth_pixels(
    xy: np.ndarray,
    faces: np.ndarray,
    rim: np.ndarray,
    rim_iterations: int = 10,
    band_rings: int = 4,
    band_iterations: int = 10,
) -> np.ndarray:
    """Smooth the stair-cased silhouette of a pixel-grid mesh in the image plane.

    `xy` (V, 2) pixel positions of an open grid mesh `faces` (one side), `rim` (V,) bool its
    boundary vertices. First the rim loops are Taubin-smoothed along themselves (the contour
    stops being a staircase without shrinking), then the `band_rings` rings inside the rim
    relax towards it with the rim held (on the regular grid farther in, the neighbour mean
    is the vertex itself, so nothing moves there). Depth is untouched: lifting the moved
    pixels with their own depths keeps the surface where it was, but its walls at the
    silhouette follow the smooth contour instead of the pixel rows.
    """
    faces = _faces_near(xy, faces, rim, band_rings + 1)
    # Edges of the kept faces used once, both ends on the rim: exactly the grid's boundary
    # edges (the cut through the kept faces runs more than a pixel inside the rim).
    b = boundary_edges(faces)
    p = taubin(xy, b[rim[b[:, 0]] & rim[b[:, 1]]], rim, rim_iterations)
    if band_rings <= 0:
        return p
    edges = mesh_edges(faces)
    adj = adjacency(edges, len(p))
    band = rim.copy()
    for _ in range(band_rings):
        band = band | (adj @ band.astype(np.float64) > 0)
    return taubin(p, edges, band & ~rim, band_iterations)
