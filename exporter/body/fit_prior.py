"""Pose and shape parametrisation of the fit, with its priors, joint limits and limb capsules.

A pose is a vector of rotation-vector components in joint rest frames (the `posed_locals`
convention). Groups share one rotation among several joints (the three spine joints bend
together, neck and head turn together) so the few 2D keypoints do not have to pin down each
vertebra. Joint limits are box bounds on the components (the optimizer keeps them); the
pose prior pulls every group towards the natural rest pose (the template's relaxed A-pose)
with a per-group stiffness. Elbows and knees are hinges about their bone's local X
(positive = flexion on this rig) with a small sideways play about Z; their twist about the
bone (Y) does not move any keypoint and stays at rest. Hands, fingers and toes stay at rest.

Interpenetration: limbs and the torso are capsules along their bones with radii measured on
the shaped body; a penalty grows with the depth by which a limb capsule enters another.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.macros import ShapeParams
from exporter.geometry import segment_distance


@dataclass(frozen=True)
class PoseGroup:
    """Joints sharing one rotation (split evenly), its rest-frame axes, bounds and stiffness."""

    joints: tuple[str, ...]
    axes: tuple[int, ...]  # rotation-vector components used (0 = X, 1 = Y along bone, 2 = Z)
    low: tuple[float, ...]  # radians, per axis
    high: tuple[float, ...]
    sigma: float  # prior standard deviation (radians) around the rest pose


def _sym(joint: str, axes, low, high, sigma) -> tuple[PoseGroup, PoseGroup]:
    return tuple(PoseGroup((f"{joint}_{s}",), axes, low, high, sigma) for s in ("l", "r"))


POSE_GROUPS: tuple[PoseGroup, ...] = (
    PoseGroup(("pelvis",), (0, 1, 2), (-0.8, -0.8, -0.6), (0.8, 0.8, 0.6), 0.25),
    PoseGroup(("spine_01", "spine_02", "spine_03"), (0, 1, 2), (-0.9,) * 3, (0.9,) * 3, 0.3),
    PoseGroup(("neck_01", "head"), (0, 1, 2), (-0.9, -1.2, -0.7), (0.9, 1.2, 0.7), 0.35),
    *_sym("clavicle", (0, 2), (-0.35, -0.35), (0.35, 0.35), 0.12),
    *_sym("upperarm", (0, 1, 2), (-2.8, -1.6, -2.8), (2.8, 1.6, 2.8), 0.9),
    *_sym("lowerarm", (0, 2), (-0.8, -0.3), (2.4, 0.3), 0.8),
    # hip: flexion (-X) up to about 115°, extension (+X) to about 30° as in a long stride
    *_sym("thigh", (0, 1, 2), (-2.0, -0.9, -1.2), (0.55, 0.9, 1.2), 0.5),
    *_sym("calf", (0, 2), (-0.1, -0.15), (2.5, 0.15), 0.6),
    *_sym("foot", (0, 1, 2), (-0.8, -0.5, -0.5), (0.8, 0.5, 0.5), 0.35),
)

#: Shape sliders the fit moves and their bounds: a plausible adult range (height 0.2 … 0.8
#: is about 1.45 … 1.95 m at default elsewhere, age 0.375 … 0.75 is about 19 … 57 years;
#: the data's full ranges go from babies to giants, far beyond what a photo can resolve).
SHAPE_BOUNDS: dict[str, tuple[float, float]] = {
    "gender": (0.0, 1.0),
    "age": (0.375, 0.75),
    "muscle": (0.3, 0.7),
    "weight": (0.15, 0.85),
    "height": (0.2, 0.8),
    "proportions": (0.0, 1.0),
}
SHAPE_NAMES: tuple[str, ...] = tuple(SHAPE_BOUNDS)
#: Prior standard deviation of each slider around the average adult (0.5).
SHAPE_SIGMA = 0.25


@dataclass(frozen=True)
class PoseLayout:
    """Where each group's components sit in the pose vector, for a rig with joint `names`."""

    names: tuple[str, ...]
    slots: tuple[tuple[int, int], ...]  # (start, stop) of each group in the pose vector
    joints: tuple[np.ndarray, ...]  # joint indices of each group
    axes: tuple[tuple[int, ...], ...]
    low: np.ndarray
    high: np.ndarray
    sigma: np.ndarray  # per component

    @property
    def size(self) -> int:
        return len(self.low)

    def rotations(self, pose: np.ndarray) -> np.ndarray:
        """(…, J, 3, 3) joint rotations of pose vectors `pose` (…, P) (rest = identity)."""
        pose = np.asarray(pose, dtype=np.float64)
        rotvecs = np.zeros((*pose.shape[:-1], len(self.names), 3))
        for (a, b), joints, axes in zip(self.slots, self.joints, self.axes, strict=True):
            v = np.zeros((*pose.shape[:-1], 3))
            v[..., list(axes)] = pose[..., a:b]
            rotvecs[..., joints, :] = v[..., None, :] / len(joints)
        flat = Rotation.from_rotvec(rotvecs.reshape(-1, 3)).as_matrix()
        return flat.reshape(*rotvecs.shape, 3)


