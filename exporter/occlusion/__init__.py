"""Arm-over-body self-occlusion (Photo Wake-Up §4.2): body label maps, occlusion mask,
occluded-region completion, and part-by-part reconstruction.

`body_layout(image, mask, front_view, vertex_labels) -> PartLayout`, then
`reconstruct_parts(layout, ...) -> PartsSurface` (one part when nothing crosses or touches).
"""

from exporter.occlusion.assemble import reconstruct_parts
from exporter.occlusion.layout import ARM_PARTS, BODY_PARTS, Part, PartLayout, body_layout

__all__ = ["ARM_PARTS", "BODY_PARTS", "Part", "PartLayout", "body_layout", "reconstruct_parts"]
