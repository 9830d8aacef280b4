"""Manifold topology of polygon meshes: which vertices and edges are not manifold.

A manifold edge has at most two faces. A manifold vertex has one fan: its faces are all
connected to each other through the edges they share at that vertex (a "bowtie" vertex,
where two fans touch at a point, is not). Borders are allowed: an open mesh is manifold when
every border vertex has one fan. This is the definition NVIDIA's ManifoldChecker (VG.007)
counts with, written as vectorised numpy so a 20k-triangle body takes milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ManifoldDefects:
    """Vertex indices with more than one fan, and edges (sorted vertex pairs) of 3+ faces."""

    vertices: np.ndarray
    edges: np.ndarray

    @property
    def ok(self) -> bool:
        return not len(self.vertices) and not len(self.edges)


def manifold_defects(counts: np.ndarray, indices: np.ndarray, n_points: int) -> ManifoldDefects:
    """Non-manifold vertices and edges of the mesh with face sizes `counts` and corner
    vertex `indices` (USD's faceVertexCounts / faceVertexIndices)."""
    counts = np.asarray(counts, np.int64)
    vert = np.asarray(indices, np.int64)
    if not len(vert):
        return ManifoldDefects(np.zeros(0, np.int64), np.zeros((0, 2), np.int64))
    start = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(len(vert)) - start
    nxt = start + (local + 1) % np.repeat(counts, counts)  # the corner after each corner
    a, b = vert, vert[nxt]
    key = np.minimum(a, b) * np.int64(n_points) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    uniq, first, per_edge = np.unique(key[order], return_index=True, return_counts=True)
    bad_edges = uniq[per_edge > 2]

    # two corners of the same vertex are in one fan when their faces share a two-face edge
    # through that vertex: join the corners at both ends of each such edge
    two = first[per_edge == 2]
    c1, c2 = order[two], order[two + 1]
    n1, n2 = nxt[c1], nxt[c2]
    same = vert[c1] == vert[c2]  # both faces run the edge the same way (flipped winding)
    pairs_a = np.concatenate([c1, n1])
    pairs_b = np.concatenate([np.where(same, c2, n2), np.where(same, n2, c2)])
    labels = _components(len(vert), pairs_a, pairs_b)
    fans = np.unique(vert * np.int64(len(vert)) + labels) // np.int64(len(vert))
    bad_vertices = np.flatnonzero(np.bincount(fans, minlength=n_points) > 1)
    edges = np.stack([bad_edges // n_points, bad_edges % n_points], axis=1)
    return ManifoldDefects(bad_vertices, edges)


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected-component label (the smallest member) of each of `n` nodes joined by the
    pairs (a, b): min-label propagation with pointer jumping."""
    labels = np.arange(n)
    while True:
        low = np.minimum(labels[a], labels[b])
        new = labels.copy()
        np.minimum.at(new, a, low)
        np.minimum.at(new, b, low)
        new = new[new]
        if np.array_equal(new, labels):
            return labels
        labels = new