def pose_layout(names: tuple[str, ...]) -> PoseLayout:
    """The pose vector layout of `POSE_GROUPS` on a rig with joint `names`."""
    slots, joints, axes, low, high, sigma = [], [], [], [], [], []
    start = 0
    for g in POSE_GROUPS:
        n = len(g.axes)
        slots.append((start, start + n))
        joints.append(np.array([names.index(j) for j in g.joints]))
        axes.append(g.axes)
        low += g.low
        high += g.high
        sigma += [g.sigma] * n
        start += n
    return PoseLayout(
        names, tuple(slots), tuple(joints), tuple(axes), np.array(low), np.array(high),
        np.array(sigma),
    )  # fmt: skip


def shape_vector(params: ShapeParams) -> np.ndarray:
    return np.array([getattr(params, n) for n in SHAPE_NAMES])


def shape_params(vector: np.ndarray) -> ShapeParams:
    return ShapeParams(
        **{n: float(np.clip(v, 0.0, 1.0)) for n, v in zip(SHAPE_NAMES, vector, strict=True)}
    )


# ---------------------------------------------------------------------------- capsules

#: Limb capsules (bone head joint → tail joint) and the part of the segment that may not
#: enter the other capsule (fractions along the bone: the shoulder and hip ends touch the
#: torso and each other by construction).
LIMBS: dict[str, tuple[str, str, float, float]] = {
    "upperarm_l": ("upperarm_l", "lowerarm_l", 0.45, 1.0),
    "upperarm_r": ("upperarm_r", "lowerarm_r", 0.45, 1.0),
    "lowerarm_l": ("lowerarm_l", "hand_l", 0.0, 1.0),
    "lowerarm_r": ("lowerarm_r", "hand_r", 0.0, 1.0),
    "thigh_l": ("thigh_l", "calf_l", 0.35, 1.0),
    "thigh_r": ("thigh_r", "calf_r", 0.35, 1.0),
    "calf_l": ("calf_l", "foot_l", 0.0, 1.0),
    "calf_r": ("calf_r", "foot_r", 0.0, 1.0),
}
TORSO_CAPSULE = ("pelvis", "neck_01")
#: (limb, other) pairs that may not interpenetrate; "torso" is the spine capsule.
PAIRS: tuple[tuple[str, str], ...] = (
    ("upperarm_l", "torso"),
    ("upperarm_r", "torso"),
    ("lowerarm_l", "torso"),
    ("lowerarm_r", "torso"),
    ("lowerarm_l", "lowerarm_r"),
    ("lowerarm_l", "upperarm_r"),
    ("lowerarm_r", "upperarm_l"),
    ("thigh_l", "thigh_r"),
    ("calf_l", "calf_r"),
    ("calf_l", "thigh_r"),
    ("calf_r", "thigh_l"),
)
SAMPLES = np.linspace(0.0, 1.0, 6)


@dataclass(frozen=True)
class Capsules:
    """Capsule endpoints (joint indices) and radii (m) of the limbs and the torso."""

    names: tuple[str, ...]  # limb names, then "torso"
    head: np.ndarray  # (C,) joint index of each capsule's start
    tail: np.ndarray  # (C,) joint index of its end
    radius: np.ndarray  # (C,) metres
    span: np.ndarray  # (C, 2) fraction range of the segment that is tested


