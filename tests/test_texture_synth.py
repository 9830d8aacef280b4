"""Side-image helpers: the back of the head's smoothing reads only the hole's box."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from exporter.texture.synth import _smoothed


def _whole_image_smoothing(image, hole, sigma):
    """The hole-normalised Gaussian average computed over the whole image (the reference)."""
    area = hole.astype(np.float32)
    num = cv2.GaussianBlur(image.astype(np.float32) * area[..., None], (0, 0), sigma)
    den = cv2.GaussianBlur(area, (0, 0), sigma)
    out = image.copy()
    out[hole] = np.clip(np.round(num[hole] / np.maximum(den[hole, None], 1e-6)), 0, 255)
    return out


@pytest.mark.parametrize("where", ["inside", "corner", "edge"])
def test_smoothing_the_holes_box_equals_smoothing_the_image(where):
    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (180, 140, 3), dtype=np.uint8)
    hole = np.zeros((180, 140), bool)
    box = {"inside": (slice(60, 110), slice(40, 90)), "corner": (slice(0, 50), slice(0, 45)),
           "edge": (slice(20, 120), slice(100, 140))}[where]  # fmt: skip
    hole[box] = rng.random(hole[box].shape) > 0.25
    for sigma in (0.8, 3.0, 9.5):
        smoothed = _smoothed(image, hole, sigma)
        assert np.array_equal(smoothed, _whole_image_smoothing(image, hole, sigma)), sigma
        assert np.array_equal(smoothed[~hole], image[~hole])
        assert smoothed[hole].std() < image[hole].std() / 2  # it does smooth
