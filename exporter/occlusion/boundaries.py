"""Occlusion boundaries and the occlusion mask O (Photo Wake-Up §4.2).

Two neighbouring pixels with different labels lie on an occlusion boundary when their
template surface points are not neighbours on the body surface: along an arm region's
boundary, pixel pairs whose surface points are farther apart on the posed template than the
threshold (`exporter.occlusion.pairs`) are occlusion pixels; dilating them gives O.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from exporter.body.parts import PART_NAMES
from exporter.maps.views import View
from exporter.occlusion.pairs import PairDistances, label_pair_distances
from exporter.warp import PartWarp

#: Surface distance (m) beyond which two image neighbours are not surface neighbours.
GEODESIC_THRESHOLD = 0.12


@dataclass(frozen=True)
class OcclusionBoundary:
    """Occlusion pixels and the mask O, with the per-label warps they came from."""

    pixels: np.ndarray  # (H, W) bool, pixels of flagged pairs
    mask: np.ndarray  # (H, W) bool, O = pixels dilated, inside S
    vertex: np.ndarray  # (H, W) int64 template vertex at f_L(x)(x), -1 outside S
    warps: list[tuple[int, PartWarp]]  # (label, f_ℓ of one piece), front view


def occlusion_boundary(
    view: View,
    mask: np.ndarray,
    labels: np.ndarray,
    vertex_labels: np.ndarray,
    arm_labels: tuple[int, ...],
    *,
    threshold: float = GEODESIC_THRESHOLD,
    radius: int | None = None,
    distances: PairDistances | None = None,
    extra: np.ndarray | None = None,
) -> OcclusionBoundary:
    """Occlusion pixels along the arm regions of `labels` (L_init) and the dilated mask O.

    `radius` (pixels) of the dilation defaults to 2 % of the person's height in the image.
    `distances`: the label-pair distances already measured (`label_pair_distances`, with
    every arm pair and a limit of at least `threshold`); measured here when None. `extra`
    (H, W) bool: pixels that are occlusion pixels anyway (an arm's contacts with the body).
    """
    mask = np.asarray(mask, bool)
    if distances is None:
        arms = set(arm_labels)
        pairs = frozenset(
            (a, b)
            for a in range(len(PART_NAMES))
            for b in range(a + 1, len(PART_NAMES))
            if a in arms or b in arms
        )
        distances = label_pair_distances(
            view, mask, labels, vertex_labels, pairs=pairs, limit=threshold
        )
    far = distances.involving(arm_labels) & (distances.distance > threshold)
    pixels = distances.pixels(far)
    if extra is not None:
        pixels |= extra
    if radius is None:
        height = np.flatnonzero(mask.any(axis=1))
        radius = max(2, round(0.02 * (height[-1] - height[0] + 1)))
    # OpenCV's dilation: the same set as scipy's binary_dilation, faster (tools/BENCHMARKS.md)
    disk = _disk(radius).astype(np.uint8)
    o = cv2.dilate(pixels.astype(np.uint8), disk).astype(bool) & mask
    return OcclusionBoundary(pixels=pixels, mask=o, vertex=distances.vertex, warps=distances.warps)


def _disk(r: int) -> np.ndarray:
    y, x = np.mgrid[-r : r + 1, -r : r + 1]
    return x * x + y * y <= r * r
