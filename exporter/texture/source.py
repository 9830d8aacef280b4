"""The photo the colour bake reads: the full resolution, at the density the atlas holds.

A photo larger than the build's working copy (`exporter.photo.image.WORK_SIZE`) has detail
the copy lost, and the atlas can show it up to about one photo pixel per texel. So the bake
reads the person's box of the full-resolution photo (the grid's footprint), downscaled once
with the area filter to the layout's texel density: bilinear reads of a finer image would
alias, and the rest of the photo is never read.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from exporter.surface.working import WorkingFrame
from exporter.texture.charts import PackedCharts
from exporter.texture.metrics import uv_areas

#: Full-resolution pixels kept around the grid's footprint (bilinear taps and the filter).
MARGIN_PX = 4


def texels_per_grid_px(packed: PackedCharts, size: int) -> float:
    """Atlas texels (at side `size`) per grid pixel along a side, over the whole layout:
    sqrt(UV area in texels² / grid area in pixels²)."""
    f = np.asarray(packed.faces, np.int64)
    g = np.asarray(packed.grid_xy, np.float64)
    d1, d2 = g[f[:, 1]] - g[f[:, 0]], g[f[:, 2]] - g[f[:, 0]]
    grid = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]).sum()
    return float(np.sqrt(np.abs(uv_areas(packed.uvs, f, size)).sum() / max(grid, 1e-12)))


def colour_source(
    full: np.ndarray, full_scale: float, frame: WorkingFrame, texels_per_px: float
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """(image, (x0, y0, scale)) for `bake.bake_colour`: grid = (image pixel - (x0, y0)) * scale.

    `full` is the full-resolution photo, `full_scale` the build image's pixels per full pixel,
    `frame` the grid (crop + scale of the build image), `texels_per_px` the atlas texels per
    grid pixel (`texels_per_grid_px`).
    """
    h, w = full.shape[:2]
    k = min(1.0, texels_per_px * frame.scale * full_scale)  # source pixels per full pixel
    # The grid's footprint in full-resolution pixels, widened by the margin.
    m = math.ceil(MARGIN_PX / k)
    x0, y0 = frame.x0 / full_scale, frame.y0 / full_scale
    x1 = x0 + frame.width / (frame.scale * full_scale)
    y1 = y0 + frame.height / (frame.scale * full_scale)
    c0, r0 = max(0, math.floor(x0) - m), max(0, math.floor(y0) - m)
    c1, r1 = min(w, math.ceil(x1) + m), min(h, math.ceil(y1) + m)
    crop = full[r0:r1, c0:c1]
    image = crop if k == 1.0 else cv2.resize(crop, None, fx=k, fy=k, interpolation=cv2.INTER_AREA)
    return image, ((x0 - c0) * k, (y0 - r0) * k, frame.scale * full_scale / k)
