"""Template maps: a z-buffer rasterizer and the maps derived from its front and back views.

Call `render(points, faces, camera, side)` for a `View`, then derive maps on demand:
`depth_map`, `normal_map`, `label_map`, `part_mask`, `silhouette`, `locate` + `skin_at` /
`interpolate` (attributes at continuous image points), `skin_at_pixels`.
"""

from exporter.maps.raster import Raster, rasterize, rasterize_screen
from exporter.maps.views import (
    SIDES,
    View,
    depth_at,
    depth_map,
    faces_of_parts,
    interpolate,
    label_map,
    locate,
    normal_image,
    normal_map,
    normals_at,
    part_mask,
    render,
    silhouette,
    skin_at,
    skin_at_pixels,
)

__all__ = [
    "SIDES",
    "Raster",
    "View",
    "depth_at",
    "depth_map",
    "faces_of_parts",
    "interpolate",
    "label_map",
    "locate",
    "normal_image",
    "normal_map",
    "normals_at",
    "part_mask",
    "rasterize",
    "rasterize_screen",
    "render",
    "silhouette",
    "skin_at",
    "skin_at_pixels",
]
