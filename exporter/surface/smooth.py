"""Taubin (lambda/mu) smoothing of the jagged silhouette rim and a band around it, and the
relaxation of the creases the decimation leaves.

A binary silhouette gives a stair-cased rim (paper, end of Sec. 4.2: Laplacian smoothing of
the jagged boundary). The stairs are in the image plane, so that is where we smooth: the rim
loops along themselves (each rim vertex with its two rim neighbours), then a band of rings
inside while the rim is held (`smooth_pixels`). Taubin's alternating positive/negative
steps remove the stairs without shrinking the silhouette.

The quadric decimator places a merged vertex at its quadric's minimum; on a cylinder (an
arm) or a knife-like rim that minimum is badly determined, and the vertex lands where its
triangles meet their neighbours at sharp angles (the decimation multiplies the dense
mesh's sharp edges by about three). `relax_creases` moves only the vertices of such edges,
towards their neighbours; the silhouette's vertices only along their camera rays, so each
keeps its pixel and the silhouette stays exactly where it was (even a quarter-pixel slide
of theirs costs the thinnest drawings their silhouette IoU bound; tools/BENCHMARKS.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse as sp

from exporter.geometry import edge_face_pairs, edge_keys, face_normals

TAUBIN_LAMBDA = 0.5
TAUBIN_MU = -0.53
#: A crease: neighbouring triangles whose normals differ by more than this (degrees).
CREASE_DEG = 90.0
#: Rounds of `relax_creases`; each moves the vertices of the creases left half-way to
#: their neighbours' mean (tools/BENCHMARKS.md).
CREASE_ITERATIONS = 10
#: How far (edges) from the first round's creases `relax_creases` may move vertices.
CREASE_RINGS = 3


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


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2) of a triangle mesh."""
    keys, n = edge_keys(faces)
    u, _ = unique_counts(keys)
    return np.stack([u // n, u % n], 1)


def relax_creases(
    points: np.ndarray,
    faces: np.ndarray,
    eye: np.ndarray,
    on_ray: np.ndarray | None = None,
    crease_deg: float = CREASE_DEG,
    iterations: int = CREASE_ITERATIONS,
    step: float = TAUBIN_LAMBDA,
) -> np.ndarray:
    """`points` (V, 3) with the vertices of creases (edges sharper than `crease_deg`) moved
    towards their neighbours' mean; the `on_ray` (V,) bool ones (default: all) only along
    their ray from the camera centre `eye` (3,), which keeps their pixel in the camera's
    image.

    Each round finds the creases anew and moves their vertices `step` of the way. A
    vertex's move is undone when it leaves the sharpest angle among the edges of its
    triangles sharper than before (a move may turn a triangle over, or fold a neighbour:
    the decimated mesh has slivers). Only the vertices within `CREASE_RINGS` edges of the
    first round's creases may move (the work stays local; others stay put).
    """
    p = np.asarray(points, np.float64).copy()
    f = np.asarray(faces, np.int64)
    if iterations <= 0 or not len(f):
        return p
    cos_max = np.cos(np.radians(crease_deg))
    edges, pairs = edge_face_pairs(f)
    normals = face_normals(p, f, unit=True)
    cos = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
    region = np.zeros(len(p), bool)
    region[edges[cos < cos_max].ravel()] = True
    if not region.any():
        return p
    for _ in range(CREASE_RINGS):
        region[f[region[f].any(1)].ravel()] = True
    # the patch: every face around a region vertex, and the edges between two such faces
    in_patch = region[f].any(1)
    face_id = np.cumsum(in_patch) - 1
    used = np.zeros(len(p), bool)
    used[f[in_patch].ravel()] = True
    ids = np.flatnonzero(used)
    vertex_id = np.cumsum(used) - 1
    inner = in_patch[pairs[:, 0]] & in_patch[pairs[:, 1]]
    ray = p[ids] - np.asarray(eye, np.float64)
    ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-300)
    p[ids] = _relax_patch(
        _Patch(
            vertex_id[f[in_patch]],
            vertex_id[edges[inner]],
            face_id[pairs[inner]],
            region[ids],
            ray,
            np.ones(len(ids), bool) if on_ray is None else np.asarray(on_ray, bool)[ids],
        ),
        p[ids],
        cos_max,
        iterations,
        step,
    )
    return p


@dataclass(frozen=True)
class _Patch:
    """The part of a mesh `relax_creases` works on, in its own vertex and face ids."""

    faces: np.ndarray  # (F, 3) every face around the movable vertices
    edges: np.ndarray  # (E, 2) the edges shared by two of `faces`
    pairs: np.ndarray  # (E, 2) those two faces
    movable: np.ndarray  # (V,) bool
    ray: np.ndarray  # (V, 3) unit camera rays
    on_ray: np.ndarray  # (V,) bool: moves only along `ray`


def _relax_patch(
    patch: _Patch, p: np.ndarray, cos_max: float, iterations: int, step: float
) -> np.ndarray:
    """`relax_creases`'s rounds on a patch; returns its points (V, 3)."""
    f, edges, pairs, ray = patch.faces, patch.edges, patch.pairs, patch.ray
    mean = _umbrella(edges, len(p))
    incident = sp.csr_matrix(
        (np.ones(f.size, bool), (f.ravel(), np.repeat(np.arange(len(f)), 3))),
        shape=(len(p), len(f)),
    )
    face_edges = _face_edges(pairs, len(f))
    normals = face_normals(p, f, unit=True)
    cos = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
    on_crease = np.zeros(len(p), bool)
    touched = np.zeros(len(f), bool)
    for _ in range(iterations):
        on_crease[:] = False
        on_crease[edges[cos < cos_max].ravel()] = True
        sel = np.flatnonzero(on_crease & patch.movable)
        if not len(sel):
            break
        old = p[sel]
        move = (mean @ p)[sel] - old
        along = np.einsum("ij,ij->i", move, ray[sel])[:, None] * ray[sel]
        p[sel] += step * np.where(patch.on_ray[sel][:, None], along, move)
        around = incident[sel]
        touched[:] = False
        touched[around.indices] = True
        near = np.flatnonzero(touched)  # the triangles the moves touch
        before = _vertex_worst(cos, face_edges, around)
        normals[near] = face_normals(p, f[near], unit=True)
        new_cos = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
        worse = _vertex_worst(new_cos, face_edges, around) < before
        if worse.all():
            p[sel] = old
            break
        if worse.any():  # keep only the moves that leave the sharpest angle around less sharp
            p[sel[worse]] = old[worse]
            normals[near] = face_normals(p, f[near], unit=True)
            new_cos = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
        cos = new_cos
    return p


def _face_edges(pairs: np.ndarray, n_faces: int) -> np.ndarray:
    """(F, 3) the ids of each face's edges shared with another face; a boundary edge's slot
    holds E, one past the last edge (the cosine arrays get a flat 1.0 appended there)."""
    face = pairs.T.ravel()
    edge = np.tile(np.arange(len(pairs)), 2)
    order = np.argsort(face, kind="stable")
    face, edge = face[order], edge[order]
    start = np.searchsorted(face, face)
    out = np.full((n_faces, 3), len(pairs), np.int64)
    out[face, np.arange(len(face)) - start] = edge
    return out


def _vertex_worst(cos: np.ndarray, face_edges: np.ndarray, rows: sp.csr_matrix) -> np.ndarray:
    """The smallest cosine (sharpest angle) over the edges of each vertex's faces (`rows`:
    the vertices' rows of the vertex-face incidence)."""
    face_cos = np.append(cos, 1.0)[face_edges[rows.indices]].min(1)
    return np.minimum.reduceat(face_cos, rows.indptr[:-1])


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges (E, 2) used by exactly one face of an open mesh."""
    keys, n = edge_keys(faces)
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
