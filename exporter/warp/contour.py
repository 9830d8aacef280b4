"""Ordered outer boundary polygons of binary masks, resampled by arc length.

Points are pixel centres (x, y) = (column + 0.5, row + 0.5) in the image convention of
DESIGN.md. Every polygon is returned with the same orientation: positive shoelace area in
(x, y-down) coordinates, i.e. clockwise as seen on screen, so two outlines can be matched
index-monotonically.
"""

from __future__ import annotations

import cv2
import numpy as np


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a closed polygon (N, 2); positive = the orientation used here."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def outer_boundary(mask: np.ndarray) -> np.ndarray:
    """(N, 2) float64 outer boundary of the largest connected region of `mask`.

    Traced through the centres of the region's boundary pixels (cv2.findContours, 8-connected,
    no approximation). Raises ValueError for an empty mask.
    """
    m = np.ascontiguousarray(np.asarray(mask, dtype=bool), dtype=np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("mask is empty: no boundary to trace")
    best = max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    poly = best[:, 0, :].astype(np.float64) + 0.5
    if signed_area(poly) < 0:
        poly = poly[::-1]
        poly = np.roll(poly, 1, axis=0)  # keep the traced first point first
    return poly


def perimeter(poly: np.ndarray) -> float:
    """Length of the closed polygon."""
    return float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum())


def resample(poly: np.ndarray, count: int) -> np.ndarray:
    """`count` points equally spaced by arc length along the closed polygon, from poly[0]."""
    poly = np.asarray(poly, dtype=np.float64)
    seg = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    if total <= 0 or count < 1:
        raise ValueError("cannot resample a degenerate polygon")
    closed = np.vstack([poly, poly[:1]])
    s = np.arange(count) * (total / count)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(poly) - 1)
    t = (s - cum[k]) / np.maximum(seg[k], 1e-12)
    return closed[k] + t[:, None] * (closed[k + 1] - closed[k])


def boundary_pixels(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of `mask` with a 4-neighbour outside it (or on the image border)."""
    m = np.asarray(mask, dtype=bool)
    pad = np.pad(m, 1, constant_values=False)
    interior = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    return m & ~interior
