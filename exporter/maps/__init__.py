"""Template maps: a z-buffer rasterizer and the maps derived from its front and back views.

Call `render(points, faces, camera, side)` for a `View` (`render_views` for both sides),
then derive maps on demand: `depth_map`, `normal_map`, `label_map`, `part_mask`,
`silhouette`; at arbitrary points `locate` then `normals_at`, `depth_at`, `interpolate`,
`skin_at`; `skin_at_pixels`; `faces_of_parts` for per-part views.
"""

from exporter.maps.raster import Raster, rasterize, rasterize_screen
from exporter.maps.views import (
    SIDES,
    TemplateViews,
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
    render_views,
    silhouette,
    skin_at,
    skin_at_pixels,
)

__all__ = [
    "SIDES",
    "Raster",
    "TemplateViews",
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
    "render_views",
    "silhouette",
    "skin_at",
    "skin_at_pixels",
]