def capsules(body) -> Capsules:
    """Capsules of a shaped rest `Body`: radius = a low percentile of the vertex distances of
    the bone's own vertices to its segment (so the capsule stays inside the flesh), shrunk so
    no pair already overlaps in the rest pose."""
    names = (*LIMBS, "torso")
    ends = [(LIMBS[n][0], LIMBS[n][1]) for n in LIMBS] + [TORSO_CAPSULE]
    head = np.array([body.names.index(a) for a, _ in ends])
    tail = np.array([body.names.index(b) for _, b in ends])
    span = np.array([LIMBS[n][2:] for n in LIMBS] + [(0.0, 1.0)])
    dominant = body.skin.indices[:, 0]
    radius = np.empty(len(names))
    spine = [body.names.index(n) for n in ("pelvis", "spine_01", "spine_02", "spine_03")]
    for c, n in enumerate(names):
        own = np.isin(dominant, spine) if n == "torso" else dominant == head[c]
        d = segment_distance(body.points[own], body.heads[head[c]], body.heads[tail[c]])
        radius[c] = np.percentile(d, 25 if n == "torso" else 30)
    rest = np.asarray(body.rest_world)
    depth = penetration(Capsules(names, head, tail, radius, span), rest, per_pair=True)
    for (i, j), pen in zip(pair_index(names), depth, strict=True):
        if pen > 0:  # shrink both radii so the rest pose is free of contact
            scale = (radius[i] + radius[j] - pen) / (radius[i] + radius[j]) * 0.97
            radius[i] *= scale
            radius[j] *= scale
    return Capsules(names, head, tail, radius, span)


def pair_index(names: tuple[str, ...]) -> list[tuple[int, int]]:
    return [(names.index(a), names.index(b)) for a, b in PAIRS]


def penetration(caps: Capsules, world: np.ndarray, per_pair: bool = False) -> np.ndarray:
    """Penetration depth (m) of sample points along each limb into the other capsule.

    `world` (…, J, 4, 4); returns (…, pairs × samples) depths (0 when apart), or with
    `per_pair` the (…, pairs) maximum.
    """
    pos = world[..., :3, 3]
    a, b = pos[..., caps.head, :], pos[..., caps.tail, :]
    pairs = np.array(pair_index(caps.names))
    i, j = pairs[:, 0], pairs[:, 1]
    lo, hi = caps.span[i, 0], caps.span[i, 1]
    t = lo[:, None] + (hi - lo)[:, None] * SAMPLES[None]  # (P, S)
    ai, bi = a[..., i, None, :], b[..., i, None, :]
    pts = ai + t[..., None] * (bi - ai)  # (…, P, S, 3)
    d = segment_distance(pts, a[..., j, None, :], b[..., j, None, :])
    pen = np.maximum(0.0, (caps.radius[i] + caps.radius[j])[:, None] - d)
    return pen.max(-1) if per_pair else pen.reshape(*pen.shape[:-2], -1)


# ---------------------------------------------------------------------------- camera and body

#: Soft limits of the camera prior (degrees). Inside them a weak quadratic pull (standard
#: deviation `*_SIGMA`); beyond them a hinge that costs as much as a keypoint off by about
#: 1 % of the person's height per `*_STEEP` degrees, so only strong keypoint evidence can
#: push past.
FOV_RANGE_DEG = (15.0, 50.0)
FOV_STEEP_DEG = 2.0
FOCAL_LOG_SIGMA = 0.35  # std of log(focal / preferred focal) inside the range
PITCH_LIMIT_DEG = 12.0  # camera roughly level with the body (eye-height photographs)
PITCH_SIGMA_DEG = 8.0
PITCH_STEEP_DEG = 1.0
#: Body uprightness: the pelvis and chest frames' up axes against world up.
UPRIGHT_JOINTS = ("pelvis", "spine_03")
UPRIGHT_LIMIT_DEG = (12.0, 20.0)  # pelvis, chest (the spine bends more than the hips tilt)
UPRIGHT_STEEP_DEG = 1.0
#: Soft standard deviation of each joint's lean inside its limit (None: the pose prior only):
#: the pelvis carries the whole body, the chest's own bend is the spine group's business.
UPRIGHT_SIGMA_DEG: tuple[float | None, ...] = (10.0, None)


def _hinge(angle_deg: np.ndarray, limit: float, steep: float) -> np.ndarray:
    return np.maximum(0.0, np.abs(angle_deg) - limit) / steep


