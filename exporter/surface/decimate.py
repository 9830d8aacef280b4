"""Quadric decimation to a triangle budget (fast-simplification) with a vertex map.

fast-simplification reports its edge collapses; following them gives, for every input
vertex, the output vertex it was merged into, which is what carries per-vertex attributes
(skin weights, labels, sides) across the decimation.

Two details matter for our stitched grids. The decimator sweeps the triangles in array
order and stops when the budget is met, so a front-then-back face array comes out with a
coarse front and a fine back. A seeded shuffle removes that bias (deterministic); it shuffles
small spatial blocks of faces (cubes of 16 median edge lengths), and the faces inside each
block, rather than all faces at once, so the sweep stays within a cache-sized patch of
vertices at a time (faster than a global permutation, same budget, no front/back or
top/bottom bias; tools/BENCHMARKS.md). And it can, rarely, leave a pair of coincident opposite
triangles (a fin); such pairs are removed, and if the result is still not a closed
2-manifold in its edges the decimation is retried less aggressively.

fast-simplification keeps the mesh it works on in process-wide C++ state between its
load, simplify and read-back calls, so two threads decimating at once (the part meshes run
side by side, `exporter.threads`) would read each other's meshes: one decimation runs at a
time (`_ONE_AT_A_TIME`).
"""

from __future__ import annotations

import threading

import fast_simplification
import numpy as np
from scipy.spatial import cKDTree

from exporter.geometry import edge_keys
from exporter.surface.smooth import unique_counts

#: Decimation aggressiveness tried in order (fast-simplification's `agg`): 3 leaves ~10x
#: fewer sliver triangles than the default 7 at the same speed; lower values may miss the
#: budget, higher ones are the fallbacks.
AGGRESSIVENESS = (3.0, 2.0, 5.0, 7.0)
#: fast-simplification's mesh is process-wide state: held around each of its calls.
_ONE_AT_A_TIME = threading.Lock()


def collapse_map(n_vertices: int, collapses: np.ndarray) -> np.ndarray:
    """Root vertex (V,) of each input vertex after the collapses ``[keep, removed]``."""
    root = np.arange(n_vertices, dtype=np.int64)
    if len(collapses):
        root[collapses[:, 1]] = collapses[:, 0]
    for _ in range(64):  # pointer jumping: chains halve each round
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    return root


def edge_use_counts(faces: np.ndarray) -> np.ndarray:
    """How many faces use each distinct undirected edge."""
    return unique_counts(edge_keys(faces)[0])[1]


def remove_fins(faces: np.ndarray) -> np.ndarray:
    """Drop faces with repeated vertices and every pair of faces on the same vertex triple."""
    f = np.asarray(faces)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    key = np.sort(f, axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return f[count[inv.ravel()] == 1]


def block_shuffle(points: np.ndarray, faces: np.ndarray, block_edges: float = 16.0) -> np.ndarray:
    """A seeded face order (F,): cubes of `block_edges` median edge lengths in random order,
    the faces inside each cube in random order too (see the module docstring)."""
    f = np.asarray(faces, np.int64)
    centre = points[f].mean(1)
    edge = np.linalg.norm(points[f[:, 1]] - points[f[:, 0]], axis=1)
    size = block_edges * max(float(np.median(edge)), 1e-12)
    cell = ((centre - centre.min(0)) / size).astype(np.int64)
    dims = cell.max(0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    rng = np.random.default_rng(0)
    rank = rng.permutation(int(dims.prod()))[key]
    jitter = rng.permutation(len(f))
    return np.argsort(rank * len(f) + jitter)


def decimate(
    points: np.ndarray, faces: np.ndarray, triangles: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decimate to at most `triangles` faces; returns (points, faces int32, vertex_map (V_in,)).

    `vertex_map[i]` is the output vertex input vertex i was merged into. Meshes already
    within the budget come back unchanged with the identity map.
    """
    if len(faces) <= triangles:
        return points.copy(), faces.astype(np.int32), np.arange(len(points))
    p_in = np.asarray(points, np.float64)
    perm = block_shuffle(p_in, faces)
    f_in = np.ascontiguousarray(np.asarray(faces, np.int32)[perm])
    for agg in AGGRESSIVENESS:
        with _ONE_AT_A_TIME:
            p_out, f_out, coll = fast_simplification.simplify(
                p_in, f_in, target_count=int(triangles), agg=agg, return_collapses=True
            )
        root = collapse_map(len(points), np.asarray(coll, np.int64).reshape(-1, 2))
        alive, _ = unique_counts(root)
        if len(alive) == len(p_out):
            vmap = np.searchsorted(alive, root)
        else:  # collapse log and output disagree (seen rarely): nearest output vertex
            vmap = cKDTree(p_out).query(p_in)[1]
            # every output vertex needs an input vertex (skin and labels come through it):
            # an output vertex no input is nearest to takes its own nearest input vertex
            orphans = np.setdiff1d(np.arange(len(p_out)), vmap)
            if len(orphans):
                vmap[cKDTree(p_in).query(p_out[orphans])[1]] = orphans
        f_out = remove_fins(f_out)
        closed = len(f_out) and np.all(edge_use_counts(f_out) == 2)
        if closed and len(f_out) <= triangles:
            return p_out, f_out.astype(np.int32), vmap
    raise RuntimeError("decimation did not give a closed mesh within budget at any setting")
