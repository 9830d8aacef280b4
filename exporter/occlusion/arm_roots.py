"""`arm_roots`: an arm label that stops short of its shoulder is led back up to it.

The label maps can lose an arm's upper part: the colour MRF cannot tell a sleeve from a
shirt of the same colour (it gives the sleeve to the torso), and where the fitted template's
visible arm lies mostly outside S (a strip a few pixels wide along S's outline) L_init's
Potts term smooths it away. The arm's label then starts mid-arm, its part is a loose rod
skinned to the arm with a slot of torso at the shoulder, and in motion it floats off the body.

The template's own arm, rendered alone, still covers the arm from its shoulder. Within it,
near where it shows (within the labelled arm's own radius of L_SMPL's arm: not where the
template's arm runs hidden behind its body, as a fitted arm behind the back does across the
chest), inside S over the torso and arm labels, pixels are measured by their path length
from the arm's root, the template's torso-arm seam projected. Torso pixels there nearer the
root than the nearest pixel of the arm's largest labelled piece (specks do not count) lie
between the shoulder and the arm: they become arm. An arm that reaches its root keeps its
labels, as does one with no such path (or no labelled piece on the template's arm).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy import ndimage as ndi
from scipy.sparse.csgraph import dijkstra

from exporter.body.parts import PART_INDEX
from exporter.maps.views import View
from exporter.occlusion.mrf import grid_edges


def arm_roots(
    labels: np.ndarray,
    view: View,
    vertex_labels: np.ndarray,
    silhouettes: dict[int, np.ndarray],
    template_labels: np.ndarray,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """`labels` (H, W, -1 outside S) with each arm led up to its shoulder (see the module
    doc); `silhouettes` maps each arm label to the template's arm rendered alone (H, W)
    bool, `template_labels` is L_SMPL; pixels of `keep` (the user's labels) never change."""
    out = np.asarray(labels).astype(np.int16)
    torso = PART_INDEX["torso"]
    for arm, silhouette in silhouettes.items():
        root = _seam_pixels(view, np.asarray(vertex_labels), arm, torso)
        # the template's arm where it shows, or beside that within the arm's own radius
        limb = _main_piece(out == arm)
        radius = ndi.distance_transform_edt(limb).max() if limb.any() else 0.0
        near = ndi.distance_transform_edt(np.asarray(template_labels) != arm) <= radius
        out = lead_to_root(out, arm, silhouette & near, root, keep)
    return out


def lead_to_root(
    labels: np.ndarray,
    arm: int,
    silhouette: np.ndarray,
    root: np.ndarray,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """`labels` with the torso pixels of `silhouette` that lie nearer `root` (path length
    inside the silhouette's torso and `arm` pixels) than the arm's largest piece made `arm`."""
    out = np.asarray(labels).astype(np.int16).copy()
    torso = PART_INDEX["torso"]
    region = silhouette & np.isin(out, (torso, arm))
    if keep is not None:
        region &= ~keep
    seeds = root & region
    limb = _main_piece(out == arm) & region
    if not seeds.any() or not limb.any():
        return out
    dist = _path_lengths(region, seeds)
    rows, cols = np.nonzero(region)
    reach = dist[limb[rows, cols]].min()
    if not np.isfinite(reach):  # no path from the root to the arm: nothing to lead along
        return out
    lead = (dist < reach) & (out[rows, cols] == torso)
    out[rows[lead], cols[lead]] = arm
    return out


def _main_piece(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool the largest 8-connected piece of `mask` (specks beside it do not count)."""
    pieces, n = ndi.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return mask
    return pieces == 1 + int(np.argmax(np.bincount(pieces.ravel())[1:]))


def _seam_pixels(view: View, vertex_labels: np.ndarray, arm: int, torso: int) -> np.ndarray:
    """(H, W) bool pixels under the template's vertices on faces joining `arm` to `torso`."""
    f = np.asarray(view.faces)
    lab = vertex_labels[f]
    seam = np.unique(f[(lab == arm).any(1) & (lab == torso).any(1)])
    xy = np.floor(view.camera.project(np.asarray(view.points)[seam])).astype(np.int64)
    h, w = view.shape
    inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
    out = np.zeros((h, w), bool)
    out[xy[inside, 1], xy[inside, 0]] = True
    return out


def _path_lengths(region: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Per pixel of `region` (row-major order): its 8-neighbour path length from `seeds`."""
    p, q, length = grid_edges(region)
    n = int(region.sum())
    graph = sp.coo_matrix((length, (p, q)), shape=(n, n)).tocsr()
    start = np.flatnonzero(seeds[region])
    return dijkstra(graph, directed=False, indices=start, min_only=True)
