"""Skin weights per vertex from per-pixel lookups; merging and top-K normalisation.

The warp hands us skin weights per pixel of the working image either as arrays of the top-K
influences per pixel (`PixelSkin`) or as a callable evaluated only at the pixels we ask for
(e.g. the template triangle + barycentrics under f(x)). Never an (H, W, J) array.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from exporter.character import Skin

#: A callable skin lookup: pixel coordinates (N, 2) float (x, y, corner origin, pixel
#: centres at +0.5) -> (indices (N, K) int, weights (N, K) float).
SkinFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class PixelSkin:
    """Top-K skin influences per pixel: indices (H, W, K) int32, weights (H, W, K) float32."""

    indices: np.ndarray
    weights: np.ndarray

    def __call__(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.indices.shape[:2]
        c = np.clip(np.floor(xy[:, 0]).astype(np.int64), 0, w - 1)
        r = np.clip(np.floor(xy[:, 1]).astype(np.int64), 0, h - 1)
        return self.indices[r, c], self.weights[r, c]


SkinLookup = PixelSkin | SkinFunction


def top_k(dense: np.ndarray, k: int) -> Skin:
    """Top-`k` influences of dense per-vertex weights (V, J), sorted, rows summing to 1."""
    v, j = dense.shape
    k_eff = min(k, j)
    part = np.argpartition(-dense, k_eff - 1, axis=1)[:, :k_eff]
    w = np.take_along_axis(dense, part, 1)
    order = np.argsort(-w, axis=1, kind="stable")
    idx = np.take_along_axis(part, order, 1)
    w = np.take_along_axis(w, order, 1)
    s = w.sum(1, keepdims=True)
    if np.any(s <= 0):
        raise ValueError("a vertex has no positive skin weight; check the skin lookup")
    w = (w / s).astype(np.float32)
    w[:, 0] += np.float32(1.0) - w.sum(1)  # exact float32 sum
    if k_eff < k:  # pad with zero-weight copies of the main joint
        idx = np.concatenate([idx, np.repeat(idx[:, :1], k - k_eff, 1)], 1)
        w = np.concatenate([w, np.zeros((v, k - k_eff), np.float32)], 1)
    return Skin(indices=idx.astype(np.int32), weights=w)


def merged_skin(
    indices: np.ndarray, weights: np.ndarray, groups: np.ndarray, n_groups: int, k: int = 4
) -> Skin:
    """Average the sparse influences (N, K_in) of the members of each group, keep top-`k`.

    `groups` (N,) is the output vertex of each input sample (e.g. the decimation map).
    The (n_groups, J) intermediate is sparse-summed; J is the joint count, never pixels.
    """
    kin = indices.shape[1]
    w = np.asarray(weights, np.float64)
    w = w / np.maximum(w.sum(1, keepdims=True), 1e-12)
    n_joints = int(indices.max()) + 1
    rows = np.repeat(groups, kin)
    mat = sp.csr_matrix((w.ravel(), (rows, indices.ravel())), shape=(n_groups, n_joints))
    return top_k(mat.toarray(), k)
