"""Skin-weight relaxation where the character's own motion would tear its mesh.

Cutting separates the parts the photo shows touching (`exporter.occlusion.contacts`), but a
single part can still carry a hard weight step: a knee folded flat in the photo, a crotch
where both thighs meet the pelvis, a forearm the label map could not tell from the chest. An
edge across such a step stretches by the full distance the two bones move apart. Here the
mesh is posed by linear blend skinning at sampled frames of its clips; wherever an edge
lengthens by more than `target`, the weights in a region around it are replaced by their
harmonic interpolation from the region's border (the smoothest blend along the mesh), and
the region grows while it still tears, spreading the step over enough rings of vertices that
the skin stretches like rubber instead of tearing. Each round grows the region around the worst
tears only (within `FOCUS` of the worst edge), so the budget goes where the mesh tears most
rather than to every edge barely over the target; and since re-solving a larger region can
undo some of what a smaller one achieved, the best round's weights are kept. UV-seam copies of
a vertex are relaxed as one vertex, so they keep equal weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from exporter.character import Skin
from exporter.geometry import unique_edges, weld_ids
from exporter.surface.skin import top_k

#: Edge lengthening (m) above which the weights around an edge are relaxed: above what the
#: template body itself reaches in the built-in clips (4.0 cm), below the 6 cm that tears.
RELAX_TARGET = 0.045
#: Most rounds; each grows the relaxed region where it still tears and solves it again.
#: Focused rounds grow the region slowly: the yoga tree pose needs 88 (tools/BENCHMARKS.md).
RELAX_ROUNDS = 90
#: Rings of neighbours added around the tearing edges per round (more while they add none).
RING_GROWTH = 2
#: At most this fraction of the mesh is relaxed: beyond it the character would move like
#: jelly, and what still tears is left (and reported) for a better cut. The yoga tree pose
#: (a folded knee and both elbows folded flat) needs 27 %; the other shared items under 22 %.
MAX_RELAXED = 0.3
#: A round grows the region around the edges stretching at least this fraction of the worst
#: one (and more than the target): the budget goes to the worst tears before the mild ones
#: (figures in tools/BENCHMARKS.md).
FOCUS = 0.8


#: Vertices re-skinned per block by `PosedPoints.update`.
POSE_BLOCK = 128
#: Edges measured per block by `edge_elongation`.
EDGE_BLOCK = 256
#: Weight of a vertex's own weights against its neighbours' in the blend: small, so the
#: blend is nearly harmonic, but it keeps a region with no border (a whole part mesh) posed.
SCREEN = 0.05


def harmonic_weights(
    adjacency: sp.csr_matrix, degree: np.ndarray, dense: np.ndarray, region: np.ndarray
) -> np.ndarray:
    """(|region|, J) the smoothest weights inside `region` given those outside: the discrete
    harmonic (graph-Laplace) interpolation, each vertex the mean of its neighbours, screened
    by `SCREEN` towards its own weights (well posed where the region has no border)."""
    inside = np.flatnonzero(region)
    a_in = adjacency[inside]
    # Only the region's border and the joints weighting it enter: the other columns of the
    # right-hand side are zero, and so are their solutions.
    border = np.flatnonzero(~region & (adjacency @ region.astype(np.float64) > 0))
    lap = sp.diags(degree[inside] + SCREEN) - a_in[:, inside]
    rhs = np.asarray(a_in[:, border] @ dense[border] + SCREEN * dense[inside])
    joints = np.flatnonzero(rhs.any(axis=0))
    solved = np.zeros_like(rhs)
    solved[:, joints] = np.clip(spla.splu(lap.tocsc()).solve(rhs[:, joints]), 0.0, None)
    total = solved.sum(axis=1, keepdims=True)
    return np.where(total > 0, solved / np.maximum(total, 1e-12), dense[inside])


@dataclass(frozen=True)
class RelaxReport:
    """How much relaxing was needed: worst lengthening before/after (m), vertices touched."""

    before_m: float
    after_m: float
    vertices: int
    rounds: int

    def to_dict(self) -> dict:
        return {
            "max_edge_elongation_before_cm": round(100 * self.before_m, 2),
            "max_edge_elongation_after_cm": round(100 * self.after_m, 2),
            "vertices_relaxed": self.vertices,
            "rounds": self.rounds,
        }


def weld(points: np.ndarray, tolerance: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(welded id per vertex (V,), one representative vertex per welded id): vertices within
    `tolerance` (m) of each other (UV-seam copies) share an id."""
    lowest = weld_ids(np.asarray(points, np.float64), tolerance)
    rep, ids = np.unique(lowest, return_inverse=True)
    return ids.ravel(), rep


