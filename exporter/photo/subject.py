"""The `Subject`: what photo analysis hands to the rest of the pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exporter.photo.keypoints import KEYPOINT_NAMES, K


@dataclass(frozen=True)
class Subject:
    """A person in a photo.

    `image (H, W, 3) uint8` sRGB, `mask (H, W) bool` the person, `keypoints (K, 3) float32`
    (x, y, confidence; 0 = missing) in `KEYPOINT_NAMES` order, in the image's pixels (x right,
    y down, origin at the top-left pixel's corner), and `source` saying where the keypoints
    and mask came from. The image is the photo, or for a photo larger than the build works
    on, a copy scaled by `full_scale`; then `full_image` is the photo at full resolution
    (the texture reads its colours there).
    """

    image: np.ndarray
    mask: np.ndarray
    keypoints: np.ndarray
    source: str
    warnings: tuple[str, ...] = field(default=())
    full_image: np.ndarray | None = field(default=None, repr=False)
    full_scale: float = 1.0  # image pixels per full-resolution pixel

    def __post_init__(self) -> None:
        h, w = self.image.shape[:2]
        if self.image.dtype != np.uint8 or self.image.ndim != 3 or self.image.shape[2] != 3:
            raise ValueError("Subject.image must be (H, W, 3) uint8")
        if self.mask.shape != (h, w) or self.mask.dtype != bool:
            raise ValueError(f"Subject.mask must be ({h}, {w}) bool")
        if self.keypoints.shape != (K, 3) or self.keypoints.dtype != np.float32:
            raise ValueError(f"Subject.keypoints must be ({K}, 3) float32")

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the image."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    def keypoint(self, name: str) -> np.ndarray:
        """(x, y, confidence) of one named keypoint."""
        return self.keypoints[KEYPOINT_NAMES.index(name)]
