"""Where each canonical 2D keypoint lives on the template: joint heads or surface vertices.

Joint-like keypoints (shoulders, elbows, wrists, hips, knees, ankles) sit at rig joint heads;
neck and mid-hip are the midpoints of the shoulders and hips, exactly as the photo room
derives them when a layout lacks them. Surface keypoints (nose, eyes, ears, head top, heels,
toes) are template vertices chosen by position on the default body, by rules that say what
the point is anatomically (nose tip = frontmost head vertex, heel = rearmost sole vertex, …),
so the picks follow the mesh instead of being pasted vertex numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

from exporter.body.parts import PART_INDEX
from exporter.body.skinning import skin_points
from exporter.character import Skin
from exporter.photo.keypoints import INDEX, KEYPOINT_NAMES

#: keypoint → joint whose head it is (the person's left is the template's ``_l``, at +X)
JOINT_KEYPOINTS: dict[str, str] = {
    "left_shoulder": "upperarm_l",
    "right_shoulder": "upperarm_r",
    "left_elbow": "lowerarm_l",
    "right_elbow": "lowerarm_r",
    "left_wrist": "hand_l",
    "right_wrist": "hand_r",
    "left_hip": "thigh_l",
    "right_hip": "thigh_r",
    "left_knee": "calf_l",
    "right_knee": "calf_r",
    "left_ankle": "foot_l",
    "right_ankle": "foot_r",
}
#: keypoints defined as the midpoint of two others (as `photo.keypoints.complete_derived`)
MIDPOINT_KEYPOINTS: dict[str, tuple[str, str]] = {
    "neck": ("left_shoulder", "right_shoulder"),
    "mid_hip": ("left_hip", "right_hip"),
}
#: Interpupillary distance as a fraction of the head width across the ears (adult canon:
#: about 6.3 cm of 16.5 cm); the ears' centre sits at eye level.
EYE_SPREAD = 0.38
#: Half-size (m) of the window around the canonical eye point in which the frontmost vertex
#: is taken, and of the sole band in which heels and toes are searched.
EYE_WINDOW = 0.006
SOLE_BAND = 0.05


@dataclass(frozen=True)
class Landmarks:
    """Template positions of the K canonical keypoints.

    A keypoint's 3D point is ``joint_weights[k] @ heads + (vertex k if vertex[k] >= 0)``: rows
    of `joint_weights` (K, J) mix joint heads, `vertex` (K,) names a surface vertex (-1 none).
    """

    joint_weights: np.ndarray  # (K, J) float64
    vertex: np.ndarray  # (K,) int64, -1 for joint keypoints

    @property
    def vertex_rows(self) -> np.ndarray:
        """Indices k of the keypoints that are surface vertices."""
        return np.flatnonzero(self.vertex >= 0)

    @cached_property
    def _joint_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, 2) joints and (K, 2) weights of each row of `joint_weights`: a keypoint mixes
        at most two joints (one, or the midpoint of two; `build_landmarks`)."""
        joints = np.argsort(self.joint_weights == 0, axis=1, kind="stable")[:, :2]
        return joints, np.take_along_axis(self.joint_weights, joints, axis=1)

    def joint_points(self, heads: np.ndarray) -> np.ndarray:
        """(…, K, 3) ``joint_weights @ heads`` of joint positions (…, J, 3), as two gathers:
        the weights (1, 0.5, 0) make every product exact, so this equals the matrix product
        to the bit at a fraction of the cost (the fit evaluates it for every Jacobian)."""
        j, w = self._joint_pairs
        return w[:, :1] * heads[..., j[:, 0], :] + w[:, 1:] * heads[..., j[:, 1], :]

    def positions(
        self, points: np.ndarray, skin: Skin, bind_world: np.ndarray, posed_world: np.ndarray
    ) -> np.ndarray:
        """(…, K, 3) posed world positions of every keypoint (rest when posed = bind);
        `posed_world` (…, J, 4, 4) may carry batch dimensions."""
        out = self.joint_points(posed_world[..., :3, 3])
        rows = self.vertex_rows
        vid = self.vertex[rows]
        sub = Skin(indices=skin.indices[vid], weights=skin.weights[vid])
        out[..., rows, :] += skin_points(points[vid], sub, bind_world, posed_world)
        return out


def _pick_vertices(points: np.ndarray, labels: np.ndarray) -> dict[str, int]:
    """Surface keypoint vertices on a rest body (V, 3) with part `labels` (V,)."""
    head = np.flatnonzero(labels == PART_INDEX["head"])
    hp = points[head]
    picks: dict[str, int] = {}
    nose = head[np.argmax(hp[:, 2])]  # the nose tip sticks out furthest forward
    picks["nose"] = int(nose)
    picks["head_top"] = int(head[np.argmax(hp[:, 1])])
    ny = points[nose, 1]
    # ears: the widest head points between just below the nose and the brow
    band = (hp[:, 1] > ny - 0.03) & (hp[:, 1] < ny + 0.06)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        cand = head[band]
        picks[f"{side}_ear"] = int(cand[np.argmax(sign * points[cand, 0])])
    ear_l, ear_r = points[picks["left_ear"]], points[picks["right_ear"]]
    eye_y = 0.5 * (ear_l[1] + ear_r[1])
    half = 0.5 * (ear_l[0] - ear_r[0]) * EYE_SPREAD
    for side, sign in (("left", 1.0), ("right", -1.0)):
        near = (np.abs(hp[:, 0] - sign * half) < EYE_WINDOW) & (
            np.abs(hp[:, 1] - eye_y) < EYE_WINDOW
        )
        cand = head[near]
        picks[f"{side}_eye"] = int(cand[np.argmax(points[cand, 2])])  # on the front surface
    for side, part in (("left", "leg_l"), ("right", "leg_r")):
        leg = np.flatnonzero(labels == PART_INDEX[part])
        sole = leg[points[leg, 1] < SOLE_BAND]
        picks[f"{side}_heel"] = int(sole[np.argmin(points[sole, 2])])
        picks[f"{side}_toe"] = int(sole[np.argmax(points[sole, 2])])
    return picks


def build_landmarks(names: tuple[str, ...], points: np.ndarray, labels: np.ndarray) -> Landmarks:
    """The keypoint → template mapping for a rig with joint `names` and a rest body."""
    k, j = len(KEYPOINT_NAMES), len(names)
    weights = np.zeros((k, j))
    vertex = np.full(k, -1, dtype=np.int64)
    for kp, joint in JOINT_KEYPOINTS.items():
        weights[INDEX[kp], names.index(joint)] = 1.0
    for kp, (a, b) in MIDPOINT_KEYPOINTS.items():
        weights[INDEX[kp]] = 0.5 * (weights[INDEX[a]] + weights[INDEX[b]])
    for kp, v in _pick_vertices(np.asarray(points, np.float64), np.asarray(labels)).items():
        vertex[INDEX[kp]] = v
    missing = [n for i, n in enumerate(KEYPOINT_NAMES) if vertex[i] < 0 and not weights[i].any()]
    if missing:
        raise ValueError(f"keypoints without a template landmark: {missing}")
    weights.setflags(write=False)
    vertex.setflags(write=False)
    return Landmarks(weights, vertex)


def default_body_landmarks(template) -> Landmarks:
    """The mapping on `template`'s default body (vertex picks are shape-independent ids)."""
    body = template.shape()
    return build_landmarks(template.names, body.points, body.part_labels)


@cache
def template_landmarks() -> Landmarks:
    """The mapping on the default template body (`default_body_landmarks`)."""
    from exporter.body.template import load_template

    return default_body_landmarks(load_template())
