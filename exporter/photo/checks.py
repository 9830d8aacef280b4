"""Operating-range checks: the paper needs a whole, fairly frontal person of useful size.

`check_operating_range` raises `OperatingRangeError` for what the method cannot do (no head,
no feet, side view, tiny person, empty mask) and returns warnings for what it can do badly;
`check_person_mask` refuses a silhouette the warp cannot use (several pieces, cut-off feet,
a mask much shorter than the person).

A side view is told by two pieces of evidence together: the left and right joints close in
the image (the wider of shoulder width and hip span, over the torso height) and a torso in
the mask much wider than that spread (a body seen from the side still has its chest depth).
Close joints alone do not make a side view: a stick figure or a narrow drawn body has them
too, but its torso in the mask is no wider than its joints' spread, or only a stroke wide.
"""

from __future__ import annotations

import cv2
import numpy as np

from exporter.errors import OperatingRangeError
from exporter.photo import keypoints as kpt

MIN_CONF = 0.3
MIN_HEIGHT_PX = 200
TURNED_ERROR = 0.2  # joints' spread / torso height below this: side view
TURNED_WARNING = 0.4  # ... below this: strongly turned
#: A turned body's torso in the mask is at least this many times as wide as its joints'
#: spread (its depth shows); a frontal figure's torso is about as wide as its spread.
SIDE_WIDTH = 1.5
#: Torso width in the mask over torso height below which the torso is a drawn line: no real
#: body seen from the side is that thin (chest depth is about 0.4 of neck-to-hip).
THIN_TORSO = 0.15
#: Levels along neck -> mid-hip where the torso width is measured (the median is used).
TORSO_LEVELS = (0.3, 0.4, 0.5, 0.6, 0.7)
BORDER_PX = 2

_HEAD = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "head_top")


def _ok(kp: np.ndarray, name: str) -> bool:
    return kpt.present(kp, name, MIN_CONF)


def _dist(kp: np.ndarray, a: str, b: str) -> float:
    pa, pb = kp[kpt.INDEX[a], :2], kp[kpt.INDEX[b], :2]
    return float(np.hypot(*(pa - pb)))


def torso_width(kp: np.ndarray, mask: np.ndarray) -> float:
    """Median width (px) of the mask's torso across the neck -> mid-hip axis.

    At each of `TORSO_LEVELS` the mask is walked both ways along the axis' perpendicular
    from the axis point to the first pixel outside; an axis point outside the mask counts 0.
    """
    neck, hip = kp[kpt.INDEX["neck"], :2].astype(np.float64), kp[kpt.INDEX["mid_hip"], :2]
    axis = hip - neck
    length = float(np.hypot(*axis))
    across = np.array([-axis[1], axis[0]]) / max(length, 1e-6)
    widths = []
    for t in TORSO_LEVELS:
        centre = neck + t * axis
        run = sum(kpt.inside_run(mask, centre, s * across, int(length)) for s in (1.0, -1.0))
        widths.append(max(run - 1, 0))  # the axis pixel was counted both ways
    return float(np.median(widths))


def drawn_as_line(kp: np.ndarray, mask: np.ndarray) -> bool:
    """Whether the torso in the mask is a drawn line (a stick figure): narrower than
    `THIN_TORSO` of its neck -> mid-hip length. False without both torso keypoints."""
    if not (_ok(kp, "neck") and _ok(kp, "mid_hip")):
        return False
    return torso_width(kp, mask) < THIN_TORSO * _dist(kp, "neck", "mid_hip")


