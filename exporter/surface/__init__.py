"""Surface room: warped normal maps -> integrated depth -> closed, skinned, decimated mesh.

Main entries: `working_frame` (crop + scale to the working resolution, person 512 px tall),
`build_surface(front, back, camera, triangles=20000)` -> `SkinnedMesh`, with `SideInput`
per side (`exporter.surface.adapters.side_input` builds one from the warp's `PartWarp`), and
`reconstruct_parts(layout, ...)`: every part of an occlusion `PartLayout` meshed on its own
and assembled into one `SkinnedMesh` (the one path of every build).
"""

from exporter.surface.build import (
    DEFAULT_TRIANGLES,
    MIN_TRIANGLES,
    SideInput,
    SkinnedMesh,
    build_surface,
    check_triangles,
)
from exporter.surface.parts import PartsSurface, reconstruct_parts
from exporter.surface.skin import PixelSkin
from exporter.surface.working import WorkingFrame, to_working, working_frame

__all__ = [
    "DEFAULT_TRIANGLES",
    "MIN_TRIANGLES",
    "PartsSurface",
    "PixelSkin",
    "SideInput",
    "SkinnedMesh",
    "WorkingFrame",
    "build_surface",
    "check_triangles",
    "reconstruct_parts",
    "to_working",
    "working_frame",
]
