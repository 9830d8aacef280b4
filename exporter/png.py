"""PNG encoding shared by every writer: deterministic bytes, encoded once per image.

A build writes the same atlas into the .usda folder, the .usdz and the .glb; encoding a
large texture is slow and hashing it is cheap, so the last few encodings are kept, keyed by
the image's content (timings in tools/BENCHMARKS.md). Threads share them: an image one
thread is encoding is waited for, not encoded twice (so a writer can have its textures
encoded ahead, in parallel, by `encode_ahead` or `encode_soon`).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

_CACHE: OrderedDict[bytes, bytes] = OrderedDict()
_CACHE_SIZE = 4
#: Images being encoded by some thread right now: a second caller waits for those bytes.
_ENCODING: dict[bytes, threading.Event] = {}
_LOCK = threading.Lock()
#: Encodes started by `encode_soon`: one thread, beside the caller's own (single-threaded)
#: work on a 2-core machine.
_SOON = ThreadPoolExecutor(1, thread_name_prefix="png")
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
    while True:
        with _LOCK:
            if key in _CACHE:
                _CACHE.move_to_end(key)
                return _CACHE[key]
            busy = _ENCODING.get(key)
            if busy is None:
                _ENCODING[key] = threading.Event()
                break
        busy.wait()  # another thread is encoding this image: take its bytes
    try:
        data = _encode(img)
        with _LOCK:
            _CACHE[key] = data
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
    finally:
        with _LOCK:
            _ENCODING.pop(key).set()
    return data


def _encode(img: np.ndarray) -> bytes:
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if img.shape[2] == 3 else cv2.COLOR_RGBA2BGRA)
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def encode_ahead(pool, images) -> None:
    """Start encoding `images` on the executor `pool` (OpenCV encodes without the GIL); a
    later `encode_png` of one of them takes the bytes, waiting if it is still being encoded."""
    for image in images:
        if image is not None:
            pool.submit(encode_png, image)


def encode_soon(images) -> None:
    """Start encoding `images` now in a background thread of this module, for a writer later
    in the process: `build` hands over its textures as soon as they exist, so they are
    encoded beside the stages after the texture rather than while the assets are written."""
    encode_ahead(_SOON, images)