def check_operating_range(kp: np.ndarray, mask: np.ndarray) -> list[str]:
    """Raise OperatingRangeError when the person is outside the method's range; else warnings.

    `kp` and `mask` are in the same (full-resolution) pixel frame.
    """
    warnings: list[str] = []
    hint = "Photo Wake-Up needs one whole, fairly frontal person"
    if not mask.any():
        raise OperatingRangeError(f"the person mask is empty; {hint} (or pass --mask)")
    if not any(_ok(kp, n) for n in _HEAD):
        raise OperatingRangeError(
            f"no head found (nose, eyes, ears or head top); {hint}. If the head is there, "
            "mark it in an annotations file (--annotations)"
        )
    ankles = [_ok(kp, "left_ankle"), _ok(kp, "right_ankle")]
    knees = [_ok(kp, "left_knee"), _ok(kp, "right_knee")]
    if not any(ankles):
        what = "ankles and knees" if not any(knees) else "ankles"
        raise OperatingRangeError(
            f"no {what} found: the body looks cropped; {hint}, head to feet, in the frame"
        )
    if not all(ankles):
        side = "left" if not ankles[0] else "right"
        warnings.append(f"the {side} ankle was not found; that leg's pose is a guess")
    if not (_ok(kp, "left_shoulder") and _ok(kp, "right_shoulder")):
        raise OperatingRangeError(f"both shoulders must be visible; {hint}")
    if _ok(kp, "neck") and _ok(kp, "mid_hip"):
        torso = max(_dist(kp, "neck", "mid_hip"), 1e-6)
        spread = _dist(kp, "left_shoulder", "right_shoulder")
        what = "shoulder width"
        if _ok(kp, "left_hip") and _ok(kp, "right_hip"):
            hips = _dist(kp, "left_hip", "right_hip")
            if hips > spread:
                spread, what = hips, "hip span"
        ratio = spread / torso
        width = torso_width(kp, mask)
        turned = width >= SIDE_WIDTH * spread and width >= THIN_TORSO * torso
        if ratio < TURNED_ERROR and turned:
            raise OperatingRangeError(
                f"the body is turned sideways ({what} is {ratio:.2f} of the torso height, "
                f"the torso {width / torso:.2f} of it wide in the mask); {hint}"
            )
        if ratio < TURNED_WARNING and width >= THIN_TORSO * torso:
            warnings.append(
                f"the body is strongly turned ({what} {ratio:.2f} of torso height); "
                "the reconstruction assumes a frontal view"
            )
    rows = np.flatnonzero(mask.any(axis=1))
    height = max(float(rows[-1] - rows[0] + 1), kpt.person_height(kp))
    if height < MIN_HEIGHT_PX:
        raise OperatingRangeError(
            f"the person is only {height:.0f} px tall (at least {MIN_HEIGHT_PX} px needed); "
            "use a larger photo or crop closer around the person"
        )
    h = mask.shape[0]
    if mask[h - BORDER_PX :].any():
        warnings.append("the person touches the bottom edge of the photo: the feet may be cut off")
    if mask[:BORDER_PX].any():
        warnings.append("the person touches the top edge of the photo: the head may be cut off")
    return warnings


#: Pieces of the person mask outside its largest region, as a fraction of the mask, that the
#: warp tolerates (specks); more means the silhouette is not one person.
MAX_EXTRA_PIECES = 0.01
#: The mask must be at least this fraction of the keypoints' person height.
MIN_MASK_HEIGHT = 0.5


def check_person_mask(mask: np.ndarray, keypoints: np.ndarray) -> None:
    """The silhouette must be one region (the warp maps one boundary polygon), about as tall
    as the person the keypoints describe, with the feet inside the image."""
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    order = np.argsort(stats[1:, cv2.CC_STAT_AREA])[::-1] + 1
    areas = stats[order, cv2.CC_STAT_AREA]
    if len(areas) > 1 and areas[1:].sum() > MAX_EXTRA_PIECES * areas.sum():
        raise OperatingRangeError(
            f"the person mask has {count - 1} separate components (the second largest is "
            f"{areas[1]} px, the person {areas[0]} px); Photo Wake-Up needs one person as one "
            "connected region: erase the other pieces or join them in the mask",
            see=("mask",),
        )
    if len(order):
        bottom = stats[order[0], cv2.CC_STAT_TOP] + stats[order[0], cv2.CC_STAT_HEIGHT]
        if bottom >= mask.shape[0]:
            raise OperatingRangeError(
                "the person's silhouette runs into the bottom edge of the image, so the feet "
                "are cut off (Photo Wake-Up needs the whole body): use a photo with some space "
                "below the feet, or pad the image and its mask"
            )
    tall = float(stats[order[0], cv2.CC_STAT_HEIGHT]) if len(order) else 0.0
    person = kpt.person_height(np.asarray(keypoints))
    if tall < MIN_MASK_HEIGHT * person:
        raise OperatingRangeError(
            f"the person mask is {tall:.0f} px tall but the keypoints describe a person "
            f"{person:.0f} px tall; the mask must cover the whole person",
            see=("mask",),
        )
