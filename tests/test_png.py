"""PNG encoding: an image started early (`encode_soon`) is encoded once and its bytes are the
ones a later writer gets."""

from __future__ import annotations

import cv2
import numpy as np

from exporter import png


def test_encode_soon_hands_its_bytes_to_encode_png(monkeypatch):
    encoded = []
    real = png._encode
    monkeypatch.setattr(png, "_encode", lambda img: encoded.append(img.shape) or real(img))
    img = np.random.default_rng(7).integers(0, 256, (64, 48, 3), dtype=np.uint8)
    png.encode_soon([img, None])
    data = png.encode_png(img)
    assert encoded == [(64, 48, 3)]  # once, by whichever thread came first
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(decoded[..., ::-1], img)
