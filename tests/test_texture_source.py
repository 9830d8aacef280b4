"""The bake's colour source for a photo larger than the build's copy (`texture.source`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from exporter.character import PhotoCamera
from exporter.sampling import sample_bilinear
from exporter.surface.working import WorkingFrame
from exporter.texture.source import colour_source, texels_per_grid_px


def test_texel_density_of_a_layout():
    """A 100 px grid square laid out on a quarter of a 1024 atlas: 2.56 texels per pixel."""
    layout = SimpleNamespace(
        faces=np.array([[0, 1, 2], [0, 2, 3]]),
        grid_xy=np.array([[10.0, 10], [110, 10], [110, 110], [10, 110]]),
        uvs=np.array([[0.0, 0], [0.25, 0], [0.25, 0.25], [0, 0.25]]),
    )
    assert abs(texels_per_grid_px(layout, 1024) - 2.56) < 1e-9


def test_source_reads_the_full_photo_where_the_grid_looks():
    """Read through the source and its mapping, a grid point shows the full-resolution photo
    at the point's full-resolution position; the source is the grid's box only, shrunk to
    the atlas's density (here half the full resolution)."""
    h, w = 1200, 900
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    full = np.stack([x, y, x + y], axis=2).astype(np.float32)  # area filters keep ramps
    f = 0.5  # build pixels per full pixel
    cam = PhotoCamera(100, 120, 100.0, (50.0, 60.0), np.eye(4))
    frame = WorkingFrame(x0=100.0, y0=150.0, scale=0.8, width=200, height=240, camera=cam)
    # 1.25 texels per grid pixel = 1.25 * 0.8 * 0.5 = 0.5 texels per full pixel
    image, (x0, y0, scale) = colour_source(full, f, frame, 1.25)
    assert image.shape[0] < 0.5 * (240 / 0.8 / f) + 10 and image.shape[1] < 0.5 * 600 + 10
    rng = np.random.default_rng(3)
    grid = rng.uniform([5, 5], [195, 235], (200, 2))
    got = sample_bilinear(image, grid / scale + [x0, y0])
    full_xy = (grid / frame.scale + [frame.x0, frame.y0]) / f
    np.testing.assert_allclose(got, sample_bilinear(full, full_xy), atol=0.01)
