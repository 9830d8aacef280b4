"""Bilinear sampling of images at scattered points, shared by the rooms that read maps."""

from __future__ import annotations

import cv2
import numpy as np


def sample_bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of `image` (H, W[, C]) at continuous pixel coordinates `xy` (N, 2)
    (x right, y down, origin at the top-left pixel's corner), edges replicated.

    Returns (N[, C]) in the image's dtype. The points are laid out in rows of 1024 since
    OpenCV's remap takes maps under 32767 pixels a side.
    """
    n = len(xy)
    cols = 1024
    rows = max(1, -(-n // cols))
    maps = np.zeros((rows * cols, 2), np.float32)
    maps[:n] = np.asarray(xy, np.float64) - 0.5
    maps = maps.reshape(rows, cols, 2)
    out = cv2.remap(
        np.ascontiguousarray(image), maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return out.reshape((rows * cols, *image.shape[2:]))[:n]
