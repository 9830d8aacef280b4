"""OpenCV's bilinear warps with source positions computed as OpenCV's reference code does.

MediaPipe crops the model inputs with `cv::warpPerspective` and puts the landmark model's
mask back with `cv::warpAffine`, both from the OpenCV built into its wheel. The SIMD paths of
the OpenCV wheel installed here compute the source positions (in 1/32 px) in float and round
a few per cent of them differently; the pose models are sensitive to one grey level (up to
3 px on a landmark). So the positions are computed here as the reference (scalar) code does,
in double and block by block, and handed to `cv2.remap` as fixed-point maps; its integer
bilinear weights are the same in every OpenCV build.
"""

from __future__ import annotations

import cv2
import numpy as np

INTER_BITS = 5  # positions in 1/32 px
TAB = 1 << INTER_BITS
AFFINE_BITS = 10  # warpAffine's fixed-point position step, 1/1024 px
BLOCK = 32  # OpenCV maps the output in blocks of at most BLOCK * BLOCK pixels


def _block_width(size: tuple[int, int]) -> int:
    w, h = size
    rows = min(BLOCK // 2, h)
    return min(BLOCK * BLOCK // rows, w)


def _remap(image: np.ndarray, fx: np.ndarray, fy: np.ndarray, border: int) -> np.ndarray:
    """Bilinear samples at integer positions in 1/32 px, through OpenCV's fixed-point maps."""
    whole = np.stack([fx >> INTER_BITS, fy >> INTER_BITS], axis=-1).astype(np.int16)
    fraction = ((fy & (TAB - 1)) * TAB + (fx & (TAB - 1))).astype(np.uint16)
    return cv2.remap(image, whole, fraction, cv2.INTER_LINEAR, borderMode=border, borderValue=0)


def warp_perspective_u8(
    image: np.ndarray, to_source: np.ndarray, size: tuple[int, int], replicate: bool
) -> np.ndarray:
    """`cv::warpPerspective(..., INTER_LINEAR | WARP_INVERSE_MAP)` of an (H, W, C) uint8 image.

    `to_source` (3x3) maps output pixels to source pixels; outside the source the border is
    zero, or the nearest edge pixel when `replicate`.
    """
    w, h = size
    m = np.asarray(to_source, np.float64).ravel()
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    start = xs - xs % _block_width(size)
    x1 = xs - start
    x0 = m[0] * start + m[1] * ys + m[2]
    y0 = m[3] * start + m[4] * ys + m[5]
    w0 = m[6] * start + m[7] * ys + m[8]
    den = w0 + m[6] * x1
    den = np.where(den != 0, TAB / np.where(den != 0, den, 1.0), 0.0)
    fx = np.rint((x0 + m[0] * x1) * den).astype(np.int64)
    fy = np.rint((y0 + m[3] * x1) * den).astype(np.int64)
    return _remap(image, fx, fy, cv2.BORDER_REPLICATE if replicate else cv2.BORDER_CONSTANT)


def warp_affine_f32(image: np.ndarray, to_source: np.ndarray, size: tuple[int, int]):
    """`cv::warpAffine(..., INTER_LINEAR | WARP_INVERSE_MAP)` of an (H, W) float32 image.

    `to_source` (2x3) maps output pixels to source pixels; the border is zero.
    """
    w, h = size
    m = np.asarray(to_source, np.float64).ravel()
    scale = 1 << AFFINE_BITS
    half = scale // TAB // 2
    xs, ys = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    dx, dy = np.rint(m[0] * xs * scale), np.rint(m[3] * xs * scale)
    row_x = np.rint((m[1] * ys + m[2]) * scale) + half
    row_y = np.rint((m[4] * ys + m[5]) * scale) + half
    shift = AFFINE_BITS - INTER_BITS
    fx = (row_x[:, None] + dx[None, :]).astype(np.int64) >> shift
    fy = (row_y[:, None] + dy[None, :]).astype(np.int64) >> shift
    return _remap(image, fx, fy, cv2.BORDER_CONSTANT)
