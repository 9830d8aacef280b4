"""Small geometry every room needs: bounding boxes, face and vertex normals, tangent frames,
welding, unique edges, edge-face adjacency, point-to-segment distances, smoothstep fades."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def bounds(points: np.ndarray) -> np.ndarray:
    """(2, D) lowest and highest coordinates of (N, D) `points`, the values and dtype of
    ``[points.min(0), points.max(0)]``, reduced along contiguous columns: numpy's axis-0
    reduction of a narrow array is ~100x slower (tools/BENCHMARKS.md).

    Examples
    --------
    >>> bounds(np.array([[0.0, 5.0], [2.0, -1.0], [1.0, 3.0]])).tolist()
    [[0.0, -1.0], [2.0, 5.0]]
    """
    columns = np.ascontiguousarray(np.asarray(points).T)
    return np.stack([columns.min(axis=1), columns.max(axis=1)])


def face_normals(points: np.ndarray, faces: np.ndarray, unit: bool = False) -> np.ndarray:
    """Normals (F, 3) of counter-clockwise triangles: area-weighted (length twice the area)
    or, with `unit`, of length 1 (zero for degenerate triangles).

    Examples
    --------
    >>> import numpy as np
    >>> tri = np.array([[0.0, 0, 0], [2, 0, 0], [0, 1, 0]])
    >>> face_normals(tri, [[0, 1, 2]]).tolist()
    [[0.0, 0.0, 2.0]]
    >>> face_normals(tri, [[0, 1, 2]], unit=True).tolist()
    [[0.0, 0.0, 1.0]]
    """
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30) if unit else n


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3) float32: the area-weighted mean of the incident faces
    (zero for vertices no face uses)."""
    fn = face_normals(points, faces)
    idx = np.asarray(faces, dtype=np.int64).ravel()
    n = len(points)
    vn = np.stack([np.bincount(idx, np.repeat(fn[:, c], 3), minlength=n) for c in range(3)], 1)
    length = np.linalg.norm(vn, axis=1, keepdims=True)
    return (vn / np.where(length > 0, length, 1.0)).astype(np.float32)


def vertex_tangents(
    points: np.ndarray, faces: np.ndarray, normals: np.ndarray, uvs: np.ndarray
) -> np.ndarray:
    """Per-vertex tangents (V, 4) float32 for an OpenGL-convention (+Y = +v) normal map.

    xyz follows +u, orthogonalised against the normal; w = ±1 so that
    cross(normal, tangent) * w follows +v (v up, as `Mesh.uvs`). Area-weighted face
    tangents are accumulated per vertex (Lengyel); vertices with degenerate UVs get any
    unit vector orthogonal to the normal. The texture room bakes its normal maps in this
    frame and the glTF writer exports it as TANGENT, so engines decode what was baked.
    """
    p = points.astype(np.float64)
    uv = uvs.astype(np.float64)
    n = _unit(normals)
    e1, e2 = p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]
    d1, d2 = uv[faces[:, 1]] - uv[faces[:, 0]], uv[faces[:, 2]] - uv[faces[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    r = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1.0, det), 0.0)[:, None]
    ft = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * r
    fb = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * r
    area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)[:, None]
    ft = _unit(ft) * area
    fb = _unit(fb) * area
    t = np.zeros_like(p)
    bt = np.zeros_like(p)
    for k in range(3):
        np.add.at(t, faces[:, k], ft)
        np.add.at(bt, faces[:, k], fb)
    t -= n * np.sum(n * t, axis=1, keepdims=True)
    norm = np.linalg.norm(t, axis=1)
    bad = norm < 1e-12
    if np.any(bad):  # any direction orthogonal to the normal
        helper = np.where(np.abs(n[bad, 0:1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        t[bad] = np.cross(n[bad], helper)
    t = _unit(t)
    w = np.where(np.sum(np.cross(n, t) * bt, axis=1) < 0, -1.0, 1.0)
    return np.hstack([t, w[:, None]]).astype(np.float32)


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def weld_ids(points: np.ndarray, tolerance: float) -> np.ndarray:
    """(V,) for each vertex the lowest index of the vertices within `tolerance` of it, chained
    (UV-seam copies of a vertex share one id)."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    lowest = np.full(comp.max(initial=-1) + 1, n, np.int64)
    np.minimum.at(lowest, comp, np.arange(n))
    return lowest[comp]


def unique_edges(edges: np.ndarray) -> np.ndarray:
    """The distinct rows of (E, 2) non-negative vertex pairs in lexicographic order, as
    ``np.unique(edges, axis=0)`` gives them, from one integer key per edge (2-3x faster)."""
    e = np.asarray(edges)
    n = int(e.max(initial=-1)) + 1
    key = np.unique(e[:, 0].astype(np.int64) * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1).astype(e.dtype)


def edge_keys(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """(3F,) one integer key per face edge (min * n + max of its vertex ids; edge k of face
    f at k * F + f) and that `n`."""
    f = np.asarray(faces, np.int64)
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = int(f.max()) + 1
    return np.minimum(a, b) * n + np.maximum(a, b), n


def edge_face_pairs(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edges (E, 2), faces (E, 2)): the edges used by exactly two of `faces`, each with the
    two faces that share it."""
    f = np.asarray(faces, np.int64)
    keys, n = edge_keys(f)
    owner = np.tile(np.arange(len(f)), 3)
    order = np.argsort(keys, kind="stable")
    keys, owner = keys[order], owner[order]
    start = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    pair = start[np.diff(np.r_[start, len(keys)]) == 2]
    return np.stack([keys[pair] // n, keys[pair] % n], 1), np.stack(
        [owner[pair], owner[pair + 1]], 1
    )


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (...,) from points `p` (..., D) to the segments `a` -> `b` (..., D), the
    three broadcast together (points (N, 1, D) against segments (S, D) give (N, S))."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def smoothstep(t: np.ndarray) -> np.ndarray:
    """3 t^2 - 2 t^3 of `t` clipped to [0, 1]: a fade with no kink where it reaches 0 or 1."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
