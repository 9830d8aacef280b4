"""Texture room: projection charts packed by xatlas, one baked colour atlas blending front and
back, a tangent-space normal map, and the background plate.

Entry: `texture_mesh(surface, image, mask, camera, work_camera, size=2048, back="mirror")
-> Textured` (`.mesh`, `.skin`, `.material`, `.background`, `.metrics`);
`debug_pictures(textured, image, camera)` for the debug folder; `check_texture_size` /
`check_back_mode` to validate options before the long stages run; `plate_started(image, mask)`
starts the background plate early, for `texture_mesh(plate=...)`.
"""

from exporter.texture.debug import debug_pictures
from exporter.texture.texture import (
    DEFAULT_TEXTURE_SIZE,
    MAX_TEXTURE_SIZE,
    Textured,
    check_back_mode,
    check_texture_size,
    plate_started,
    texture_mesh,
)

__all__ = [
    "DEFAULT_TEXTURE_SIZE",
    "MAX_TEXTURE_SIZE",
    "Textured",
    "check_back_mode",
    "check_texture_size",
    "debug_pictures",
    "plate_started",
    "texture_mesh",
]
