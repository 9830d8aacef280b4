"""Occlusion boundaries and the occlusion mask O (Photo Wake-Up §4.2).

Two neighbouring pixels with different labels lie on an occlusion boundary when their
template surface points are not neighbours on the body surface. Each label region of L_init
is warped onto the same label of the template view with the part-by-part MVC warp f_ℓ
(`exporter.warp.warp_part`); for every 8-neighbour pair (p, q) along an arm region's
boundary the template points at f_{L(p)}(p) and f_{L(q)}(q) are back-projected onto the
posed template mesh (triangle + barycentrics of the view) and compared by their geodesic
distance on the mesh (Dijkstra over mesh edges, cut off at the threshold). Pairs farther
apart than the threshold are occlusion pixels; dilating them gives O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy import ndimage as ndi
from scipy.sparse.csgraph import dijkstra

from exporter.errors import OperatingRangeError
from exporter.maps.views import View
from exporter.occlusion.mrf import grid_edges
from exporter.warp import PartWarp, warp_part

#: Surface distance (m) beyond which two image neighbours are not surface neighbours.
GEODESIC_THRESHOLD = 0.12
#: Boundary samples per label warp: f_ℓ only has to land on the right stretch of the
#: template part, so a coarser outline than the reconstruction warp's keeps this step fast.
LABEL_WARP_POINTS = 160


@dataclass(frozen=True)
class OcclusionBoundary:
    """Occlusion pixels and the mask O, with the per-label warps they came from."""

    pixels: np.ndarray  # (H, W) bool, pixels of flagged pairs
    mask: np.ndarray  # (H, W) bool, O = pixels dilated, inside S
    vertex: np.ndarray  # (H, W) int64 template vertex at f_L(x)(x), -1 outside S
    warps: list[tuple[int, PartWarp]]  # (label, f_ℓ of one piece), front view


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
    out = []
    for lab in np.unique(labels[labels >= 0]):
        if (template == lab).sum() < min_pixels:
            continue
        pieces, n = ndi.label(labels == lab, structure=np.ones((3, 3)))
        for k in range(1, n + 1):
            piece = pieces == k
            if piece.sum() < min_pixels or (needed is not None and not needed[piece].any()):
                continue
            try:
                warp = warp_part(
                    view,
                    piece,
                    [int(lab)],
                    vertex_labels=vertex_labels,
                    max_points=LABEL_WARP_POINTS,
                )
            except (ValueError, OperatingRangeError):
                continue  # a sliver the warp cannot outline: its pixels get no surface point
            out.append((int(lab), warp))
    return out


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
    e = np.unique(np.sort(e, axis=1), axis=0)
    d = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    n = len(points)
    g = sp.coo_matrix((d, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


def occlusion_boundary(
    view: View,
    mask: np.ndarray,
    labels: np.ndarray,
    vertex_labels: np.ndarray,
    arm_labels: tuple[int, ...],
    *,
    threshold: float = GEODESIC_THRESHOLD,
    radius: int | None = None,
) -> OcclusionBoundary:
    """Occlusion pixels along the arm regions of `labels` (L_init) and the dilated mask O.

    `radius` (pixels) of the dilation defaults to 2 % of the person's height in the image.
    """
    mask = np.asarray(mask, bool)
    rows, cols = np.nonzero(mask)
    p, q, _ = grid_edges(mask)
    lp, lq = labels[rows[p], cols[p]], labels[rows[q], cols[q]]
    arms = np.asarray(arm_labels)
    cand = (lp != lq) & (np.isin(lp, arms) | np.isin(lq, arms))
    # Only the label pieces along arm boundaries need their warp f_ℓ.
    needed = np.zeros(mask.shape, bool)
    needed[rows[p[cand]], cols[p[cand]]] = True
    needed[rows[q[cand]], cols[q[cand]]] = True
    warps = label_warps(view, labels, vertex_labels, needed=needed)
    vert = surface_vertices(view, labels, warps)
    vp, vq = vert[rows[p], cols[p]], vert[rows[q], cols[q]]
    cand &= (vp >= 0) & (vq >= 0)
    pixels = np.zeros(mask.shape, bool)
    if cand.any():
        a, b = vp[cand], vq[cand]
        src, inv = np.unique(a, return_inverse=True)
        dist = dijkstra(mesh_graph(view.points, view.faces), indices=src, limit=threshold)
        far = ~(dist[inv, b] <= threshold)
        sel = np.flatnonzero(cand)[far]
        pixels[rows[p[sel]], cols[p[sel]]] = True
        pixels[rows[q[sel]], cols[q[sel]]] = True
    if radius is None:
        height = np.flatnonzero(mask.any(axis=1))
        radius = max(2, round(0.02 * (height[-1] - height[0] + 1)))
    disk = _disk(radius)
    o = ndi.binary_dilation(pixels, structure=disk) & mask if pixels.any() else pixels.copy()
    return OcclusionBoundary(pixels=pixels, mask=o, vertex=vert, warps=warps)


def _disk(r: int) -> np.ndarray:
    y, x = np.mgrid[-r : r + 1, -r : r + 1]
    return x * x + y * y <= r * r
