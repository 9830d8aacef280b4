"""Motion: BVH mocap and built-in cycles retargeted onto the character's rig, baked to clips.

Public API: `read_bvh`, `bvh_clip`, `builtin_clip`, `BUILTIN_CLIPS`, `MotionOptions`,
`clips_from_options`, and the foot-contact metrics `clip_foot_metrics`, `source_foot_metrics`.
"""

from exporter.motion.bvh import Bvh, read_bvh
from exporter.motion.clips import MotionOptions, bvh_clip, clips_from_options
from exporter.motion.contact import clip_foot_metrics, foot_lock, source_foot_metrics
from exporter.motion.procedural import BUILTIN_CLIPS, builtin_clip

__all__ = [
    "BUILTIN_CLIPS",
    "Bvh",
    "MotionOptions",
    "builtin_clip",
    "bvh_clip",
    "clip_foot_metrics",
    "clips_from_options",
    "foot_lock",
    "read_bvh",
    "source_foot_metrics",
]
