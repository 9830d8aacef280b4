"""Reading photos and masks with OpenImageIO: orientation, bit depth, colour, alpha, size.

Whatever the file (8/16-bit PNG/JPEG/TIFF, float EXR, grey or RGBA), `read_photo` returns the
picture as the viewer would see it: EXIF orientation applied, 8-bit sRGB RGB, plus the
un-premultiplied alpha channel when the file has one. A build works on a copy at most
`WORK_SIZE` on a side (`downscaled`, `shrunk_mask`) and keeps the full resolution for the
texture's colours; detection runs on a copy at most `ANALYSIS_SIZE` on a side.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import OpenImageIO as oiio

from exporter.errors import InputError
from exporter.fileio import check_input_file

MAX_PIXELS = 120_000_000  # beyond this the photo is refused rather than read (memory)
ANALYSIS_SIZE = 1024  # longest side of the image detection and mask refinement run on
#: Longest side of the photo a build works on (masks, fit, maps, background plate, metrics):
#: every stage brings the person to its own scale of at most ~1024 px anyway (fit 320,
#: working frame 512, texture grid 1024), so larger copies only cost time
#: (tools/BENCHMARKS.md). Only the texture's colours read the full resolution, at the
#: atlas's density (`exporter.texture.source`).
WORK_SIZE = 1024

_FLOAT_TYPES = {"half", "float", "double"}


@dataclass(frozen=True)
class Photo:
    """A decoded photo: `image (H, W, 3) uint8` sRGB, `alpha (H, W) float32` in [0, 1] or None."""

    image: np.ndarray
    alpha: np.ndarray | None
    path: str
    orientation: int = 1  # EXIF orientation found in the file (already applied to `image`)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])


def _open(path: Path, what: str) -> oiio.ImageBuf:
    path = check_input_file(path, what)
    if path.stat().st_size == 0:
        raise InputError(f"{what} {path} is an empty file; give a PNG, JPEG, TIFF or EXR image")
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    buf = oiio.ImageBuf(str(path), 0, 0, config)
    if buf.has_error or not buf.init_spec(str(path), 0, 0):
        msg = buf.geterror().strip().splitlines()
        detail = f" ({msg[0]})" if msg else ""
        raise InputError(
            f"{what} {path} cannot be read as an image{detail}; give a PNG, JPEG, TIFF or EXR"
        )
    spec = buf.spec()
    if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
        raise InputError(f"{what} {path} has zero size ({spec.width}x{spec.height})")
    if spec.width * spec.height > MAX_PIXELS:
        raise InputError(
            f"{what} {path} is {spec.width}x{spec.height}, more than {MAX_PIXELS // 1_000_000} "
            "megapixels; downscale it first"
        )
    return buf


def _alpha_channel(spec: oiio.ImageSpec) -> int:
    if spec.alpha_channel >= 0:
        return int(spec.alpha_channel)
    names = [n.upper() for n in spec.channelnames]
    if spec.nchannels in (2, 4) and names[-1] in ("A", "ALPHA"):
        return spec.nchannels - 1
    return -1


def read_photo(path: str | Path) -> Photo:
    """Decode `path` into a `Photo`; InputError for anything that is not a usable image."""
    path = Path(path)
    buf = _open(path, "photo")
    orientation = int(buf.spec().get_int_attribute("Orientation", 1))
    if orientation != 1:
        buf = oiio.ImageBufAlgo.reorient(buf)
    spec = buf.spec()
    alpha_ch = _alpha_channel(spec)
    is_float = str(spec.format) in _FLOAT_TYPES
    # 8-bit without alpha (JPEG, most PNGs): the bytes as they are, the same values the float
    # round trip gives, without its ~1 GB of float32 copies for a 15 MP photo.
    as_bytes = spec.format == oiio.UINT8 and alpha_ch < 0
    data = buf.get_pixels(oiio.UINT8 if as_bytes else oiio.FLOAT)
    if data is None or buf.has_error:
        raise InputError(f"photo {path} could not be decoded: {buf.geterror().strip()}")
    data = np.asarray(data, np.uint8 if as_bytes else np.float32)
    data = data.reshape(spec.height, spec.width, spec.nchannels)
    alpha = None
    if alpha_ch >= 0:
        alpha = np.clip(data[..., alpha_ch], 0.0, 1.0)
        colour = np.delete(data, alpha_ch, axis=2)
        associated = is_float or not spec.get_int_attribute("oiio:UnassociatedAlpha", 0)
        if associated:  # premultiplied on disk (EXR always): divide it back out
            colour = np.where(
                alpha[..., None] > 1e-6, colour / np.maximum(alpha, 1e-6)[..., None], 0
            )
    else:
        colour = data
    if colour.shape[2] == 1 or colour.shape[2] == 2:
        colour = np.repeat(colour[..., :1], 3, axis=2)
    colour = colour[..., :3]
    if as_bytes:
        return Photo(np.ascontiguousarray(colour), alpha, str(path), orientation)
    if is_float:  # scene-linear data (EXR, float TIFF): encode with the sRGB curve
        colour = np.clip(colour, 0.0, 1.0)
        colour = np.where(
            colour <= 0.0031308, colour * 12.92, 1.055 * np.power(colour, 1 / 2.4) - 0.055
        )
    image = np.clip(np.rint(colour * 255.0), 0, 255).astype(np.uint8)
    return Photo(np.ascontiguousarray(image), alpha, str(path), orientation)


def meaningful_alpha(alpha: np.ndarray | None) -> bool:
    """Whether an alpha channel cuts out a figure (both clearly transparent and opaque areas).

    A PNG saved with a nearly all-opaque alpha (a few stray pixels) says nothing about the
    person; one whose transparent part is between 2 % and 98 % of the frame does.
    """
    if alpha is None:
        return False
    opaque = float((alpha >= 0.5).mean())
    return 0.02 <= opaque <= 0.98


def read_mask(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """A user's mask file as (H, W) bool at image `size` (width, height).

    White (or opaque, for an RGBA mask with a meaningful alpha) is the person. A mask of the
    same aspect ratio but another resolution is resized.
    """
    path = Path(path)
    buf = _open(path, "mask")
    if buf.spec().get_int_attribute("Orientation", 1) != 1:
        buf = oiio.ImageBufAlgo.reorient(buf)
    spec = buf.spec()
    alpha_ch = _alpha_channel(spec)
    chans = [c for c in range(spec.nchannels) if c != alpha_ch] or [0]
    if spec.format == oiio.UINT8:
        # 8-bit (most masks): the same thresholds on the bytes, without a float copy of a
        # 12 MP mask; v / 255 >= 0.5 is v >= 128, a mean of n channels >= 0.5 is their
        # sum >= 127.5 n.
        data = np.asarray(buf.get_pixels(oiio.UINT8), np.uint8).reshape(
            spec.height, spec.width, spec.nchannels
        )
        if alpha_ch >= 0 and meaningful_alpha(data[..., alpha_ch] / np.float32(255)):
            mask = data[..., alpha_ch] >= 128
        else:
            total = data[..., chans[:3]].sum(axis=2, dtype=np.uint16)
            mask = total >= 127.5 * len(chans[:3])
    else:
        data = np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(
            spec.height, spec.width, spec.nchannels
        )
        if alpha_ch >= 0 and meaningful_alpha(data[..., alpha_ch]):
            mask = data[..., alpha_ch] >= 0.5
        else:
            mask = data[..., chans[:3]].mean(axis=2) >= 0.5
    w, h = size
    if mask.shape != (h, w):
        if abs(mask.shape[1] / mask.shape[0] - w / h) > 0.01 * (w / h):
            raise InputError(
                f"mask {path} is {mask.shape[1]}x{mask.shape[0]} but the photo is {w}x{h}; "
                "give a mask of the photo's size"
            )
        mask = nearest_resized(mask, size)
    return mask


def nearest_resized(array: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`array` (H, W[, C]) resampled to `size` (w, h): each pixel takes the value under its
    centre (cv2's INTER_NEAREST is off by half a pixel), so no label or mask value blends."""
    w, h = size
    rows = ((np.arange(h) + 0.5) * array.shape[0] / h).astype(int)
    cols = ((np.arange(w) + 0.5) * array.shape[1] / w).astype(int)
    return array[rows[:, None], cols[None, :]]