def camera_prior(log_focal: np.ndarray, pitch: np.ndarray, fov_deg: np.ndarray) -> np.ndarray:
    """(…, 4) residuals of the camera prior.

    `log_focal` (…,) log of focal / preferred focal, `pitch` (…,) camera pitch (radians, see
    `fit_camera.camera_pitch`), `fov_deg` (…,) vertical field of view. Wide angles (the
    perspective of a camera a few body-widths away) are strongly discouraged, long lenses
    weakly preferred; the camera stays near the body's eye-height plane.
    """
    lo, hi = FOV_RANGE_DEG
    pd = np.degrees(pitch)
    return np.stack(
        [
            log_focal / FOCAL_LOG_SIGMA,
            np.maximum(0.0, fov_deg - hi) / FOV_STEEP_DEG + np.maximum(0.0, lo - fov_deg) / 5.0,
            pd / PITCH_SIGMA_DEG,
            _hinge(pd, PITCH_LIMIT_DEG, PITCH_STEEP_DEG),
        ],
        axis=-1,
    )


def upright_prior(world: np.ndarray, rest_world: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(…, len(joints)) hinge residuals keeping the posed frames of `joints` upright.

    `world` (…, J, 4, 4) posed, `rest_world` (J, 4, 4) or (…, J, 4, 4); each joint's
    rest-to-posed rotation carries world up to u, and u's angle from world up beyond the
    joint's limit costs (the pose prior already pulls gently towards the upright rest pose
    inside the limit).
    """
    out = []
    for k, j in enumerate(joints):
        u = (world[..., j, :3, :3] @ np.swapaxes(rest_world[..., j, :3, :3], -1, -2))[..., :, 1]
        angle = np.degrees(np.arctan2(np.sqrt(u[..., 0] ** 2 + u[..., 2] ** 2), u[..., 1]))
        out.append(_hinge(angle, UPRIGHT_LIMIT_DEG[k], UPRIGHT_STEEP_DEG))
        sigma = UPRIGHT_SIGMA_DEG[k]
        if sigma:  # smooth pull towards upright (horizontal components of u)
            s = np.sin(np.radians(sigma))
            out += [u[..., 0] / s, u[..., 2] / s]
    return np.stack(out, axis=-1)


#: The torso's up axes (pelvis, chest) out of the image plane: beyond this the camera looks
#: down on (or up at) the body, the view in which a front/back reconstruction turns into a
#: slanted slab.
TILT_LIMIT_DEG = 15.0
TILT_STEEP_DEG = 2.0


def tilt_prior(
    cam_rot: np.ndarray, world: np.ndarray, rest_world: np.ndarray, joints: np.ndarray
) -> np.ndarray:
    """(…, len(joints)) hinge residuals on the tilt of the posed up axes of `joints` out of
    the image plane of camera_from_world rotations `cam_rot` (…, 3, 3)."""
    r = world[..., joints, :3, :3] @ np.swapaxes(rest_world[..., joints, :3, :3], -1, -2)
    u = r[..., :, 1]  # (…, n, 3) posed up axes
    d = (u @ cam_rot[..., 2, :, None])[..., 0]
    tilt = np.degrees(np.arcsin(np.clip(d, -1.0, 1.0)))
    return _hinge(tilt, TILT_LIMIT_DEG, TILT_STEEP_DEG)


#: A torso drawn as a line (a stick figure) shows no turn: its close shoulders and hips are
#: how it is drawn, not a side view. Its pelvis' and chest's left-right axes are then held
#: within this of the image plane (else the fit turns the body to narrow its shoulders).
TURN_LIMIT_DEG = 10.0


def turn_prior(
    cam_rot: np.ndarray, world: np.ndarray, rest_world: np.ndarray, joints: np.ndarray
) -> np.ndarray:
    """(…, len(joints)) hinge residuals on the turn of the posed left-right axes of `joints`
    out of the image plane of camera_from_world rotations `cam_rot` (…, 3, 3)."""
    r = world[..., joints, :3, :3] @ np.swapaxes(rest_world[..., joints, :3, :3], -1, -2)
    side = r[..., :, 0]  # (…, n, 3) posed left-right axes (world X at rest)
    d = (side @ cam_rot[..., 2, :, None])[..., 0]
    turn = np.degrees(np.arcsin(np.clip(d, -1.0, 1.0)))
    return _hinge(turn, TURN_LIMIT_DEG, TILT_STEEP_DEG)


#: Leg directions out of the image plane (from joint pair(s), to joint pair(s), limit in
#: degrees). Folding the legs towards or away from the camera shortens them in the picture,
#: which is how a drawing's short legs would be "explained" by an adult template; a standing
#: or walking person's legs average to near the image plane (a stride's legs cancel), and
#: single segments rarely point far into depth (a stride's trailing shin does most).
LEG_SEGMENTS: tuple[tuple[tuple[str, ...], tuple[str, ...], float], ...] = (
    (("thigh_l", "thigh_r"), ("foot_l", "foot_r"), 15.0),
    (("thigh_l",), ("calf_l",), 30.0),
    (("thigh_r",), ("calf_r",), 30.0),
    (("calf_l",), ("foot_l",), 65.0),
    (("calf_r",), ("foot_r",), 65.0),
)
STANCE_STEEP_DEG = 2.0
#: Knee folds seen in depth: the difference of the thigh's and the shin's signed angles out
#: of the image plane (a stride's trailing leg folds about 40°, a crouch towards the
#: camera, which shortens the legs in the picture, 70° and more).
KNEE_FOLD_LIMIT_DEG = 45.0
KNEE_FOLD = (("thigh_l", "calf_l", "foot_l"), ("thigh_r", "calf_r", "foot_r"))


@dataclass(frozen=True)
class Legs:
    """`LEG_SEGMENTS` and `KNEE_FOLD` of a rig as one linear map from joint positions to
    the leg directions: rows of `mix` (D, J) give the segments (mean of the `from` joints →
    mean of the `to` joints), then each fold's thigh and shin."""

    mix: np.ndarray  # (segments + 2 * folds, J)
    limits: np.ndarray  # (segments,) degrees


