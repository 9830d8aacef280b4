"""Silhouette warp (Photo Wake-Up §4.1): contours, DP matching, mean-value coordinates, holes.

Main entry: `warp_part(view, person_mask, template_labels=None, vertex_labels=...)` ->
`PartWarp`, for a front or back `exporter.maps.View`; `warp_skin` gives skin weights at pixels.
"""

from exporter.warp.contour import boundary_pixels, outer_boundary, resample, signed_area
from exporter.warp.holes import harmonic_fill
from exporter.warp.matching import KAPPA, match_boundaries
from exporter.warp.mvc import mvc_interpolate, mvc_warp_mask, mvc_weights
from exporter.warp.part import MAX_POINTS, PartWarp, match_parts, warp_part, warp_skin

__all__ = [
    "KAPPA",
    "MAX_POINTS",
    "PartWarp",
    "boundary_pixels",
    "harmonic_fill",
    "match_boundaries",
    "match_parts",
    "mvc_interpolate",
    "mvc_warp_mask",
    "mvc_weights",
    "outer_boundary",
    "resample",
    "signed_area",
    "warp_part",
    "warp_skin",
]
