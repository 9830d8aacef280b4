"""The background plate: the photo with the person removed, for the animation's backdrop.

The person's pixels, grown so none of their edge colours stay (masks sit a pixel or two
inside the person's soft edge, and hair and loose clothes reach further), are filled with the
texture stage's patch-based method (`fill.fill_region`, frequency-selective reconstruction)
from the background pixels only. Diffusion inpainting (OpenCV's Telea) drew the edge colours
inwards and blurred the surroundings into the hole: the person's silhouette stayed visible as
a tinted, smooth ghost. `plate_metrics` measures that ghost.
"""

from __future__ import annotations

import cv2
import numpy as np

from exporter.texture.fill import fill_region

#: Growth of the person mask before filling, as a share of the person's height (at least
#: `MIN_GROW_PX` pixels): the soft edge and what the mask missed of hair and clothes.
GROW = 0.025
MIN_GROW_PX = 3
#: The fill runs on a copy at most this many pixels on a side (the hole is then upsampled),
#: `FILL_RING` pixels of the hole's depth per round: a person's hole is deep, and rounds of 16
#: px fill it 2-3x faster than the texture's 6 px with the same detail and edge ratios on
#: the shared photos.
FILL_MAX_SIDE = 512
FILL_RING = 16
#: Width of the background ring `plate_metrics` compares the fill with (share of the height).
RING = 0.04


def plate_hole(mask: np.ndarray, grow: float = GROW) -> np.ndarray:
    """(H, W) bool: the person `mask` grown by `grow` of the person's height."""
    rows = np.flatnonzero(mask.any(axis=1))
    r = max(MIN_GROW_PX, round(grow * (rows[-1] - rows[0] + 1)))
    return grown(mask, r) > 0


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


def background_plate(image: np.ndarray, mask: np.ndarray, grow: float = GROW) -> np.ndarray:
    """RGB uint8 `image` with the `mask`ed person filled in from the background only.

    Pixels outside the grown mask (`plate_hole`) are the original ones, bit for bit.
    """
    if not mask.any():
        return image.copy()
    return fill_region(image, plate_hole(mask, grow), max_side=FILL_MAX_SIDE, ring=FILL_RING)


def plate_metrics(plate: np.ndarray, mask: np.ndarray, grow: float = GROW) -> dict[str, float]:
    """How visible the person's ghost is on a plate filled over `plate_hole(mask, grow)`.

    Against the ring of background `RING` of the person's height wide around the hole:

    - ``colour_offset``: distance (RGB levels) between the mean colours of the fill and the
      ring, a tinted silhouette;
    - ``detail_ratio``: mean gradient magnitude inside the fill over the ring's, a blurred
      (below 1) or noisy (above 1) silhouette;
    - ``edge_ratio``: mean gradient magnitude on the hole's outline over the ring's, a seam
      drawn along the old silhouette.
    """
    if not mask.any():
        return {"colour_offset": 0.0, "detail_ratio": 1.0, "edge_ratio": 1.0}
    hole = plate_hole(mask, grow)
    rows = np.flatnonzero(mask.any(axis=1))
    width = max(2, round(RING * (rows[-1] - rows[0] + 1)))
    ring = (grown(hole, width) > 0) & ~hole
    img = plate.astype(np.float32)
    grey = cv2.cvtColor(plate, cv2.COLOR_RGB2GRAY).astype(np.float32)
    grad = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    outline = hole & ~(cv2.erode(hole.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)
    ring_grad = max(float(grad[ring].mean()), 1.0)  # a flat wall: one level of noise
    inner = hole & ~outline
    return {
        "colour_offset": round(float(np.linalg.norm(img[hole].mean(0) - img[ring].mean(0))), 3),
        "detail_ratio": round(float(grad[inner].mean()) / ring_grad, 4),
        "edge_ratio": round(float(grad[outline].mean()) / ring_grad, 4),
    }