def leg_segments(names: tuple[str, ...]) -> Legs:
    """`LEG_SEGMENTS` and `KNEE_FOLD` as a `Legs` map of a rig with joint `names`."""
    rows = []

    def row(frm, to):
        r = np.zeros(len(names))
        for n in to:
            r[names.index(n)] += 1.0 / len(to)
        for n in frm:
            r[names.index(n)] -= 1.0 / len(frm)
        return r

    rows = [row(a, b) for a, b, _ in LEG_SEGMENTS]
    for hip, knee, ankle in KNEE_FOLD:
        rows += [row((hip,), (knee,)), row((knee,), (ankle,))]
    return Legs(np.array(rows), np.array([lim for _, _, lim in LEG_SEGMENTS]))


def _depth_angle(cam_rot: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Signed angles (degrees) of world vectors d (…, D, 3) out of the image plane of
    camera_from_world rotations (…, 3, 3)."""
    z = (d @ cam_rot[..., 2, :, None])[..., 0]  # camera z of each direction
    n = np.maximum(np.linalg.norm(d, axis=-1), 1e-9)  # rotations keep lengths
    return np.degrees(np.arcsin(np.clip(z / n, -1.0, 1.0)))


def stance_prior(cam_rot: np.ndarray, world: np.ndarray, legs: Legs) -> np.ndarray:
    """(…, segments + folds) hinge residuals on the out-of-image-plane angles of the leg
    segments (mean of the `from` joints → mean of the `to` joints) and on the knee folds in
    depth; `legs` from `leg_segments`."""
    angle = _depth_angle(cam_rot, legs.mix @ world[..., :3, 3])
    k = len(legs.limits)
    seg = np.maximum(0.0, np.abs(angle[..., :k]) - legs.limits) / STANCE_STEEP_DEG
    fold = angle[..., k::2] - angle[..., k + 1 :: 2]
    return np.concatenate([seg, _hinge(fold, KNEE_FOLD_LIMIT_DEG, STANCE_STEEP_DEG)], axis=-1)


def body_lean(world: np.ndarray, rest_world: np.ndarray, joint: int) -> float:
    """Angle (degrees) of a posed joint frame's up axis from world up."""
    u = (world[joint, :3, :3] @ rest_world[joint, :3, :3].T)[:, 1]
    return float(np.degrees(np.arctan2(np.hypot(u[0], u[2]), u[1])))
