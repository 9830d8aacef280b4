"""Debug pictures of a warp for `--debug-dir` and the preview sheet (RGB uint8)."""

from __future__ import annotations

import cv2
import numpy as np

from exporter.warp.part import PartWarp


def grid_image(warp: PartWarp, spacing: int = 12) -> np.ndarray:
    """The person part in grey with template-space grid lines pulled back through f(x).

    Straight lines in the template image appear bent the way the warp bends them; hole
    pixels are tinted red.
    """
    h, w = warp.mask.shape
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    fx = np.nan_to_num(warp.f[..., 0])
    fy = np.nan_to_num(warp.f[..., 1])
    line = ((fx % spacing) < 1.2) | ((fy % spacing) < 1.2)
    img[warp.mask] = (205, 205, 205)
    img[warp.mask & warp.holes] = (240, 170, 170)
    img[warp.mask & line] = (0, 0, 0)
    return img


def correspondence_image(warp: PartWarp, every: int = 3) -> np.ndarray:
    """Person part (blue) over the template part (green) with φ's pairs drawn as red segments."""
    h, w = warp.mask.shape
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    img[warp.mask] = (215, 215, 255)
    img[warp.template_mask] = (200, 245, 200)
    img[warp.mask & warp.template_mask] = (185, 225, 235)
    p, q = warp.correspondences
    for i in range(0, len(p), max(1, every)):
        a = tuple(int(v) for v in np.round(p[i]))
        b = tuple(int(v) for v in np.round(q[i]))
        cv2.line(img, a, b, (220, 0, 0), 1, cv2.LINE_AA)
    return img
