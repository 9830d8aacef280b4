"""Arm-over-body self-occlusion (Photo Wake-Up §4.2): body label maps, occlusion mask,
contacts and occluded-region completion, all in 2D.

`body_layout(image, mask, front_view, vertex_labels) -> PartLayout` (one part when nothing
crosses or touches); `exporter.surface.reconstruct_parts` meshes and assembles its parts.
`label_image` reads and writes the user's `labels.png`.
"""

from exporter.occlusion.layout import ARM_PARTS, BODY_PARTS, Part, PartLayout, body_layout

__all__ = ["ARM_PARTS", "BODY_PARTS", "Part", "PartLayout", "body_layout"]
