"""Patch-based filling of image regions (OpenCV contrib's frequency-selective reconstruction).

`fill_region` fills the `hole` pixels of an image from the `known` pixels only: everything
else in the working crop is first replaced by its nearest known pixel, so the reconstruction
never draws on colours from outside the allowed source (the photo's background, another body
part, the face when filling the back of the head). FSR (`cv2.xphoto.INPAINT_FSR_FAST`)
extrapolates texture (stripes, folds, hair) block by block; it is not a blur. Its cost grows
with the hole's pixel count, so a crop is processed at most at `max_side` pixels and the
result is upsampled into the hole.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi


def nearest_extend(image: np.ndarray, known: np.ndarray) -> np.ndarray:
    """`image` with every pixel outside `known` set to the colour of its nearest known pixel."""
    if known.all() or not known.any():
        return image.copy()
    _, (ri, ci) = ndi.distance_transform_edt(~known, return_indices=True)
    return image[ri, ci]


def fill_region(
    image: np.ndarray,
    hole: np.ndarray,
    known: np.ndarray | None = None,
    max_side: int = 512,
    margin: int = 8,
    ring: int = 6,
) -> np.ndarray:
    """RGB uint8 `image` with `hole` (bool) filled by FSR from `known` pixels (default ~hole).

    Pixels outside `hole` are returned unchanged. Deep holes are filled from the outside in,
    `ring` pixels at a time (FSR reconstructs a block from the known pixels around it; a
    block far from any known pixel would otherwise come out flat grey).
    """
    hole = np.asarray(hole, bool)
    known = ~hole if known is None else (np.asarray(known, bool) & ~hole)
    if not hole.any():
        return image.copy()
    out = image.copy()
    if not known.any():
        return out
    rows = np.flatnonzero(hole.any(1))
    cols = np.flatnonzero(hole.any(0))
    krows = np.flatnonzero(known.any(1))
    kcols = np.flatnonzero(known.any(0))
    h, w = hole.shape
    r0 = max(0, min(rows[0], krows[0]) - margin)
    r1 = min(h, max(rows[-1], krows[-1]) + 1 + margin)
    c0 = max(0, min(cols[0], kcols[0]) - margin)
    c1 = min(w, max(cols[-1], kcols[-1]) + 1 + margin)
    crop = image[r0:r1, c0:c1]
    khole = hole[r0:r1, c0:c1]
    kknown = known[r0:r1, c0:c1]
    src = nearest_extend(crop, kknown)
    ch, cw = khole.shape
    f = min(1.0, max_side / max(ch, cw))
    if f < 1.0:
        size = (max(8, round(cw * f)), max(8, round(ch * f)))
        small = cv2.resize(src, size, interpolation=cv2.INTER_AREA)
        small_hole = cv2.resize(khole.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0
    else:
        small, small_hole = src, khole
    dst = _onion_fsr(small, small_hole, ring)
    if f < 1.0:
        dst = cv2.resize(dst, (cw, ch), interpolation=cv2.INTER_CUBIC)
    region = out[r0:r1, c0:c1]
    region[khole] = within_source_chroma(dst[khole], crop[kknown])
    return out


def within_source_chroma(filled: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 RGB `filled` colours with their chroma (YCrCb's Cr and Cb) kept within
    the range of the `source` (M, 3) colours they were filled from.

    FSR reconstructs each channel on its own; where the channels overshoot differently it
    invents colours the source does not hold (a pink smear on a grey pencil drawing's head).
    Colours already within the range are returned unchanged, to the byte.
    """
    if not len(filled) or not len(source):
        return filled
    ycc = cv2.cvtColor(np.ascontiguousarray(filled[None]), cv2.COLOR_RGB2YCrCb)[0]
    src = cv2.cvtColor(np.ascontiguousarray(source[None]), cv2.COLOR_RGB2YCrCb)[0]
    lo, hi = src[:, 1:].min(0), src[:, 1:].max(0)
    off = ((ycc[:, 1:] < lo) | (ycc[:, 1:] > hi)).any(1)
    if not off.any():
        return filled
    ycc[off, 1:] = np.clip(ycc[off, 1:], lo, hi)
    out = filled.copy()
    out[off] = cv2.cvtColor(np.ascontiguousarray(ycc[off][None]), cv2.COLOR_YCrCb2RGB)[0]
    return out


def _onion_fsr(image: np.ndarray, hole: np.ndarray, ring: int) -> np.ndarray:
    """FSR-fill `hole` in rings of `ring` pixels from its border inwards."""
    img = image.copy()
    todo = hole.copy()
    while todo.any():
        depth = ndi.distance_transform_edt(todo)
        now = todo & (depth <= ring)
        rest = todo & ~now
        # The deeper rest of the hole is provisionally its nearest known colour (valid), so
        # this round only reconstructs the ring.
        src = nearest_extend(img, ~todo) if rest.any() else img
        valid = np.where(now, 0, 255).astype(np.uint8)
        dst = np.zeros_like(src)
        cv2.xphoto.inpaint(np.ascontiguousarray(src), valid, dst, cv2.xphoto.INPAINT_FSR_FAST)
        img[now] = dst[now]
        todo = rest
    return img
