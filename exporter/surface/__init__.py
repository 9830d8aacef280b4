"""Surface room: warped normal maps -> integrated depth -> closed, skinned, decimated mesh."""

from exporter.surface.build import SideInput, SkinnedMesh, build_surface
from exporter.surface.skin import PixelSkin

__all__ = ["PixelSkin", "SideInput", "SkinnedMesh", "build_surface"]
