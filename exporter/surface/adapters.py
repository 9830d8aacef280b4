"""`SideInput` from the warp room's `PartWarp` (one side of one part).

The warp already gives N(x) (front-camera frame, holes filled) and Z_template(f(x)); skin
weights are evaluated on demand with `exporter.warp.warp_skin` at the pixels the mesher asks
for, and part labels from the template triangle at f(x) (nearest vertex), holes taking the
nearest known label.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi

from exporter.character import Skin
from exporter.maps.views import View
from exporter.surface.build import SideInput
from exporter.warp.part import PartWarp, warp_skin


def warped_labels(warp: PartWarp, view: View, vertex_labels: np.ndarray) -> np.ndarray:
    """(H, W) int16 template part label at f(x) over the warp's mask; -1 outside."""
    h, w = warp.mask.shape
    out = np.full((h, w), -1, np.int16)
    known = warp.mask & (warp.tri >= 0)
    if not known.any():
        return out
    corner = np.argmax(warp.bary[known], axis=1)
    out[known] = np.asarray(vertex_labels)[view.faces[warp.tri[known], corner]]
    need = warp.mask & ~known
    if need.any():
        _, (ri, ci) = ndi.distance_transform_edt(~known, return_indices=True)
        out[need] = out[ri[need], ci[need]]
    return out


def side_input(
    warp: PartWarp,
    view: View,
    skin: Skin,
    vertex_labels: np.ndarray | None = None,
    max_influences: int = 4,
) -> SideInput:
    """The surface stage's input for one side from its `PartWarp` and template `View`."""

    def lookup(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, w = warp.mask.shape
        cols = np.clip(np.floor(xy[:, 0]).astype(np.int64), 0, w - 1)
        rows = np.clip(np.floor(xy[:, 1]).astype(np.int64), 0, h - 1)
        s = warp_skin(warp, view, skin, rows, cols, max_influences)
        return s.indices, s.weights

    labels = None if vertex_labels is None else warped_labels(warp, view, vertex_labels)
    return SideInput(
        mask=warp.mask,
        normals=warp.normals,
        template_depth=warp.depth,
        skin=lookup,
        labels=labels,
        camera=view.camera,
        mirrored=False,
    )
