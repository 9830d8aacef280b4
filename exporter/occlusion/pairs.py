"""Surface distance of label-boundary pixel pairs (Photo Wake-Up §4.2).

Two neighbouring pixels with different labels are neighbours on the body only when their
template surface points are. Each label region of a label map is warped onto the same label
of the template view with the part-by-part MVC warp f_ℓ (`exporter.warp.warp_part`); for
every 8-neighbour pair (p, q) of different labels the template points at f_{L(p)}(p) and
f_{L(q)}(q) are back-projected onto the posed template mesh (triangle + barycentrics of the
view) and compared by their geodesic distance on the mesh (Dijkstra over mesh edges, cut off
at a limit). The occlusion boundary (`boundaries.py`) and the contacts (`contacts.py`) are
thresholds of these distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy import ndimage as ndi
from scipy.sparse.csgraph import dijkstra

from exporter.body.parts import PART_NAMES
from exporter.errors import OperatingRangeError
from exporter.geometry import unique_edges
from exporter.maps.views import View
from exporter.occlusion.mrf import grid_edges
from exporter.threads import thread_map
from exporter.warp import PartWarp, warp_part

#: Boundary samples per label warp: f_ℓ only has to land on the right stretch of the
#: template part, so a coarser outline than the reconstruction warp's keeps this step fast.
LABEL_WARP_POINTS = 160


def label_warps(
    view: View,
    labels: np.ndarray,
    vertex_labels: np.ndarray,
    min_pixels: int = 30,
    needed: np.ndarray | None = None,
) -> list[tuple[int, PartWarp]]:
    """f_ℓ for every label ℓ with at least `min_pixels` in `labels` and in the template view.

    A label region in several pieces (a torso cut in two by a forearm) is warped piece by
    piece onto the same template part (the warp needs one region); specks are left out.
    `needed` (H, W) bool: only pieces touching these pixels are warped.
    """
    from exporter.maps.views import label_map

    template = label_map(view, vertex_labels)
    jobs = []
    for lab in np.unique(labels[labels >= 0]):
        if (template == lab).sum() < min_pixels:
            continue
        pieces, n = ndi.label(labels == lab, structure=np.ones((3, 3)))
        for k in range(1, n + 1):
            piece = pieces == k
            if piece.sum() < min_pixels or (needed is not None and not needed[piece].any()):
                continue
            jobs.append((int(lab), piece))

    def warp(lab: int, piece: np.ndarray) -> PartWarp | None:
        try:
            return warp_part(
                view, piece, [lab], vertex_labels=vertex_labels, max_points=LABEL_WARP_POINTS
            )
        except (ValueError, OperatingRangeError):
            return None  # a sliver the warp cannot outline: its pixels get no surface point

    warps = thread_map(warp, *zip(*jobs, strict=True))  # side by side
    return [(lab, w) for (lab, _), w in zip(jobs, warps, strict=True) if w is not None]


def surface_vertices(
    view: View, labels: np.ndarray, warps: list[tuple[int, PartWarp]]
) -> np.ndarray:
    """(H, W) template vertex nearest to f_{L(x)}(x) per labelled pixel (-1 where unknown).

    Holes of a warp (f(x) off the template part) take the vertex of the nearest pixel of the
    same label that has one.
    """
    out = np.full(labels.shape, -1, np.int64)
    for lab, w in warps:
        part = (labels == lab) & w.mask
        known = part & (w.tri >= 0)
        if not known.any():
            continue
        corner = np.argmax(w.bary[known], axis=1)
        vert = np.full(labels.shape, -1, np.int64)
        vert[known] = view.faces[w.tri[known], corner]
        need = part & ~known
        if need.any():
            _, (ri, ci) = ndi.distance_transform_edt(~known, return_indices=True)
            vert[need] = vert[ri[need], ci[need]]
        out[part] = vert[part]
    return out


def mesh_graph(points: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse graph of mesh edges weighted by their length."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = unique_edges(np.sort(e, axis=1))
    d = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    n = len(points)
    g = sp.coo_matrix((d, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


@dataclass(frozen=True)
class PairDistances:
    """Label-boundary pixel pairs (8-neighbours inside the mask) with their surface distance.

    ``distance`` is the geodesic distance (m) between the pair's template surface points, inf
    where it exceeds the Dijkstra limit or a point is unknown. ``vertex`` is the template
    vertex of each pixel (-1 where unknown), ``warps`` the per-label warps it came from.
    """

    p: tuple[np.ndarray, np.ndarray]  # (rows, cols) of the first pixel of each pair
    q: tuple[np.ndarray, np.ndarray]  # (rows, cols) of the second pixel
    label_p: np.ndarray  # (n,) int labels
    label_q: np.ndarray
    distance: np.ndarray  # (n,) float64
    vertex: np.ndarray  # (H, W) int64
    warps: list[tuple[int, PartWarp]]
    shape: tuple[int, int]

    def pixels(self, select: np.ndarray) -> np.ndarray:
        """(H, W) bool: both pixels of the selected pairs."""
        out = np.zeros(self.shape, bool)
        out[self.p[0][select], self.p[1][select]] = True
        out[self.q[0][select], self.q[1][select]] = True
        return out

    def involving(self, labels) -> np.ndarray:
        """(n,) bool: pairs with one pixel of the given labels and the other of another."""
        labels = np.asarray(tuple(labels))
        return np.isin(self.label_p, labels) | np.isin(self.label_q, labels)


def label_pair_distances(
    view: View,
    mask: np.ndarray,
    labels: np.ndarray,
    vertex_labels: np.ndarray,
    pairs: frozenset[tuple[int, int]],
    limit: float = 0.12,
) -> PairDistances:
    """Surface distance of every 8-neighbour pixel pair of `mask` whose `labels` differ and
    form one of `pairs` (sorted label pairs), up to `limit` (m).

    Each label piece touching such a pair is warped onto its own template part (`label_warps`)
    to find the template surface point of its pixels; the distance is then measured on the
    posed template mesh of `view`.
    """
    mask = np.asarray(mask, bool)
    rows, cols = np.nonzero(mask)
    p, q, _ = grid_edges(mask)
    lp, lq = labels[rows[p], cols[p]], labels[rows[q], cols[q]]
    lo, hi = np.minimum(lp, lq), np.maximum(lp, lq)
    n = len(PART_NAMES)
    allowed = np.zeros((n, n), bool)
    for a, b in pairs:
        allowed[a, b] = True
    cand = (lp != lq) & (lo >= 0) & allowed[np.clip(lo, 0, n - 1), np.clip(hi, 0, n - 1)]
    needed = np.zeros(mask.shape, bool)
    needed[rows[p[cand]], cols[p[cand]]] = True
    needed[rows[q[cand]], cols[q[cand]]] = True
    warps = label_warps(view, labels, vertex_labels, needed=needed)
    vert = surface_vertices(view, labels, warps)
    p, q = p[cand], q[cand]
    rp, cp, rq, cq = rows[p], cols[p], rows[q], cols[q]
    vp, vq = vert[rp, cp], vert[rq, cq]
    dist = np.full(len(p), np.inf)
    known = (vp >= 0) & (vq >= 0)
    if known.any():
        src, inv = np.unique(vp[known], return_inverse=True)
        d = dijkstra(mesh_graph(view.points, view.faces), indices=src, limit=limit)
        dist[known] = d[inv, vq[known]]
    return PairDistances((rp, cp), (rq, cq), lp[cand], lq[cand], dist, vert, warps, mask.shape)
