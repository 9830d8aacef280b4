"""Skin weights that respect the body-part labels of the photo.

Near a cut between two touching parts (legs pressed together, a hand against a thigh), the
warp blends the template on both sides of the cut, so a vertex of the left leg can pick up
weights of the right leg's bones, and the two sides still pull each other apart in motion.
The same happens wherever one of the template's limbs hides another in the view a side is
warped onto (feet overlapping, seen from behind; a raised foot against the other knee): the
skin at f(x) is the hiding limb's. The label map is the authority on which part a pixel
shows: a vertex labelled ``leg_l`` may be moved by the left leg's bones and by the torso's
(its attachment), never by the other leg's or an arm's. A forbidden weight moves to the
mirror bone on the vertex's own side (``calf_r`` → ``calf_l``) when that is allowed, else it
is dropped. The template itself agrees: 32 of its 13380 vertices carry a forbidden weight,
none above 0.1 (the head's and hands'), so its own blends across the crotch and the
shoulders are kept.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import ndimage as ndi

from exporter.body.parts import PART_NAMES, bone_part
from exporter.character import Skin
from exporter.surface.build import SkinnedMesh
from exporter.surface.skin import top_k

#: Limb bones that also move the torso beside them (the shoulder and the hip).
ATTACHMENT_BONES = ("upperarm_l", "upperarm_r", "thigh_l", "thigh_r")
#: The bone a vertex of each part falls back to when none of its weights is allowed.
ANCHOR_BONES = {
    "torso": "spine_01",
    "head": "head",
    "arm_l": "upperarm_l",
    "arm_r": "upperarm_r",
    "leg_l": "thigh_l",
    "leg_r": "thigh_r",
}


def allowed_bones(bone_names: tuple[str, ...]) -> np.ndarray:
    """(P, J) bool: which bones may move a vertex of each part (`PART_NAMES` order)."""
    parts = [bone_part(n) for n in bone_names]
    out = np.zeros((len(PART_NAMES), len(bone_names)), bool)
    for p, part in enumerate(PART_NAMES):
        for j, (name, owner) in enumerate(zip(bone_names, parts, strict=True)):
            out[p, j] = (
                owner in (part, "torso")
                or (part == "torso" and (owner == "head" or name in ATTACHMENT_BONES))
                or (part == "head" and owner == "torso")
            )
    return out


def mirror_bones(bone_names: tuple[str, ...]) -> np.ndarray:
    """(J,) index of each bone's mirror (``_l`` ↔ ``_r``); the bone itself when it has none."""
    index = {n: j for j, n in enumerate(bone_names)}
    swap = {"_l": "_r", "_r": "_l"}
    return np.array(
        [
            index.get(n[:-2] + swap[n[-2:]], j) if n[-2:] in swap else j
            for j, n in enumerate(bone_names)
        ],
        np.int64,
    )


def vertex_labels(rows: np.ndarray, cols: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(V,) part label of each vertex in pixel (rows, cols): `labels` there, or at the nearest
    labelled pixel (rim vertices sit on pixel corners, some just outside the labelled region)."""
    known = labels >= 0
    if not known.any():
        return np.full(len(rows), -1, np.int16)
    _, (ri, ci) = ndi.distance_transform_edt(~known, return_indices=True)
    return labels[ri[rows, cols], ci[rows, cols]].astype(np.int16)


def restrict_skin(skin: Skin, parts: np.ndarray, bone_names: tuple[str, ...]) -> Skin:
    """`skin` with every vertex's influences limited to the bones its part allows (`parts`
    (V,) labels, -1 = leave as is). Rows with nothing forbidden are returned unchanged."""
    allowed = allowed_bones(bone_names)
    idx, w = np.asarray(skin.indices), np.asarray(skin.weights)
    labelled = parts >= 0
    ok = np.ones(idx.shape, bool)
    ok[labelled] = allowed[parts[labelled, None], idx[labelled]]
    bad = np.flatnonzero(~np.all(ok | (w <= 0), axis=1))
    if bad.size == 0:
        return skin
    mirror = mirror_bones(bone_names)
    sub_idx, sub_w, sub_part = idx[bad], w[bad].astype(np.float64), parts[bad]
    moved = np.where(ok[bad], sub_idx, mirror[sub_idx])
    keep = allowed[sub_part[:, None], moved]
    dense = np.zeros((len(bad), len(bone_names)))
    rows = np.repeat(np.arange(len(bad)), idx.shape[1])
    np.add.at(dense, (rows, moved.ravel()), np.where(keep, sub_w, 0.0).ravel())
    empty = dense.sum(1) <= 0
    if empty.any():
        index = {n: j for j, n in enumerate(bone_names)}
        anchor = np.array([index[ANCHOR_BONES[PART_NAMES[p]]] for p in sub_part[empty]])
        dense[np.flatnonzero(empty), anchor] = 1.0
    fixed = top_k(dense, idx.shape[1])
    out_idx, out_w = idx.copy(), w.copy()
    out_idx[bad], out_w[bad] = fixed.indices, fixed.weights
    return Skin(indices=out_idx.astype(np.int32), weights=out_w.astype(np.float32))


def part_skinned(mesh: SkinnedMesh, labels: np.ndarray, part_labels, bone_names) -> SkinnedMesh:
    """`mesh` of a part (labels `part_labels`) with its skin limited by the label map
    `labels` (H, W), read only where it shows that part's labels (elsewhere, at the
    nearest pixel that does)."""
    own = np.where(np.isin(labels, np.asarray(part_labels)), labels, -1)
    r, c = mesh.pixel_cells(labels.shape)
    parts = vertex_labels(r, c, own)
    return replace(mesh, skin=restrict_skin(mesh.skin, parts, tuple(bone_names)))
