"""The background plate: the photo with the person removed, for the animation's backdrop."""

from __future__ import annotations

import cv2
import numpy as np

INPAINT_MAX_SIDE = 512  # inpainting runs at most at this size; the hole is then upsampled


def background_plate(image: np.ndarray, mask: np.ndarray, grow: float = 0.015) -> np.ndarray:
    """RGB uint8 `image` with the `mask`ed person filled in from the surroundings.

    The mask is grown by `grow` of the person's height (so no halo of the person's edge
    pixels remains) and filled with OpenCV's Telea inpainting. Large holes are inpainted on a
    downscaled copy and only the hole is replaced at full resolution; pixels outside the
    grown mask are the original ones, bit for bit.
    """
    if not mask.any():
        return image.copy()
    h, w = mask.shape
    rows = np.flatnonzero(mask.any(axis=1))
    r = max(2, round(grow * (rows[-1] - rows[0] + 1)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    hole = cv2.dilate(mask.astype(np.uint8), kernel)
    factor = min(1.0, INPAINT_MAX_SIDE / max(h, w))
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if factor < 1.0:
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        small = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
        small_hole = (cv2.resize(hole, size, interpolation=cv2.INTER_LINEAR) > 0).astype(np.uint8)
        small_hole = cv2.dilate(small_hole, np.ones((3, 3), np.uint8))
        filled = cv2.inpaint(small, small_hole, 5, cv2.INPAINT_TELEA)
        filled = cv2.resize(filled, (w, h), interpolation=cv2.INTER_CUBIC)
    else:
        filled = cv2.inpaint(bgr, hole, 5, cv2.INPAINT_TELEA)
    out = bgr.copy()
    out[hole > 0] = filled[hole > 0]
    return cv2.cvtColor(out, cv2.COLOR_BGR2RGB)
