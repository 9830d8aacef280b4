"""Silhouette terms of the fit: keep the template inside the person's mask, and centred in it.

Two one-sided chamfer distances on a working-resolution copy of the mask (so the cost does
not grow with the photo):

- *inside*: projected template vertices outside the mask pay their distance to it (a
  distance transform of the background, sampled bilinearly), under a robust loss so thin
  strokes of a drawing cannot squeeze a limb out of its keypoints;
- *centred*: points along the mask's outer contour pay their distance to the nearest
  projected template vertex, under a robust loss, so the template spreads to fill the mask
  but clothes, hair and held objects (wider than a body) cannot drag it far.

Distances are returned in per cent of the person's height in pixels, like the keypoint term.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

#: The working copy of the mask is scaled so the person is about this many pixels tall.
WORK_HEIGHT = 320
CONTOUR_POINTS = 160
VERTEX_SAMPLES = 1000


@dataclass(frozen=True)
class SilhouetteTarget:
    """The mask prepared for the fit (all coordinates in full-resolution pixels)."""

    scale: float  # working pixels per full-resolution pixel
    outside: np.ndarray  # (h, w) float32 distance (working px) to the mask; 0 inside
    inside: np.ndarray  # (h, w) float32 distance (working px) to the background; 0 outside
    contour: np.ndarray  # (M, 2) float64 points along the mask's outer contour
    person_px: float  # person height (full-resolution px) the distances are relative to


def silhouette_target(mask: np.ndarray, person_px: float) -> SilhouetteTarget | None:
    """Prepare `mask` (H, W) bool; None when it is empty."""
    if not mask.any():
        return None
    ys = np.flatnonzero(mask.any(1))
    height = max(float(ys[-1] - ys[0] + 1), 1.0)
    scale = min(1.0, WORK_HEIGHT / height)
    h, w = mask.shape
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = cv2.resize(mask.astype(np.uint8) * 255, size, interpolation=cv2.INTER_AREA) >= 128
    outside = cv2.distanceTransform((~small).astype(np.uint8), cv2.DIST_L2, 5)
    inside = cv2.distanceTransform(small.astype(np.uint8), cv2.DIST_L2, 5)
    contours, _ = cv2.findContours(small.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=cv2.contourArea)[:, 0].astype(np.float64) + 0.5
    # resample evenly by arc length
    seg = np.linalg.norm(np.diff(c, axis=0, append=c[:1]), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0.0, arc[-1], CONTOUR_POINTS, endpoint=False)
    closed = np.vstack([c, c[:1]])
    pts = np.stack([np.interp(at, arc, closed[:, 0]), np.interp(at, arc, closed[:, 1])], 1)
    return SilhouetteTarget(
        scale, outside.astype(np.float32), inside.astype(np.float32), pts / scale, float(person_px)
    )


def vertex_sample(vertex_count: int) -> np.ndarray:
    """Evenly spread vertex ids used for the silhouette terms."""
    return np.unique(np.linspace(0, vertex_count - 1, VERTEX_SAMPLES).round().astype(np.int64))


def outside_distance(target: SilhouetteTarget, xy: np.ndarray) -> np.ndarray:
    """(…, N) distance (% of person height) of image points (…, N, 2) outside the mask."""
    s = target.scale
    field = target.outside
    h, w = field.shape
    c = xy[..., 0] * s - 0.5  # field coordinates: pixel centres at integers
    r = xy[..., 1] * s - 0.5
    # bilinear with edge values continued (map_coordinates order 1, mode "nearest")
    c0, r0 = np.floor(c), np.floor(r)
    fc, fr = c - c0, r - r0
    c0 = c0.astype(np.int64)
    r0 = r0.astype(np.int64)
    ca, cb = np.clip(c0, 0, w - 1), np.clip(c0 + 1, 0, w - 1)
    ra, rb = np.clip(r0, 0, h - 1) * w, np.clip(r0 + 1, 0, h - 1) * w
    flat = field.reshape(-1)
    top = flat[ra + ca] * (1.0 - fc) + flat[ra + cb] * fc
    bottom = flat[rb + ca] * (1.0 - fc) + flat[rb + cb] * fc
    d = top * (1.0 - fr) + bottom * fr
    # beyond the image border the field is continued linearly by the distance to the border
    over = np.maximum(0.0, np.maximum(-c, c - (w - 1))) + np.maximum(
        0.0, np.maximum(-r, r - (h - 1))
    )
    return (d + over) / s / target.person_px * 100.0


#: Image points this far (working px) inside the mask have an inside term of exactly 0, and
#: keep it under the Jacobian's probe steps (which move points by well under a pixel).
INSIDE_MARGIN = 3.0


def near_boundary(target: SilhouetteTarget, xy: np.ndarray) -> np.ndarray:
    """(N,) whether image points (N, 2) are outside the mask or within `INSIDE_MARGIN` of its
    boundary (the others pay no inside term, nor do they under small moves)."""
    s = target.scale
    h, w = target.inside.shape
    c = np.clip(np.floor(xy[:, 0] * s).astype(np.int64), 0, w - 1)
    r = np.clip(np.floor(xy[:, 1] * s).astype(np.int64), 0, h - 1)
    inside = (xy[:, 0] * s >= 0) & (xy[:, 0] * s < w) & (xy[:, 1] * s >= 0) & (xy[:, 1] * s < h)
    return ~inside | (target.inside[r, c] < INSIDE_MARGIN)


def contour_distance(target: SilhouetteTarget, xy: np.ndarray) -> np.ndarray:
    """(1, M) distance (% of person height) of each contour point to the nearest image point
    of `xy` (N, 2)."""
    d, _ = cKDTree(xy).query(target.contour)
    return d[None] / target.person_px * 100.0


def nearest(target: SilhouetteTarget, xy: np.ndarray) -> np.ndarray:
    """(M,) index of the image point of `xy` (N, 2) nearest to each contour point."""
    return cKDTree(xy).query(target.contour)[1]


def matched_distance(target: SilhouetteTarget, xy: np.ndarray, match: np.ndarray) -> np.ndarray:
    """(…, M) distance (% of person height) of each contour point to its matched point of
    `xy` (…, N, 2)."""
    d = np.linalg.norm(xy[..., match, :] - target.contour, axis=-1)
    return d / target.person_px * 100.0
