"""The body-label map of a figure whose limbs are strokes (a stick figure): each pixel to its
nearest drawn bone.

The label map from the fitted template (`occlusion.labels.initial_labels`) does not fit a
stick figure: the template's head label covers the arm roots around the neck and the gap
between the head and the raised upper arms, so the upper arms are built into the head's
part mesh and stretch from it as a web. Here every pixel of the person takes the part of
the nearest bone drawn between its keypoints (`BONES`), or the head's when it lies in the
head: the disk through the top of the drawn head and its left and right ends on the nose's
row (`head_disk`), widened by `HEAD_SLACK`. The map is handed to the occlusion stage as a
user label map would be, so the arms are built as their own parts, each from its shoulder
to its hand.

The head is its disk only, fitted to the head's outline: a nose-centred disk through the
head's top (a drawn face sits below the head's centre) reached some 10 px below the drawn
head, and a head winning every pixel nearer it than any bone took the neck stroke's top
and the mask between the head and the arm roots, which no bone reaches. Built into the
head's part, those pixels hung under the head as flaps when the arms moved
(`tools/BENCHMARKS.md`, "Stick figure neck flaps"); now they are the neck's and the arms'.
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
#: Pixels of the head beyond its fitted disk (whole pixels: the disk is fitted on whole-pixel
#: runs, so the drawn outline leaves it by up to one pixel).
HEAD_SLACK = 1.0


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
        centre, radius = head_disk(mask, nose[:2])
        inside = np.linalg.norm(xy - centre, axis=1) <= radius + HEAD_SLACK
        dist.append(np.where(inside, -1.0, np.inf))  # the head's pixels are its own
        part.append(PART_INDEX["head"])
    out = np.full(mask.shape, -1, np.int16)
    out[rows, cols] = np.asarray(part, np.int16)[np.argmin(np.stack(dist, axis=1), axis=1)]
    return out


def head_disk(mask: np.ndarray, nose: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (2,), radius) of the circle through the drawn head's top, straight above the
    `nose`, and its left and right ends on the nose's row (the `mask`'s runs from it)."""
    length = max(mask.shape)
    up, left, right = (
        inside_run(mask, nose, np.array(d), length) for d in ((0.0, -1.0), (-1.0, 0.0), (1.0, 0.0))
    )
    half = (left + right) / 2.0
    cx = nose[0] + (right - left) / 2.0
    # the centre (cx, cy) is as far from the top (nose x, nose y - up) as from the row's ends
    # (cx -+ half, nose y): solved for cy
    cy = nose[1] + (half**2 - up**2 - (nose[0] - cx) ** 2) / (2.0 * up)
    return np.array([cx, cy]), float(np.hypot(half, nose[1] - cy))
