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
    hole = grown(mask, r)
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


def grown(mask: np.ndarray, r: int) -> np.ndarray:
    """uint8 0/1: bool `mask` dilated by OpenCV's (2r+1)-square ellipse, exactly as
    `cv2.dilate` with that kernel gives it, only faster on a big photo.

    The ellipse is the union over its row half-widths a of rectangles R_a (2a+1 wide, as tall
    as the rows at least that wide: 2b_a+1, b shrinking as a grows). Dilating by it is
    U = union of V_b_a(H_a), H_a the mask grown a pixels sideways, V_b b pixels up and down;
    since V_b_a is V_(b_a - b_a') after V_b_a' (a' the next width), U is one pass over the
    widths: grow sideways, take the union, grow vertically by the difference. OpenCV does
    each step as a 1-D line dilation; only the mask's box grown by r is worked on.
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    h, w = mask.shape
    out = np.zeros((h, w), np.uint8)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return out
    r0, r1 = max(rows[0] - r, 0), min(rows[-1] + r + 1, h)
    c0, c1 = max(cols[0] - r, 0), min(cols[-1] + r + 1, w)
    half = kernel.sum(axis=1).astype(np.int64) // 2  # the rows are centred runs
    dy = np.abs(np.arange(2 * r + 1) - r)
    widths = np.unique(half)
    tall = [int(dy[half >= a].max()) for a in widths] + [0]
    sideways = mask[r0:r1, c0:c1].astype(np.uint8)
    union, prev = None, 0
    for i, a in enumerate(widths):
        if a > prev:
            sideways = cv2.dilate(sideways, np.ones((1, 2 * (a - prev) + 1), np.uint8))
            prev = a
        union = sideways if union is None else cv2.max(union, sideways)
        d = tall[i] - tall[i + 1]
        if d:
            union = cv2.dilate(union, np.ones((2 * d + 1, 1), np.uint8))
    out[r0:r1, c0:c1] = union
    return out
