"""Debug pictures of the texture room (RGB uint8): the textured mesh rendered back through the
photo camera beside the photo, the atlas and normal map, a front/side/back turntable strip."""

from __future__ import annotations

import numpy as np

from exporter.character import PhotoCamera
from exporter.render import grid, shaded
from exporter.texture.metrics import render_unlit


def debug_pictures(textured, image: np.ndarray, camera: PhotoCamera) -> dict[str, np.ndarray]:
    """{"texture_render", "atlas", "normal_map", "turntable"} pictures of a `Textured`."""
    m = textured.mesh
    tex = textured.material.base_color_texture
    render, seen = render_unlit(m.points, m.faces, m.uvs, tex, camera)
    render = np.where(seen[..., None], render, 255).astype(np.uint8)
    strip = [
        shaded(m.points, m.faces, view=v, size=512, uvs=m.uvs, texture=tex)
        for v in ("front", "side", "back")
    ]
    return {
        "texture_render": grid([np.asarray(image), render], 2),
        "atlas": tex,
        "normal_map": textured.material.normal_texture,
        "turntable": grid(strip, 3),
    }
