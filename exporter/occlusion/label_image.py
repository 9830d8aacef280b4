"""`labels.png`: a body label map (Photo Wake-Up §4.2's L) as an ordinary RGB image.

Each pixel's colour names one part of `exporter.body.parts.PART_NAMES`; black is "no label"
(outside the person). The palette is fixed and documented here so people can paint the file in
any image editor and the occlusion / texture stages can read it back:

    torso  (230, 159,   0)   head   ( 86, 180, 233)   arm_l  (  0, 158, 115)
    arm_r  (240, 228,  66)   leg_l  (  0, 114, 178)   leg_r  (213,  94,   0)
    none   (  0,   0,   0)

(the Okabe-Ito colours, told apart by colour-blind readers too). Reading snaps each pixel to
the nearest palette colour, so mild resampling or JPEG noise survives, but a pixel far from
every colour is an InputError.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from exporter.body.parts import PART_NAMES
from exporter.errors import InputError

PALETTE: dict[str, tuple[int, int, int]] = {
    "torso": (230, 159, 0),
    "head": (86, 180, 233),
    "arm_l": (0, 158, 115),
    "arm_r": (240, 228, 66),
    "leg_l": (0, 114, 178),
    "leg_r": (213, 94, 0),
}
NONE_COLOUR = (0, 0, 0)
#: (len(PART_NAMES) + 1, 3) uint8: row i is part i, the last row is "no label" (index -1)
COLOURS = np.array([PALETTE[n] for n in PART_NAMES] + [NONE_COLOUR], dtype=np.uint8)
SNAP_DISTANCE = 60.0  # RGB distance beyond which a pixel matches no palette colour


def labels_to_rgb(labels: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 palette picture of an (H, W) int label map (-1 = none)."""
    return COLOURS[np.asarray(labels, dtype=np.int64)]  # index -1 picks the last row


def rgb_to_labels(rgb: np.ndarray, what: str = "label image") -> np.ndarray:
    """(H, W) int16 labels of a palette picture, snapping to the nearest palette colour."""
    flat = np.asarray(rgb, dtype=np.float32).reshape(-1, 3)
    d = np.linalg.norm(flat[:, None, :] - COLOURS[None].astype(np.float32), axis=2)
    best = np.argmin(d, axis=1)
    far = d[np.arange(len(flat)), best] > SNAP_DISTANCE
    if far.any():
        i = int(np.flatnonzero(far)[0])
        y, x = divmod(i, rgb.shape[1])
        raise InputError(
            f"{what}: {int(far.sum())} pixel(s) match no palette colour (first at x={x}, y={y}: "
            f"{flat[i].astype(int).tolist()}); paint with the colours "
            "listed in exporter/occlusion/label_image.py"
        )
    labels = best.astype(np.int16)
    labels[labels == len(PART_NAMES)] = -1
    return labels.reshape(rgb.shape[:2])


def encode_labels(labels: np.ndarray) -> bytes:
    """Deterministic PNG bytes of a label map."""
    ok, data = cv2.imencode(
        ".png",
        cv2.cvtColor(labels_to_rgb(labels), cv2.COLOR_RGB2BGR),
        [cv2.IMWRITE_PNG_COMPRESSION, 6],
    )
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def read_labels(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """A `labels.png` as (H, W) int16 part indices (-1 = none) at image `size` (width, height)."""
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{path}: cannot be read as an image (expected a labels.png)")
    w, h = size
    if img.shape[:2] != (h, w):
        raise InputError(f"{path} is {img.shape[1]}x{img.shape[0]} but the photo is {w}x{h}")
    return rgb_to_labels(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), str(path))
