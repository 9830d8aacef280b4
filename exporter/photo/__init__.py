"""Person analysis: a photo becomes a `Subject` (image, person mask, 2D keypoints).

Public entry points: `analyze(path, annotations=None, mask=None, person=None) -> Analysis`
(`.subject` is the `Subject`), `read_photo`, `read_mask`,
`read_annotations`, `subject_json`, `load_subject`, `draw_overlay`, and the keypoint layout
in `exporter.photo.keypoints`.
"""

from exporter.photo.analyze import Analysis, analyze, analyze_photo
from exporter.photo.annotations import load_subject, read_annotations, subject_json
from exporter.photo.detect import PersonCandidate, PoseBackend, RegionPoseBackend
from exporter.photo.image import Photo, read_mask, read_photo
from exporter.photo.keypoints import KEYPOINT_NAMES
from exporter.photo.overlay import draw_overlay
from exporter.photo.subject import Subject

__all__ = [
    "KEYPOINT_NAMES",
    "Analysis",
    "PersonCandidate",
    "Photo",
    "PoseBackend",
    "RegionPoseBackend",
    "Subject",
    "analyze",
    "analyze_photo",
    "draw_overlay",
    "load_subject",
    "read_annotations",
    "read_mask",
    "read_photo",
    "subject_json",
]
