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
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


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
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * width + 1, 2 * width + 1))
    ring = (cv2.dilate(hole.astype(np.uint8), kernel) > 0) & ~hole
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
