"""Small mesh geometry every room needs: face and vertex normals of triangle meshes."""

from __future__ import annotations

import numpy as np


def face_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted (unnormalised) normals (F, 3) of counter-clockwise triangles."""
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    return np.cross(b - a, c - a)


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3) float32: the area-weighted mean of the incident faces
    (zero for vertices no face uses)."""
    fn = face_normals(points, faces)
    idx = np.asarray(faces, dtype=np.int64).ravel()
    n = len(points)
    vn = np.stack([np.bincount(idx, np.repeat(fn[:, c], 3), minlength=n) for c in range(3)], 1)
    length = np.linalg.norm(vn, axis=1, keepdims=True)
    return (vn / np.where(length > 0, length, 1.0)).astype(np.float32)