def analysis_scale(size: tuple[int, int], max_side: int = ANALYSIS_SIZE) -> float:
    """Factor (<= 1) that brings the longest side of `size` down to `max_side`."""
    return min(1.0, max_side / max(size))


def resize(image: np.ndarray, factor: float) -> np.ndarray:
    """Image scaled by `factor` (area filter when shrinking), identity when factor == 1."""
    if factor == 1.0:
        return image
    h, w = image.shape[:2]
    size = (max(1, round(w * factor)), max(1, round(h * factor)))
    interp = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
    return cv2.resize(image, size, interpolation=interp)


def downscaled(photo: Photo, factor: float) -> Photo:
    """`photo` scaled by `factor` < 1 with the area filter, image and alpha alike.

    OpenCV maps with exactly `factor` on both axes (the size is rounded), so a point at
    (x, y) full-resolution pixels lies at (x, y) * factor in the copy.
    """
    image = cv2.resize(photo.image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
    alpha = photo.alpha
    if alpha is not None:
        alpha = cv2.resize(alpha, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
    return Photo(image, alpha, photo.path, photo.orientation)


def shrunk_mask(mask: np.ndarray, factor: float) -> np.ndarray:
    """A bool `mask` scaled as `downscaled` scales its photo: a pixel is in where the mask
    covers at least half of its footprint."""
    area = cv2.resize(
        mask.astype(np.uint8) * 255, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA
    )
    return area >= 128
