"""The body-label map of a figure whose limbs are strokes (a stick figure): each pixel to its
nearest drawn bone.

The label map from the fitted template (`occlusion.labels.initial_labels`) does not fit a
stick figure: the template's head label covers the arm roots around the neck and the gap
between the head and the raised upper arms, so the upper arms are built into the head's
part mesh and stretch from it as a web. Here every pixel of the person takes the part of
the nearest bone drawn between its keypoints (`BONES`), or the head's when it is nearer
the head: a disk about the nose reaching up to the top of the drawn head. The map is
handed to the occlusion stage as a user label map would be, so the arms are built as their
own parts, each from its shoulder to its hand.
"""

from __future__ import annotations

import numpy as np

from exporter.body.parts import PART_INDEX
from exporter.geometry import segment_distance
from exporter.photo.keypoints import INDEX, inside_run

#: (from keypoint, to keypoint, part): the drawn bones; the neck -> shoulder and
#: mid-hip -> hip strokes are the torso's, as the template's clavicles and pelvis are.
BONES: tuple[tuple[str, str, str], ...] = (
    ("neck", "mid_hip", "torso"),
    *((f"{s}_shoulder", "neck", "torso") for s in ("left", "right")),
    *((f"{s}_hip", "mid_hip", "torso") for s in ("left", "right")),
    *(
        (f"{s}_{a}", f"{s}_{b}", f"arm_{s[0]}")
        for s in ("left", "right")
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"))
    ),
    *(
        (f"{s}_{a}", f"{s}_{b}", f"leg_{s[0]}")
        for s in ("left", "right")
        for a, b in (("hip", "knee"), ("knee", "ankle"))
    ),
)


def stroke_labels(mask: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
    """(H, W) int16 part index of each pixel of `mask` (-1 outside) from the `keypoints`
    (K, 3) on the same grid; bones with an undetected end are left out."""
    mask = np.asarray(mask, bool)
    rows, cols = np.nonzero(mask)
    xy = np.column_stack([cols, rows]).astype(np.float64)
    kp = np.asarray(keypoints, np.float64)
    bones = [(a, b, n) for a, b, n in BONES if kp[INDEX[a], 2] > 0 and kp[INDEX[b], 2] > 0]
    ends = kp[[[INDEX[a], INDEX[b]] for a, b, _ in bones], :2].reshape(-1, 2, 2)
    dist = list(segment_distance(xy[:, None], ends[:, 0], ends[:, 1]).T)
    part = [PART_INDEX[name] for _, _, name in bones]
    nose = kp[INDEX["nose"]]
    if nose[2] > 0:
        radius = inside_run(mask, nose[:2], np.array([0.0, -1.0]), mask.shape[0])
        dist.append(np.maximum(np.linalg.norm(xy - nose[:2], axis=1) - radius, 0.0))
        part.append(PART_INDEX["head"])
    out = np.full(mask.shape, -1, np.int16)
    out[rows, cols] = np.asarray(part, np.int16)[np.argmin(np.stack(dist, axis=1), axis=1)]
    return out
