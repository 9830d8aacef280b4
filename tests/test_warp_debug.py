"""Warp debug pictures: shapes, and the grid lines follow the warp."""

from __future__ import annotations

import cv2
import numpy as np
import trimesh

from exporter.character import PhotoCamera
from exporter.maps import render
from exporter.warp import warp_part
from exporter.warp.debug import correspondence_image, grid_image


def test_debug_pictures():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    m = np.eye(4)
    m[:3, 3] = [0.0, 0.0, 4.0]
    view = render(s.vertices, s.faces, PhotoCamera(160, 160, 300.0, (80.0, 80.0), m))
    mask = np.zeros((160, 160), np.uint8)
    cv2.ellipse(mask, (80, 80), (70, 40), 0, 0, 360, 1, -1)
    w = warp_part(view, mask.astype(bool))
    g = grid_image(w)
    c = correspondence_image(w)
    assert g.shape == c.shape == (160, 160, 3) and g.dtype == np.uint8
    assert (g[~w.mask] == 255).all() and (g[w.mask] == 0).any()
    assert (c[..., 0] > 200).any() and (c[..., 1] < 50).any()  # red segments drawn
