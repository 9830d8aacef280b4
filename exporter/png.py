"""PNG encoding shared by every writer: deterministic bytes, encoded once per image.

A build writes the same atlas into the .usda folder, the .usdz and the .glb; encoding a
large texture is slow and hashing it is cheap, so the last few encodings are kept, keyed by
the image's content (timings in tools/BENCHMARKS.md).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import cv2
import numpy as np

_CACHE: OrderedDict[bytes, bytes] = OrderedDict()
_CACHE_SIZE = 4
#: zlib level: 4 trades slightly larger files for faster encoding than 6 (tools/BENCHMARKS.md).
PNG_LEVEL = 4


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a bool, grey, RGB or RGBA uint8 image (row 0 = top)."""
    img = np.asarray(image)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if (
        img.dtype != np.uint8
        or img.ndim not in (2, 3)
        or (img.ndim == 3 and img.shape[2] not in (1, 3, 4))
    ):
        raise ValueError(
            f"an image must be (H, W[, 1|3|4]) uint8 or bool, got {img.dtype} {img.shape}"
        )
    img = np.ascontiguousarray(img)
    key = hashlib.blake2b(img.data, digest_size=16, person=str(img.shape).encode()[:16]).digest()
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if img.shape[2] == 3 else cv2.COLOR_RGBA2BGRA)
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    data = buf.tobytes()
    _CACHE[key] = data
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return data