def welded_edges(faces: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(E, 2) unique edges of `faces` between welded ids (degenerate ones dropped)."""
    f = ids[np.asarray(faces)]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return unique_edges(e[e[:, 0] != e[:, 1]])


def pose_matrices(bind_world: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(T, J, 3, 4) skinning matrices world_t · bind⁻¹ of posed joint worlds (T, J, 4, 4)."""
    inv = np.linalg.inv(np.asarray(bind_world, np.float64))
    return (np.asarray(poses, np.float64) @ inv)[..., :3, :]


class PosedPoints:
    """The mesh's points skinned at every pose, ``points`` (V, T, 3), kept up to date as
    weights change.

    Vertex-major, so the points of an edge's ends at every pose are two contiguous rows; and
    skinned from the top influences (indices, weights (V, K)) rather than dense (V, J)
    weights, which are zero but for K joints per vertex.
    """

    def __init__(
        self, points: np.ndarray, indices: np.ndarray, weights: np.ndarray, matrices: np.ndarray
    ) -> None:
        t, j = matrices.shape[:2]
        self._homo = np.concatenate([points, np.ones((len(points), 1))], axis=1)
        self._m = np.ascontiguousarray(matrices.transpose(1, 0, 2, 3).reshape(j, t * 12))
        self._t = t
        self.points = np.empty((len(points), t, 3))
        self.update(indices, weights, np.arange(len(points)))

    def update(self, indices: np.ndarray, weights: np.ndarray, rows: np.ndarray) -> None:
        """Re-skin the vertices `rows` with their (new) influences (len(rows), K).

        In blocks of `POSE_BLOCK` vertices, so the blended matrices (block, T·12) stay in
        cache (twice as fast as one pass over a big region).
        """
        w = np.asarray(weights, np.float64)
        for s in range(0, len(rows), POSE_BLOCK):
            b = slice(s, s + POSE_BLOCK)
            blended = w[b, 0, None] * self._m[indices[b, 0]]
            for i in range(1, indices.shape[1]):
                blended += w[b, i, None] * self._m[indices[b, i]]
            blended = blended.reshape(len(blended), self._t, 3, 4)
            self.points[rows[b]] = np.einsum("vtij,vj->vti", blended, self._homo[rows[b]])


def edge_elongation(posed: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(E,) largest lengthening (m) of each edge over the posed points (V, T, 3), in blocks
    of `EDGE_BLOCK` edges (cache-sized differences)."""
    out = np.empty(len(edges))
    for s in range(0, len(edges), EDGE_BLOCK):
        e = edges[s : s + EDGE_BLOCK]
        d = posed[e[:, 0]] - posed[e[:, 1]]
        out[s : s + EDGE_BLOCK] = np.einsum("etk,etk->et", d, d).max(axis=1)
    return np.sqrt(out) - rest


@dataclass(frozen=True)
class SkinGraph:
    """A mesh's welded vertex graph with dense weights (UV-seam copies as one vertex)."""

    ids: np.ndarray  # (V,) welded id of each vertex
    rep: np.ndarray  # (n,) a representative vertex per welded id
    edges: np.ndarray  # (E, 2) welded edges
    adjacency: sp.csr_matrix  # (n, n)
    degree: np.ndarray  # (n,)
    dense: np.ndarray  # (n, J) weights

    @classmethod
    def of(cls, points: np.ndarray, faces: np.ndarray, skin: Skin, joints: int) -> SkinGraph:
        ids, rep = weld(points)
        edges = welded_edges(faces, ids)
        n, k = len(rep), skin.indices.shape[1]
        rows = np.repeat(np.arange(n), k)
        w = np.asarray(skin.weights, np.float64)[rep].ravel()
        dense = sp.csr_matrix(
            (w, (rows, np.asarray(skin.indices)[rep].ravel())), shape=(n, joints)
        ).toarray()
        adjacency = sp.coo_matrix(
            (np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())), shape=(n, n)
        ).tocsr()
        degree = np.maximum(np.asarray(adjacency.sum(axis=1)).ravel(), 1.0)
        return cls(ids, rep, edges, adjacency, degree, dense)

    def skin(self, original: Skin, touched: np.ndarray) -> Skin:
        """`original` with the welded vertices `touched` (n,) taking the graph's weights
        (top influences, as many as `original` has); the others bit for bit."""
        k = original.indices.shape[1]
        idx, w = np.asarray(original.indices).copy(), np.asarray(original.weights).copy()
        if not touched.any():
            return original
        fixed = top_k(self.dense[touched], k)
        index = np.full(len(self.rep), -1)
        index[np.flatnonzero(touched)] = np.arange(int(touched.sum()))
        which = index[self.ids]
        moved = which >= 0
        idx[moved], w[moved] = fixed.indices[which[moved]], fixed.weights[which[moved]]
        return Skin(indices=idx.astype(np.int32), weights=w.astype(np.float32))


def blend_skin(points: np.ndarray, faces: np.ndarray, skin: Skin, region: np.ndarray) -> Skin:
    """`skin` with the vertices of `region` (V,) bool given the harmonic blend of the weights
    around them (a garment's cloth between pelvis and legs); the others unchanged."""
    joints = int(np.asarray(skin.indices).max()) + 1
    graph = SkinGraph.of(points, faces, skin, joints)
    inside = np.zeros(len(graph.rep), bool)
    inside[graph.ids[np.asarray(region, bool)]] = True
    if not inside.any() or inside.all():
        return skin
    graph.dense[inside] = harmonic_weights(graph.adjacency, graph.degree, graph.dense, inside)
    return graph.skin(skin, inside)


def relax_skin(
    points: np.ndarray,
    faces: np.ndarray,
    skin: Skin,
    bind_world: np.ndarray,
    poses: np.ndarray,
    target: float = RELAX_TARGET,
    rounds: int = RELAX_ROUNDS,
) -> tuple[Skin, RelaxReport]:
    """`skin` relaxed so that no edge of the mesh lengthens by more than `target` (m) in the
    joint worlds `poses` (T, J, 4, 4), as far as `rounds` and the `MAX_RELAXED` budget get;
    the weights of the round with the least worst lengthening are returned (the report's
    ``rounds`` is that round). Vertices whose edges never tear keep their weights bit for bit."""
    g = SkinGraph.of(points, faces, skin, len(bind_world))
    k = skin.indices.shape[1]
    p = np.asarray(points, np.float64)[g.rep]
    n, edges = len(g.rep), g.edges
    matrices = pose_matrices(bind_world, poses)
    rest = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
    indices, weights = np.asarray(skin.indices)[g.rep], np.asarray(skin.weights)[g.rep]
    posed = PosedPoints(p, indices, weights, matrices)
    stretch = edge_elongation(posed.points, edges, rest)
    before = float(stretch.max(initial=0.0))
    touched = np.zeros(n, bool)
    budget = int(MAX_RELAXED * n)
    best = _Round(before, touched.copy(), np.zeros((0, g.dense.shape[1])), 0)
    for done in range(1, rounds + 1):
        bad = np.flatnonzero(stretch > max(target, FOCUS * stretch.max(initial=0.0)))
        room = budget - int(touched.sum())
        if bad.size == 0 or room <= 0:
            break
        worst_first = edges[bad[np.argsort(-stretch[bad], kind="stable")]].ravel()
        seeds = worst_first[np.sort(np.unique(worst_first, return_index=True)[1])][:room]
        fresh = np.zeros(n, bool)
        fresh[seeds] = True
        rings = 0  # at least RING_GROWTH rings, more until the region takes new vertices
        while rings < RING_GROWTH or (touched | fresh).sum() == touched.sum():
            ring = fresh | np.asarray(g.adjacency @ fresh.astype(np.float64) > 0).ravel()
            if (touched | ring).sum() > budget or ring.sum() == fresh.sum():
                break
            fresh, rings = ring, rings + 1
        if (touched | fresh).sum() == touched.sum():
            break
        touched |= fresh
        rows = np.flatnonzero(touched)
        blend = top_k(harmonic_weights(g.adjacency, g.degree, g.dense, touched), k)
        g.dense[rows] = 0.0
        g.dense[rows[:, None], blend.indices] = blend.weights  # what will be shipped
        posed.update(blend.indices, blend.weights, rows)
        near = touched[edges].any(axis=1)
        stretch[near] = edge_elongation(posed.points, edges[near], rest[near])
        if stretch.max(initial=0.0) < best.worst:
            best = _Round(float(stretch.max()), touched.copy(), g.dense[rows].copy(), done)
    g.dense[np.flatnonzero(best.touched)] = best.dense
    relaxed = g.skin(skin, best.touched)
    return relaxed, RelaxReport(before, best.worst, int(best.touched.sum()), best.round)


@dataclass(frozen=True)
class _Round:
    """The relaxation after its best round: worst lengthening (m), region, its weights."""

    worst: float
    touched: np.ndarray  # (n,) bool
    dense: np.ndarray  # (touched.sum(), J) weights of the touched vertices
    round: int
