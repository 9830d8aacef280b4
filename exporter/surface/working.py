"""The working resolution: the crop + scale at which maps, warp and meshing run.

Mesh density must not follow the photo's pixel count, so the person is brought to a fixed
height in pixels (default 512) with a margin; the full-resolution photo is kept for
texturing. `working_frame` gives the crop/scale and the matching `PhotoCamera`
(`PhotoCamera.cropped`); `to_working` resamples a full-resolution mask or image into it,
`labels_to_working` a label map (nearest neighbour, so no label is blended with another).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from exporter.character import PhotoCamera
from exporter.errors import OperatingRangeError

#: Person height in working pixels.
PERSON_PX = 512
#: Margin around the person's bounding box, as a fraction of `PERSON_PX`.
MARGIN = 0.06


@dataclass(frozen=True)
class WorkingFrame:
    """Working image = photo cropped at (x0, y0) (photo pixels) then scaled by `scale`."""

    x0: float
    y0: float
    scale: float
    width: int
    height: int
    camera: PhotoCamera  # the photo camera seen through the crop

    def to_working(self, xy: np.ndarray) -> np.ndarray:
        """Photo pixel coordinates (N, 2) to working-image coordinates."""
        return (np.asarray(xy, np.float64) - [self.x0, self.y0]) * self.scale

    def to_photo(self, xy: np.ndarray) -> np.ndarray:
        """Working-image coordinates (N, 2) to photo pixel coordinates."""
        return np.asarray(xy, np.float64) / self.scale + [self.x0, self.y0]


def working_frame(
    mask: np.ndarray, camera: PhotoCamera, person_px: int = PERSON_PX, margin: float = MARGIN
) -> WorkingFrame:
    """The crop + scale that makes the person in `mask` (photo resolution) `person_px` tall."""
    rows = np.flatnonzero(np.any(mask, axis=1))
    cols = np.flatnonzero(np.any(mask, axis=0))
    if rows.size == 0:
        raise OperatingRangeError("the person mask is empty; nothing to reconstruct")
    r0, r1 = rows[0], rows[-1] + 1
    c0, c1 = cols[0], cols[-1] + 1
    scale = person_px / float(r1 - r0)
    pad = max(2.0, margin * person_px)  # working pixels
    x0 = c0 - pad / scale
    y0 = r0 - pad / scale
    width = math.ceil((c1 - c0) * scale + 2 * pad)
    height = math.ceil(person_px + 2 * pad)
    return WorkingFrame(
        x0=float(x0),
        y0=float(y0),
        scale=float(scale),
        width=int(width),
        height=int(height),
        camera=camera.cropped(x0, y0, scale, width, height),
    )


def affine(frame: WorkingFrame) -> np.ndarray:
    """OpenCV affine (2, 3) (pixel-centre indices) taking photo indices to working indices."""
    s = frame.scale
    return np.array([[s, 0.0, (0.5 - frame.x0) * s - 0.5], [0.0, s, (0.5 - frame.y0) * s - 0.5]])


def to_working(array: np.ndarray, frame: WorkingFrame) -> np.ndarray:
    """Resample a photo-resolution mask (bool) or image (uint8/float) into the frame.

    Downscaling prefilters with a box of the scale's footprint (area-like); masks are
    resampled as coverage and thresholded at one half.
    """
    is_mask = array.dtype == bool
    src = array.astype(np.float32) if is_mask else array
    if frame.scale < 0.5:
        k = max(1, round(1.0 / frame.scale))
        src = cv2.blur(src, (k, k))
    out = cv2.warpAffine(
        src,
        affine(frame),
        (frame.width, frame.height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return out >= 0.5 if is_mask else out


def labels_to_working(labels: np.ndarray, frame: WorkingFrame) -> np.ndarray:
    """Resample a photo-resolution label map (H, W) int (-1 = none) into the frame, nearest
    neighbour: every working pixel takes the label of the photo pixel under its centre."""
    src = np.asarray(labels, dtype=np.int16)
    out = cv2.warpAffine(
        src,
        affine(frame),
        (frame.width, frame.height),
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1,
    )
    return out.astype(np.int16)
