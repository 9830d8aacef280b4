"""OpenCV's bilinear warps recomputed in numpy, pixel for pixel as OpenCV's reference code.

MediaPipe crops the model inputs with `cv::warpPerspective` and puts the landmark model's
mask back with `cv::warpAffine`, both from the OpenCV built into its wheel. The SIMD paths of
the OpenCV wheel installed here round a few per cent of pixels one grey level differently,
and the pose models are sensitive to one grey level (up to 3 px on a landmark), so these
warps follow the reference (scalar) code instead: source positions in 1/32 px from the same
block-wise sums, integer bilinear weights in 1/32768ths for uint8, float weights for float.
"""

from __future__ import annotations

import functools

import numpy as np

INTER_BITS = 5  # positions in 1/32 px
TAB = 1 << INTER_BITS
COEF_BITS = 15  # uint8 weights in 1/32768ths
AFFINE_BITS = 10  # warpAffine's fixed-point position step, 1/1024 px
BLOCK = 32  # OpenCV maps the output in blocks of at most BLOCK * BLOCK pixels


@functools.cache
def _weights() -> np.ndarray:
    """(1024, 4) float32 weights of the neighbours (y, x), (y, x+1), (y+1, x), (y+1, x+1)."""
    f = np.arange(TAB, dtype=np.float32) / np.float32(TAB)
    fy, fx = np.meshgrid(f, f, indexing="ij")
    w = np.stack([(1 - fy) * (1 - fx), (1 - fy) * fx, fy * (1 - fx), fy * fx], -1)
    return w.reshape(-1, 4)


@functools.cache
def _int_weights() -> np.ndarray:
    """The weights rounded to 1/32768ths (each row sums to 2**15 exactly for bilinear)."""
    return np.rint(_weights() * np.float32(1 << COEF_BITS)).astype(np.int64)


def _block_width(size: tuple[int, int]) -> int:
    w, h = size
    rows = min(BLOCK // 2, h)
    return min(BLOCK * BLOCK // rows, w)


def _gather(image: np.ndarray, fx: np.ndarray, fy: np.ndarray, replicate: bool):
    """The four neighbours of each 1/32-px position and the weight-table row for each."""
    x0, y0 = fx >> INTER_BITS, fy >> INTER_BITS
    rows = (fy & (TAB - 1)) * TAB + (fx & (TAB - 1))
    ih, iw = image.shape[:2]
    taps = []
    for dy, dx in ((0, 0), (0, 1), (1, 0), (1, 1)):
        yy, xx = y0 + dy, x0 + dx
        tap = image[np.clip(yy, 0, ih - 1), np.clip(xx, 0, iw - 1)]
        if not replicate:
            outside = (yy < 0) | (yy >= ih) | (xx < 0) | (xx >= iw)
            tap = np.where(outside.reshape(outside.shape + (1,) * (tap.ndim - 2)), 0, tap)
        taps.append(tap)
    return taps, rows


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
    taps, rows = _gather(image, fx, fy, replicate)
    weights = _int_weights()[rows]
    acc = sum(weights[..., k, None] * taps[k].astype(np.int64) for k in range(4))
    return ((acc + (1 << (COEF_BITS - 1))) >> COEF_BITS).clip(0, 255).astype(np.uint8)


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
    taps, rows = _gather(image, fx, fy, replicate=False)
    weights = _weights()[rows]
    near = taps[0] * weights[..., 0] + taps[1] * weights[..., 1]
    far = taps[2] * weights[..., 2] + taps[3] * weights[..., 3]
    return (near + far).astype(np.float32)
