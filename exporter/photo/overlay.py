"""Pictures for checking an analysis by eye: mask outline and skeleton over the photo."""

from __future__ import annotations

import cv2
import numpy as np

from exporter.photo import keypoints as kpt

_LEFT, _RIGHT, _MID = (60, 140, 255), (255, 80, 60), (255, 210, 0)  # RGB


def _colour(a: str, b: str) -> tuple[int, int, int]:
    if a.startswith("left") or b.startswith("left"):
        return _LEFT
    if a.startswith("right") or b.startswith("right"):
        return _RIGHT
    return _MID


def draw_overlay(
    image: np.ndarray, mask: np.ndarray, keypoints: np.ndarray, min_conf: float = 0.05
) -> np.ndarray:
    """RGB uint8: the photo, background dimmed, mask outline green, bones and joints drawn.

    Left limbs are blue, right limbs red, the midline yellow; joints below 0.5 confidence are
    drawn hollow.
    """
    h, w = mask.shape
    scale = max(h, w) / 800.0
    thick = max(1, round(2 * scale))
    out = image.copy()
    out[~mask] = (out[~mask].astype(np.uint16) * 3 // 5).astype(np.uint8)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, (0, 255, 0), thick, cv2.LINE_AA)

    def pt(i: int) -> tuple[int, int]:
        return round(float(keypoints[i, 0])), round(float(keypoints[i, 1]))

    for a, b in kpt.SKELETON_EDGES:
        ia, ib = kpt.INDEX[a], kpt.INDEX[b]
        if keypoints[ia, 2] > min_conf and keypoints[ib, 2] > min_conf:
            cv2.line(out, pt(ia), pt(ib), _colour(a, b), thick, cv2.LINE_AA)
    radius = max(2, round(4 * scale))
    for i, name in enumerate(kpt.KEYPOINT_NAMES):
        if keypoints[i, 2] > min_conf:
            fill = -1 if keypoints[i, 2] >= 0.5 else max(1, thick // 2)
            cv2.circle(out, pt(i), radius, _colour(name, name), fill, cv2.LINE_AA)
            cv2.circle(out, pt(i), radius, (0, 0, 0), 1, cv2.LINE_AA)
    return out
