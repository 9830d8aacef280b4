"""The canonical 2D keypoint set and converters from the common pose layouts.

Every room downstream reads keypoints as a (K, 3) float32 array (x, y, confidence; 0 means
missing) in the order of `KEYPOINT_NAMES`: the COCO-17 body joints followed by seven extra
points the template fit needs (head top, neck, mid-hip, heels, toes). Importers map each
foreign layout onto that order and derive what the layout lacks (neck = mid-shoulders,
mid_hip = mid-hips) only when the parts it is derived from are present.
"""

from __future__ import annotations

import cv2
import numpy as np

COCO17_NAMES: tuple[str, ...] = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

KEYPOINT_NAMES: tuple[str, ...] = (
    *COCO17_NAMES,
    "head_top",
    "neck",
    "mid_hip",
    "left_heel",
    "right_heel",
    "left_toe",
    "right_toe",
)
K = len(KEYPOINT_NAMES)
INDEX: dict[str, int] = {n: i for i, n in enumerate(KEYPOINT_NAMES)}

# Bones drawn in overlays and used for mask / keypoint sanity checks.
SKELETON_EDGES: tuple[tuple[str, str], ...] = (
    ("head_top", "nose"),
    ("nose", "neck"),
    ("left_eye", "right_eye"),
    ("left_ear", "left_eye"),
    ("right_ear", "right_eye"),
    ("neck", "left_shoulder"),
    ("neck", "right_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("neck", "mid_hip"),
    ("mid_hip", "left_hip"),
    ("mid_hip", "right_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("left_ankle", "left_heel"),
    ("left_ankle", "left_toe"),
    ("right_ankle", "right_heel"),
    ("right_ankle", "right_toe"),
)

# MediaPipe Pose (BlazePose) 33 landmarks, in model order.
MEDIAPIPE33_NAMES: tuple[str, ...] = (
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
)

# OpenPose BODY_25, in model order.
BODY25_NAMES: tuple[str, ...] = (
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "mid_hip",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_eye",
    "left_eye",
    "right_ear",
    "left_ear",
    "left_big_toe",
    "left_small_toe",
    "left_heel",
    "right_big_toe",
    "right_small_toe",
    "right_heel",
)

# MPII Human Pose 16 joints, in dataset order.
MPII16_NAMES: tuple[str, ...] = (
    "right_ankle",
    "right_knee",
    "right_hip",
    "left_hip",
    "left_knee",
    "left_ankle",
    "pelvis",
    "thorax",
    "upper_neck",
    "head_top",
    "right_wrist",
    "right_elbow",
    "right_shoulder",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
)

# AnimatedDrawings char_cfg.yaml skeleton joints (its 16-joint default rig).
ANIMATED_DRAWINGS_NAMES: tuple[str, ...] = (
    "root",
    "hip",
    "torso",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_hip",
    "right_knee",
    "right_foot",
    "left_hip",
    "left_knee",
    "left_foot",
)

# Foreign name -> canonical name, per layout. Names absent here are dropped on import.
_SAME = {n: n for n in KEYPOINT_NAMES}
_RENAMES: dict[str, dict[str, str]] = {
    "coco17": {n: n for n in COCO17_NAMES},
    "mediapipe33": {
        **{n: n for n in COCO17_NAMES},
        "left_heel": "left_heel",
        "right_heel": "right_heel",
        "left_foot_index": "left_toe",
        "right_foot_index": "right_toe",
    },
    "body25": {
        **{n: n for n in COCO17_NAMES},
        "neck": "neck",
        "mid_hip": "mid_hip",
        "left_heel": "left_heel",
        "right_heel": "right_heel",
        "left_big_toe": "left_toe",
        "right_big_toe": "right_toe",
    },
    "mpii16": {
        **{n: n for n in MPII16_NAMES if n in INDEX},
        "pelvis": "mid_hip",
        "thorax": "neck",
    },
    "animated_drawings_char_cfg": {
        "hip": "mid_hip",
        "neck": "neck",
        "right_shoulder": "right_shoulder",
        "right_elbow": "right_elbow",
        "right_hand": "right_wrist",
        "left_shoulder": "left_shoulder",
        "left_elbow": "left_elbow",
        "left_hand": "left_wrist",
        "right_hip": "right_hip",
        "right_knee": "right_knee",
        "right_foot": "right_ankle",
        "left_hip": "left_hip",
        "left_knee": "left_knee",
        "left_foot": "left_ankle",
    },
    "wakeup": _SAME,
}
LAYOUT_NAMES: dict[str, tuple[str, ...]] = {
    "coco17": COCO17_NAMES,
    "mediapipe33": MEDIAPIPE33_NAMES,
    "body25": BODY25_NAMES,
    "mpii16": MPII16_NAMES,
    "animated_drawings_char_cfg": ANIMATED_DRAWINGS_NAMES,
    "wakeup": KEYPOINT_NAMES,
}
FORMATS: tuple[str, ...] = tuple(_RENAMES)


def empty() -> np.ndarray:
    """A (K, 3) float32 array with every keypoint missing."""
    return np.zeros((K, 3), np.float32)


def from_named(joints: dict[str, tuple[float, float, float]], layout: str) -> np.ndarray:
    """Canonical (K, 3) keypoints from `{foreign_name: (x, y, conf)}` in `layout`.

    Unknown names are ignored; derived points (neck, mid_hip) are filled from their parts
    when the layout does not provide them.
    """
    renames = _RENAMES[layout]
    kp = empty()
    for name, value in joints.items():
        target = renames.get(name)
        if target is None:
            continue
        x, y, c = (float(v) for v in value)
        if c > 0 and np.isfinite(x) and np.isfinite(y):
            kp[INDEX[target]] = (x, y, c)
    return complete_derived(kp)


def from_array(values: np.ndarray, layout: str) -> np.ndarray:
    """Canonical keypoints from an (N, 2|3) array in the model order of `layout`."""
    values = np.asarray(values, np.float64)
    names = LAYOUT_NAMES[layout]
    if values.ndim != 2 or values.shape[0] != len(names) or values.shape[1] not in (2, 3):
        raise ValueError(f"{layout} needs ({len(names)}, 2 or 3) values, got {values.shape}")
    if values.shape[1] == 2:
        values = np.concatenate([values, np.ones((len(names), 1))], axis=1)
    return from_named(dict(zip(names, values, strict=True)), layout)


def to_named(kp: np.ndarray) -> dict[str, list[float]]:
    """`{name: [x, y, conf]}` of the present keypoints (conf > 0), canonical order."""
    return {
        n: [float(kp[i, 0]), float(kp[i, 1]), float(kp[i, 2])]
        for i, n in enumerate(KEYPOINT_NAMES)
        if kp[i, 2] > 0
    }


def _mid(kp: np.ndarray, a: str, b: str) -> np.ndarray | None:
    pa, pb = kp[INDEX[a]], kp[INDEX[b]]
    if pa[2] > 0 and pb[2] > 0:
        return np.array([(pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2, min(pa[2], pb[2])], np.float32)
    return None


def complete_derived(kp: np.ndarray) -> np.ndarray:
    """Fill a missing neck (mid-shoulders) and mid_hip (mid-hips) from their parts."""
    kp = np.array(kp, np.float32, copy=True)
    for target, (a, b) in {
        "neck": ("left_shoulder", "right_shoulder"),
        "mid_hip": ("left_hip", "right_hip"),
    }.items():
        if kp[INDEX[target], 2] <= 0:
            mid = _mid(kp, a, b)
            if mid is not None:
                kp[INDEX[target]] = mid
    return kp


def present(kp: np.ndarray, name: str, min_conf: float = 0.0) -> bool:
    """Whether keypoint `name` is present with confidence above `min_conf`."""
    return bool(kp[INDEX[name], 2] > min_conf)


def person_height(kp: np.ndarray) -> float:
    """Rough image height of the person in pixels: head top (or nose) to lowest foot point."""
    top_names = ("head_top", "nose", "left_eye", "right_eye", "neck")
    foot_names = ("left_heel", "right_heel", "left_ankle", "right_ankle", "left_toe", "right_toe")
    tops = [kp[INDEX[n], 1] for n in top_names if kp[INDEX[n], 2] > 0]
    feet = [kp[INDEX[n], 1] for n in foot_names if kp[INDEX[n], 2] > 0]
    if tops and feet:
        return float(max(feet) - min(tops))
    ys = kp[kp[:, 2] > 0, 1]
    return float(ys.max() - ys.min()) if len(ys) >= 2 else 0.0


def scaled(kp: np.ndarray, factor: float) -> np.ndarray:
    """Keypoints with positions multiplied by `factor` (confidences kept)."""
    out = np.array(kp, np.float32, copy=True)
    out[:, :2] *= factor
    return out


def up_vector(kp: np.ndarray) -> np.ndarray:
    """Unit image-space 'up' of the body (mid_hip -> neck), falling back to -y."""
    neck, hip = kp[INDEX["neck"]], kp[INDEX["mid_hip"]]
    if neck[2] > 0 and hip[2] > 0:
        d = neck[:2] - hip[:2]
        n = float(np.hypot(*d))
        if n > 1e-6:
            return (d / n).astype(np.float64)
    return np.array([0.0, -1.0])


def _head_scale(kp: np.ndarray) -> float:
    """A head-size reference in pixels: the shoulder width, or 1.6 ear widths if larger
    (a turned body narrows the shoulders in the image more than the head)."""
    sh = [kp[INDEX[n]] for n in ("left_shoulder", "right_shoulder")]
    ears = [kp[INDEX[n]] for n in ("left_ear", "right_ear")]
    scale = 0.0
    if sh[0][2] > 0 and sh[1][2] > 0:
        scale = float(np.hypot(*(sh[0][:2] - sh[1][:2])))
    if ears[0][2] > 0 and ears[1][2] > 0:
        scale = max(scale, 1.6 * float(np.hypot(*(ears[0][:2] - ears[1][:2]))))
    return scale


def inside_run(mask: np.ndarray, start: np.ndarray, direction: np.ndarray, length: int) -> int:
    """How many one-pixel steps from `start` along unit `direction` (start included, at most
    `length` + 1) stay inside `mask` before the first pixel outside it or the frame; 0 when
    `start` itself is outside."""
    h, w = mask.shape
    pts = np.asarray(start, np.float64)[None] + np.arange(length + 1)[:, None] * direction[None]
    x, y = np.floor(pts[:, 0]).astype(int), np.floor(pts[:, 1]).astype(int)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    inside[inside] = mask[y[inside], x[inside]]
    out = np.flatnonzero(~inside)
    return int(out[0]) if len(out) else length + 1


#: Neighbourhood (share of the person's height) of the neck in which the head region is
#: looked for: the neck joint of a drawing may sit just outside the mask, on a thin neck.
NECK_REACH = 0.05
#: Least extent of the mask above the neck (share of the person's height) that is a head: an
#: adult's nose-to-crown is about 0.065; a headless crop shows only the shoulders' top.
MIN_HEAD = 0.04


def head_above_neck(
    mask: np.ndarray, neck: np.ndarray, up: np.ndarray, height: float
) -> np.ndarray | None:
    """Image point (2,) of the head top, the mask's head being its part above the neck.

    For layouts without a head joint (an AnimatedDrawings `char_cfg.yaml`, whose "neck" is
    any point of the head or the base of it): the mask beyond the line through `neck` across
    the body's `up` is cut into connected pieces; the head is the piece with the most pixels
    within `NECK_REACH` of the neck (raised hands above that line are pieces of their own).
    The top is where a ray from the neck along `up` leaves that piece, having entered it
    within `NECK_REACH` (a neck joint just outside the mask); a head cut by the frame ends
    there. None when no piece is near or the ray rises less than `MIN_HEAD` of the height.
    """
    h, w = mask.shape
    ys, xs = np.mgrid[0:h, 0:w]
    px, py = xs + 0.5 - neck[0], ys + 0.5 - neck[1]
    above = (mask & (px * up[0] + py * up[1] > 0)).astype(np.uint8)
    n, labels = cv2.connectedComponents(above, connectivity=8)
    near = (px * px + py * py <= (NECK_REACH * height) ** 2) & (above > 0)
    counts = np.bincount(labels[near], minlength=n)
    counts[0] = 0
    if n < 2 or counts.max() == 0:
        return None
    head = labels == int(np.argmax(counts))
    gap = inside_run(~head, neck, up, int(NECK_REACH * height))
    if gap > NECK_REACH * height:
        return None
    start = np.asarray(neck, np.float64) + gap * up
    extent = gap + inside_run(head, start, up, int(height)) - 1
    if extent < MIN_HEAD * height:
        return None
    return np.asarray(neck, np.float64) + extent * up


def estimate_head_top(kp: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Keypoints with `head_top` filled in when missing.

    With a mask: march from the face (eyes' midpoint, else nose) along the body's up
    direction until the ray leaves the mask; that last inside pixel is the top of the head
    (hair included, as the template's head must cover it). With no face point, the head is
    the mask above the neck (`head_above_neck`). Without a mask: one step of about 0.6 head
    widths (head width = shoulder width / 1.6, adult proportions) up from the eyes.
    """
    kp = np.array(kp, np.float32, copy=True)
    ht = INDEX["head_top"]
    if kp[ht, 2] > 0:
        return kp
    eyes = _mid(kp, "left_eye", "right_eye")
    start = None
    conf = 0.0
    from_neck = False
    for which, cand in (("eyes", eyes), ("nose", kp[INDEX["nose"]]), ("neck", kp[INDEX["neck"]])):
        if cand is not None and cand[2] > 0:
            start, conf = cand[:2].astype(np.float64), float(cand[2])
            from_neck = which == "neck"
            break
    if start is None:
        return kp
    up = up_vector(kp)
    if mask is not None and mask.any() and from_neck:
        top = head_above_neck(mask, start, up, max(person_height(kp), 20.0))
        if top is not None:
            kp[ht] = (top[0], top[1], conf * 0.8)
        return kp  # no face point and no head in the mask: leave the head top missing
    if mask is not None and mask.any():
        height = max(person_height(kp), 20.0)
        # a head reaches about half a shoulder width above the eyes: a mask that goes on
        # much farther has leaked into the background (dark hair on a dark backdrop)
        reach = 0.6 * height
        scale = _head_scale(kp)
        if scale > 0:
            reach = min(reach, (0.6 if which == "eyes" else 0.7) * scale)
        run = inside_run(mask, start, up, int(reach))
        if run:
            p = start + (run - 1) * up
            kp[ht] = (p[0], p[1], conf * 0.8)
            return kp
    if from_neck:
        return kp  # no face evidence and no mask: leave the head top missing
    # geometric fallback: head scale from shoulder width (about 1.6 head widths across)
    sh = _mid(kp, "left_shoulder", "right_shoulder")
    ls, rs = kp[INDEX["left_shoulder"]], kp[INDEX["right_shoulder"]]
    if sh is not None:
        head = float(np.hypot(*(ls[:2] - rs[:2]))) / 1.6
    else:
        head = 0.13 * max(person_height(kp), 1.0)
    offset = 0.6 * head if eyes is not None else 0.8 * head
    p = start + up * offset
    kp[ht] = (p[0], p[1], conf * 0.5)
    return kp
