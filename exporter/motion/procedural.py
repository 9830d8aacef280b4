"""Built-in clips made by the project: a parametric gait (`walk`, `run`), a `jump` and an `idle`.

Each clip is one cycle, sampled so that its last frame equals its first. The upper body and
the rough leg angles are joint-angle curves on a canonical T-pose skeleton (the UE-mannequin
joint set, identity rest frames, facing +Z), retargeted like any source. The feet are then
placed explicitly: planted while in stance (flat, then rolling over the ball), a smooth arc in
swing; the hip height is chosen so that the target's legs reach, and two-bone IK bends the
knees. So stance feet do not slide, on any body shape.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics
from exporter.character import Clip, Skeleton
from exporter.errors import UsageError
from exporter.motion import bake
from exporter.motion.contact import two_bone_ik
from exporter.motion.dialects import JointMap
from exporter.motion.retarget import SourceWorld, retarget_rotations
from exporter.motion.rotations import to_matrix4

BUILTIN_CLIPS: tuple[str, ...] = ("run", "walk", "jump", "idle")
G = 9.81

# Canonical source skeleton: (name, parent, offset in metres); +X is the character's left.
_CANON: tuple[tuple[str, str | None, tuple[float, float, float]], ...] = (
    ("pelvis", None, (0.0, 0.97, 0.0)),
    ("spine_01", "pelvis", (0.0, 0.10, 0.0)),
    ("spine_02", "spine_01", (0.0, 0.12, 0.0)),
    ("spine_03", "spine_02", (0.0, 0.14, 0.0)),
    ("neck_01", "spine_03", (0.0, 0.16, 0.0)),
    ("head", "neck_01", (0.0, 0.10, 0.0)),
    ("clavicle_l", "spine_03", (0.03, 0.12, 0.0)),
    ("upperarm_l", "clavicle_l", (0.15, 0.0, 0.0)),
    ("lowerarm_l", "upperarm_l", (0.28, 0.0, 0.0)),
    ("hand_l", "lowerarm_l", (0.26, 0.0, 0.0)),
    ("clavicle_r", "spine_03", (-0.03, 0.12, 0.0)),
    ("upperarm_r", "clavicle_r", (-0.15, 0.0, 0.0)),
    ("lowerarm_r", "upperarm_r", (-0.28, 0.0, 0.0)),
    ("hand_r", "lowerarm_r", (-0.26, 0.0, 0.0)),
    ("thigh_l", "pelvis", (0.09, -0.05, 0.0)),
    ("calf_l", "thigh_l", (0.0, -0.43, 0.0)),
    ("foot_l", "calf_l", (0.0, -0.42, 0.0)),
    ("ball_l", "foot_l", (0.0, -0.05, 0.13)),
    ("thigh_r", "pelvis", (-0.09, -0.05, 0.0)),
    ("calf_r", "thigh_r", (0.0, -0.43, 0.0)),
    ("foot_r", "calf_r", (0.0, -0.42, 0.0)),
    ("ball_r", "foot_r", (0.0, -0.05, 0.13)),
)
_END_SITES = {"head": (0.0, 0.2, 0.0), "hand_l": (0.18, 0.0, 0.0), "hand_r": (-0.18, 0.0, 0.0)}


@dataclass(frozen=True)
class Gait:
    """Parameters of a cyclic gait (angles in degrees, lengths in metres, times in seconds)."""

    cycle: float
    speed: float
    flat_end: float  # phase where the heel lifts (stance starts at phase 0 = heel strike)
    toe_off: float  # phase where the toe leaves the ground
    clearance: float  # swing height of the ankle
    toe_pitch: float  # foot pitch at toe-off
    bob: float  # pelvis vertical amplitude
    lean: float  # trunk forward lean
    hip_amp: float  # rough hip flexion amplitude (sets the knee plane)
    knee_base: float
    arm_swing: float
    elbow: float
    pelvis_yaw: float
    pelvis_roll: float
    lift_shape: float  # exponent of the swing height curve (< 1: the foot lifts quickly)
    height: float  # pelvis height as a fraction of standing, where the legs allow


WALK = Gait(
    cycle=1.1,
    speed=1.15,
    flat_end=0.35,
    toe_off=0.62,
    clearance=0.10,
    toe_pitch=30.0,
    bob=0.02,
    lean=4.0,
    hip_amp=25.0,
    knee_base=12.0,
    arm_swing=18.0,
    elbow=20.0,
    pelvis_yaw=5.0,
    pelvis_roll=3.0,
    lift_shape=0.8,
    height=0.98,
)
RUN = Gait(
    cycle=0.7,
    speed=3.2,
    flat_end=0.20,
    toe_off=0.36,
    clearance=0.42,
    toe_pitch=45.0,
    bob=0.035,
    lean=12.0,
    hip_amp=40.0,
    knee_base=35.0,
    arm_swing=38.0,
    elbow=88.0,
    pelvis_yaw=8.0,
    pelvis_roll=4.0,
    lift_shape=0.7,
    height=0.94,
)


def _rx(a):
    a = np.asarray(a, dtype=np.float64)
    return (
        Rotation.from_euler("x", np.radians(a.reshape(-1, 1))).as_matrix().reshape(*a.shape, 3, 3)
    )


def _ry(a):
    a = np.asarray(a, dtype=np.float64)
    return (
        Rotation.from_euler("y", np.radians(a.reshape(-1, 1))).as_matrix().reshape(*a.shape, 3, 3)
    )


def _rz(a):
    a = np.asarray(a, dtype=np.float64)
    return (
        Rotation.from_euler("z", np.radians(a.reshape(-1, 1))).as_matrix().reshape(*a.shape, 3, 3)
    )


def _smooth(s):
    s = np.clip(s, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


class _Canon:
    """The canonical source skeleton, with its feet pitched like the target's."""

    def __init__(self, skeleton: Skeleton) -> None:
        names = [c[0] for c in _CANON]
        self.names = tuple(names)
        self.index = {n: i for i, n in enumerate(names)}
        self.parents = np.array([-1 if p is None else names.index(p) for _, p, _ in _CANON])
        off = np.array([o for _, _, o in _CANON], dtype=np.float64)
        rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
        ti = {n: i for i, n in enumerate(skeleton.names)}
        for s in ("l", "r"):
            if f"ball_{s}" in ti:
                d = rest[ti[f"ball_{s}"], :3, 3] - rest[ti[f"foot_{s}"], :3, 3]
                pitch = np.degrees(np.arctan2(-d[1], np.hypot(d[0], d[2])))
                if 0.0 <= pitch <= 45.0:  # a standing foot: use the target's foot pitch
                    off[self.index[f"ball_{s}"]] = 0.14 * np.array(
                        [0.0, -np.sin(np.radians(pitch)), np.cos(np.radians(pitch))]
                    )
        self.offsets = off
        ends = np.full((len(names), 3), np.nan)
        for n, e in _END_SITES.items():
            ends[self.index[n]] = e
        self.end_sites = ends
        self.jmap = JointMap("procedural", dict(self.index))

    def world(self, local_rot: np.ndarray, pelvis_pos: np.ndarray) -> SourceWorld:
        """SourceWorld from local rotations (T, J, 3, 3); foot locals are world pitches."""
        t = local_rot.shape[0]
        trans = np.broadcast_to(self.offsets, (t, *self.offsets.shape)).copy()
        trans[:, 0] = pelvis_pos
        world = forward_kinematics(self.parents, to_matrix4(local_rot, trans))
        rest = forward_kinematics(
            self.parents, to_matrix4(np.broadcast_to(np.eye(3), local_rot.shape[1:]), self.offsets)
        )
        return SourceWorld(self.names, self.parents, world, rest, self.end_sites)


def _frames(cycle: float, fps: float) -> tuple[np.ndarray, float]:
    n = max(8, round(cycle * fps))
    return np.arange(n + 1) / fps, n / fps


def _upper_body(canon: _Canon, t_count: int) -> np.ndarray:
    rot = np.broadcast_to(np.eye(3), (t_count, len(canon.names), 3, 3)).copy()
    return rot


def _set(rot, canon, name, mats):
    rot[:, canon.index[name]] = mats


def _arms(rot, canon, swing_l, swing_r, elbow_l, elbow_r, adduct=78.0):
    for s, swing, elbow, sign in (("l", swing_l, elbow_l, 1.0), ("r", swing_r, elbow_r, -1.0)):
        _set(rot, canon, f"upperarm_{s}", _rx(-swing) @ _rz(-sign * adduct))
        _set(rot, canon, f"lowerarm_{s}", _ry(-sign * elbow))
        _set(rot, canon, f"hand_{s}", _rz(np.zeros_like(swing)))


def _solve_legs(
    world_rot: np.ndarray,
    pelvis: np.ndarray,
    goals: dict[str, np.ndarray],
    skeleton: Skeleton,
) -> np.ndarray:
    """Two-bone IK of both legs onto ankle goals; foot world rotations kept."""
    idx = {n: k for k, n in enumerate(skeleton.names)}
    world_rot = world_rot.copy()
    local_t = skeleton.rest_local[:, :3, 3]
    for s, goal in goals.items():
        th, ca, ft = idx[f"thigh_{s}"], idx[f"calf_{s}"], idx[f"foot_{s}"]
        p = int(skeleton.parents[th])
        # Positions from pelvis (assumes thigh's parent is the pelvis, as in the rig).
        hip = pelvis + np.einsum("tij,j->ti", world_rot[:, p], local_t[th])
        knee = hip + np.einsum("tij,j->ti", world_rot[:, th], local_t[ca])
        ankle = knee + np.einsum("tij,j->ti", world_rot[:, ca], local_t[ft])
        bend = np.einsum("tij,j->ti", world_rot[:, p], [1.0, 0.0, 0.0])
        dth, dca = two_bone_ik(hip, knee, ankle, goal, bend)
        world_rot[:, th] = dth @ world_rot[:, th]
        world_rot[:, ca] = dth @ dca @ world_rot[:, ca]
    return world_rot


def _hip_offsets(world_rot, skeleton):
    """Thigh joint positions relative to the pelvis joint (T, 3) per side, and hip-centre
    offset of the rest pose in the pelvis frame."""
    idx = {n: k for k, n in enumerate(skeleton.names)}
    pel = idx["pelvis"]
    lt = skeleton.rest_local[:, :3, 3]
    out = {}
    for s in ("l", "r"):
        out[s] = np.einsum("tij,j->ti", world_rot[:, pel], lt[idx[f"thigh_{s}"]])
    return out


def _leg_geometry(skeleton: Skeleton):
    idx = {n: k for k, n in enumerate(skeleton.names)}
    lt = skeleton.rest_local[:, :3, 3]
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    reach = min(
        np.linalg.norm(lt[idx[f"calf_{s}"]]) + np.linalg.norm(lt[idx[f"foot_{s}"]]) for s in "lr"
    )
    ankle_level = min(rest[idx[f"foot_{s}"], 1, 3] for s in "lr")
    half_width = 0.5 * abs(rest[idx["thigh_l"], 0, 3] - rest[idx["thigh_r"], 0, 3])
    return idx, lt, reach, ankle_level, half_width


REFERENCE_LEG = 0.80  # metres, thigh + shin of the default template the gaits are tuned on


def _scaled(g: Gait, skeleton: Skeleton) -> Gait:
    """Froude-similar gait for this body: lengths scale with the leg, times with its root."""
    r = bake.leg_length(skeleton) / REFERENCE_LEG
    return replace(
        g,
        cycle=g.cycle * np.sqrt(r),
        speed=g.speed * np.sqrt(r),
        clearance=max(g.clearance * r, 0.08),  # clear the floor on any body
        bob=g.bob * r,
    )


def _gait(name: str, g: Gait, skeleton: Skeleton, fps: float) -> tuple[Clip, np.ndarray]:
    canon = _Canon(skeleton)
    g = _scaled(g, skeleton)
    t, cycle = _frames(g.cycle, fps)
    speed = g.speed * cycle / g.cycle  # keep the stride when the cycle is rounded to frames
    tc = len(t)
    ph = {"l": (t / cycle) % 1.0, "r": (t / cycle + 0.5) % 1.0}
    cos_l = np.cos(2 * np.pi * t / cycle)
    rot = _upper_body(canon, tc)
    yaw = -g.pelvis_yaw * cos_l
    roll = g.pelvis_roll * np.sin(2 * np.pi * (2 * t / cycle))
    _set(rot, canon, "pelvis", _ry(yaw) @ _rz(roll) @ _rx(0.3 * g.lean * np.ones(tc)))
    _set(rot, canon, "spine_01", _rx(0.4 * g.lean * np.ones(tc)))
    _set(rot, canon, "spine_02", _ry(-0.6 * yaw) @ _rx(0.3 * g.lean * np.ones(tc)))
    _set(rot, canon, "spine_03", _ry(-0.6 * yaw))
    _set(rot, canon, "neck_01", _rx(-0.6 * g.lean * np.ones(tc)))
    _set(rot, canon, "head", _ry(0.2 * yaw) @ _rx(-0.4 * g.lean * np.ones(tc)))
    swing_l = -g.arm_swing * cos_l
    elbow_l = g.elbow + 0.25 * g.elbow * np.maximum(0, -cos_l)
    elbow_r = g.elbow + 0.25 * g.elbow * np.maximum(0, cos_l)
    _arms(rot, canon, swing_l, -swing_l, elbow_l, elbow_r)
    pitch = {}
    for s in ("l", "r"):
        p = ph[s]
        swing = p >= g.toe_off
        hip = g.hip_amp * np.cos(2 * np.pi * p) + 0.15 * g.hip_amp
        knee = g.knee_base + 40.0 * np.sin(np.pi * np.clip((p - g.toe_off) / (1 - g.toe_off), 0, 1))
        _set(rot, canon, f"thigh_{s}", _rx(-hip))
        _set(rot, canon, f"calf_{s}", _rx(knee))
        roll_s = np.clip((p - g.flat_end) / (g.toe_off - g.flat_end), 0, 1)
        sw = np.clip((p - g.toe_off) / (1 - g.toe_off), 0, 1)
        pitch[s] = np.where(swing, g.toe_pitch * (1 - _smooth(sw)), g.toe_pitch * _smooth(roll_s))
    # Foot locals: world pitch only (undo the leg chain), heading follows the pelvis yaw.
    for s in ("l", "r"):
        chain = (
            rot[:, canon.index["pelvis"]]
            @ rot[:, canon.index[f"thigh_{s}"]]
            @ rot[:, canon.index[f"calf_{s}"]]
        )
        want = _rx(pitch[s])  # feet keep their heading: a planted foot does not turn
        _set(rot, canon, f"foot_{s}", np.swapaxes(chain, -1, -2) @ want)
    src = canon.world(rot, np.zeros((tc, 3)))
    world_rot = retarget_rotations(src, canon.jmap, skeleton)
    return _place_gait(name, g, t, cycle, speed, ph, pitch, world_rot, skeleton, fps)


def _place_gait(name, g, t, cycle, speed, ph, pitch, world_rot, skeleton, fps):
    idx, lt, reach, ankle_level, half_width = _leg_geometry(skeleton)
    stride = speed * cycle
    tc = len(t)
    pel = idx["pelvis"]
    # Ankle goals in root-motion world (forward +Z), pelvis height still unknown.
    goals = {}
    for s in ("l", "r"):
        p = ph[s]
        ft, ball = idx[f"foot_{s}"], idx[f"ball_{s}"]
        t_strike = t - p * cycle  # time of this stance's heel strike
        lead = 0.45 * g.toe_off * stride  # lands a little less than half its stance ahead
        anchor_z = speed * t_strike + lead
        x = half_width if s == "l" else -half_width
        # world_rot[:, ft] = Rx(pitch) · (flat foot rotation): undo the pitch.
        flat_rot = np.swapaxes(_rx(pitch[s]), -1, -2) @ world_rot[:, ft]
        ball_off_flat = np.einsum("tij,j->ti", flat_rot, lt[ball])
        ball_off_now = np.einsum("tij,j->ti", world_rot[:, ft], lt[ball])
        goal = np.zeros((tc, 3))
        anchor = np.stack([np.full(tc, x), np.full(tc, ankle_level), anchor_z], axis=1)
        rolling = (p >= g.flat_end) & (p < g.toe_off)
        goal[:] = anchor
        goal[rolling] = (anchor + ball_off_flat - ball_off_now)[rolling]
        # Swing: from the toe-off ankle to the next strike, an arc.
        swing = p >= g.toe_off
        sw = np.clip((p - g.toe_off) / (1 - g.toe_off), 0, 1)
        to_ankle = (
            anchor
            + ball_off_flat
            - np.einsum("tij,j->ti", _rx(np.full(tc, g.toe_pitch)) @ flat_rot, lt[ball])
        )
        nxt = anchor + np.array([0.0, 0.0, stride])
        arc = to_ankle + (nxt - to_ankle) * _smooth(sw)[:, None]
        arc[:, 1] += g.clearance * np.sin(np.pi * sw) ** g.lift_shape
        goal[swing] = arc[swing]
        goals[s] = goal
    # Pelvis: forward at constant speed, bobbing twice per cycle at `height` of standing, but
    # never so high that a leg cannot reach its goal (frame by frame, eased periodically).
    bob = g.bob * np.cos(4 * np.pi * (t / cycle - g.flat_end / 2 - 0.25))
    hips = _hip_offsets(world_rot, skeleton)
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    reachable = np.full(tc, np.inf)
    for s in ("l", "r"):
        rel = goals[s] - np.stack([hips[s][:, 0], hips[s][:, 1], speed * t + hips[s][:, 2]], 1)
        dxz2 = rel[:, 0] ** 2 + rel[:, 2] ** 2
        h = goals[s][:, 1] - hips[s][:, 1] + np.sqrt(np.maximum((0.97 * reach) ** 2 - dxz2, 0))
        reachable = np.minimum(reachable, h)
    floor = min(float(rest[idx[f"ball_{s}"], 1, 3]) for s in "lr")  # the rig's ground, near enough
    want = floor + g.height * (float(rest[pel, 1, 3]) - floor) + bob
    y = np.minimum(want, reachable)
    k = max(1, round(0.06 * fps))  # ease kinks over ~0.1 s, on the cycle
    for _ in range(2):
        y = np.minimum(_periodic_smooth(y, k), reachable)
    pelvis = np.stack([np.zeros(tc), y, speed * t], axis=1)
    pelvis, goals = _at_rest_spot(pelvis, goals, skeleton)
    world_rot = _solve_legs(world_rot, pelvis, goals, skeleton)
    path = np.stack([np.zeros(tc), np.zeros(tc), speed * t], axis=1)
    return bake.make_clip(name, fps, world_rot, pelvis, path, skeleton, loop=True), path


def _at_rest_spot(pelvis, goals, skeleton):
    """Move a clip made about the origin to where the rig stands (its rest pelvis, on the
    ground plane), so that a rig placed anywhere in the world animates in place there."""
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    o = rest[skeleton.names.index("pelvis"), :3, 3] * np.array([1.0, 0.0, 1.0])
    return pelvis + o, {s: g + o for s, g in goals.items()}


def _periodic_smooth(y: np.ndarray, half: int) -> np.ndarray:
    """Moving average over 2 * half + 1 samples of a cycle whose last sample repeats the first."""
    core = y[:-1]
    padded = np.concatenate([core[-half:], core, core[:half]])
    c = np.cumsum(np.concatenate([[0.0], padded]))
    w = 2 * half + 1
    sm = (c[w:] - c[:-w]) / w
    return np.concatenate([sm, sm[:1]])


def _hermite(knots: list[tuple[float, float, float]], x: np.ndarray) -> np.ndarray:
    """Piecewise cubic Hermite through (x, value, slope) knots."""
    out = np.empty_like(x)
    for i in range(len(knots) - 1):
        x0, y0, m0 = knots[i]
        x1, y1, m1 = knots[i + 1]
        sel = (x >= x0) & (x <= x1)
        h = x1 - x0
        s = (x[sel] - x0) / h
        out[sel] = (
            (2 * s**3 - 3 * s**2 + 1) * y0
            + (s**3 - 2 * s**2 + s) * h * m0
            + (-2 * s**3 + 3 * s**2) * y1
            + (s**3 - s**2) * h * m1
        )
    return out


def _jump(skeleton: Skeleton, fps: float) -> tuple[Clip, np.ndarray]:
    """A standing vertical jump: crouch, push off, 0.5 s of ballistic flight, land, recover."""
    canon = _Canon(skeleton)
    t, cycle = _frames(1.8, fps)
    tc = len(t)
    flight = 0.5
    t_off, t_land = 0.62, 0.62 + flight
    v0 = G * flight / 2
    # Pelvis height relative to standing: crouch, push-off, flight (ballistic), landing dip.
    knots = [
        (0.0, 0.0, 0.0),
        (0.15, 0.0, 0.0),
        (0.45, -0.24, 0.0),
        (t_off, 0.02, v0),
    ]
    after = [
        (t_land, 0.02, -v0),
        (t_land + 0.2, -0.18, 0.0),
        (cycle - 0.15, 0.0, 0.0),
        (cycle, 0.0, 0.0),
    ]
    y = np.zeros(tc)
    ground = (t <= t_off) | (t >= t_land)
    y[t <= t_off] = _hermite(knots, t[t <= t_off])
    y[t >= t_land] = _hermite(after, t[t >= t_land])
    tau = t[~ground] - t_off
    y[~ground] = 0.02 + v0 * tau - 0.5 * G * tau**2
    crouch = np.clip(-y / 0.24, 0, 1)
    air = np.clip(np.sin(np.pi * np.clip((t - t_off) / flight, 0, 1)), 0, 1)
    rot = _upper_body(canon, tc)
    lean = 35.0 * crouch
    _set(rot, canon, "spine_01", _rx(0.5 * lean))
    _set(rot, canon, "spine_02", _rx(0.3 * lean))
    _set(rot, canon, "neck_01", _rx(-0.5 * lean))
    # Arms: back while crouching, up and forward through push-off and flight.
    up = _smooth((t - 0.4) / 0.3) * (1 - _smooth((t - t_land) / 0.4))
    swing = -40.0 * crouch * (1 - up) + 150.0 * up
    elbow = 15.0 + 15.0 * crouch
    _arms(rot, canon, swing, swing, elbow, elbow)
    # Foot pitch: heels rise at push-off, toes point in flight, flat at landing.
    pitch = 40.0 * _smooth((t - 0.5) / 0.12) * (1 - _smooth((t - (t_land - 0.12)) / 0.12))
    for s in ("l", "r"):
        _set(rot, canon, f"thigh_{s}", _rx(-(20.0 + 60.0 * crouch + 30.0 * air)))
        _set(rot, canon, f"calf_{s}", _rx(20.0 + 90.0 * crouch + 50.0 * air))
        chain = (
            rot[:, canon.index["pelvis"]]
            @ rot[:, canon.index[f"thigh_{s}"]]
            @ rot[:, canon.index[f"calf_{s}"]]
        )
        _set(rot, canon, f"foot_{s}", np.swapaxes(chain, -1, -2) @ _rx(pitch))
    src = canon.world(rot, np.zeros((tc, 3)))
    world_rot = retarget_rotations(src, canon.jmap, skeleton)
    idx, lt, reach, ankle_level, half_width = _leg_geometry(skeleton)
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    pel = idx["pelvis"]
    hips = _hip_offsets(world_rot, skeleton)
    stand = float(rest[pel, 1, 3])
    goals = {}
    for s in ("l", "r"):
        ft, ball = idx[f"foot_{s}"], idx[f"ball_{s}"]
        x = half_width if s == "l" else -half_width
        flat_rot = np.swapaxes(_rx(pitch), -1, -2) @ world_rot[:, ft]
        anchor = np.stack([np.full(tc, x), np.full(tc, ankle_level), np.zeros(tc)], axis=1)
        ball_off_flat = np.einsum("tij,j->ti", flat_rot, lt[ball])
        ball_off_now = np.einsum("tij,j->ti", world_rot[:, ft], lt[ball])
        goals[s] = anchor + ball_off_flat - ball_off_now
    # Standing height the legs reach with heels up at take-off; a little knee bend when flat.
    heights = []
    for s in ("l", "r"):
        rel = goals[s] - np.stack([hips[s][:, 0], hips[s][:, 1], hips[s][:, 2]], 1)
        dxz2 = rel[:, 0] ** 2 + rel[:, 2] ** 2
        h = goals[s][:, 1] - hips[s][:, 1] + np.sqrt(np.maximum((0.97 * reach) ** 2 - dxz2, 0))
        heights.append(h)
    upright = ground & (y >= -0.001)  # standing frames: the legs must reach the floor there
    reachable = float(np.minimum(*heights)[upright].min()) if upright.any() else stand
    h_stand = min(stand, reachable)
    pelvis = np.stack([np.zeros(tc), h_stand + y, np.zeros(tc)], axis=1)
    # In the air the feet hang below the hips: blend the goal from ground to hip-relative.
    for s in ("l", "r"):
        hip = pelvis + hips[s]
        rel_air = goals[s] - (
            np.stack([np.zeros(tc), np.full(tc, h_stand + 0.02), np.zeros(tc)], 1) + hips[s]
        )
        tuck = 0.18 * air
        air_goal = hip + rel_air + np.stack([np.zeros(tc), tuck, np.zeros(tc)], 1)
        goals[s] = np.where(ground[:, None], goals[s], air_goal)
    pelvis, goals = _at_rest_spot(pelvis, goals, skeleton)
    world_rot = _solve_legs(world_rot, pelvis, goals, skeleton)
    path = np.zeros((tc, 3))
    return bake.make_clip("jump", fps, world_rot, pelvis, path, skeleton, loop=True), path


def _idle(skeleton: Skeleton, fps: float) -> tuple[Clip, np.ndarray]:
    """Standing idle: breathing, a slow weight shift, small head and arm motion; feet planted."""
    canon = _Canon(skeleton)
    t, cycle = _frames(4.0, fps)
    tc = len(t)
    w = 2 * np.pi * t / cycle
    rot = _upper_body(canon, tc)
    breath = np.sin(2 * w)
    _set(rot, canon, "pelvis", _rz(1.5 * np.sin(w)))
    _set(rot, canon, "spine_01", _rz(-1.0 * np.sin(w)))
    _set(rot, canon, "spine_02", _rx(-1.2 * breath))
    _set(rot, canon, "spine_03", _rx(-1.0 * breath) @ _rz(-0.6 * np.sin(w)))
    _set(rot, canon, "neck_01", _ry(4.0 * np.sin(w + 0.7)))
    _set(rot, canon, "head", _ry(3.0 * np.sin(w + 1.2)) @ _rx(2.0 * np.sin(2 * w + 0.4)))
    _arms(
        rot,
        canon,
        3.0 * np.sin(w + 0.3),
        3.0 * np.sin(w + 0.5),
        12.0 + 2.0 * breath,
        12.0 + 2.0 * breath,
        adduct=80.0 + 1.5 * breath,
    )
    for s in ("l", "r"):
        _set(rot, canon, f"thigh_{s}", _rx(-8.0 * np.ones(tc)))
        _set(rot, canon, f"calf_{s}", _rx(14.0 * np.ones(tc)))
        chain = (
            rot[:, canon.index["pelvis"]]
            @ rot[:, canon.index[f"thigh_{s}"]]
            @ rot[:, canon.index[f"calf_{s}"]]
        )
        _set(rot, canon, f"foot_{s}", np.swapaxes(chain, -1, -2))
    src = canon.world(rot, np.zeros((tc, 3)))
    world_rot = retarget_rotations(src, canon.jmap, skeleton)
    idx, _lt, reach, ankle_level, half_width = _leg_geometry(skeleton)
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    pel = idx["pelvis"]
    hips = _hip_offsets(world_rot, skeleton)
    goals = {
        s: np.tile([half_width if s == "l" else -half_width, ankle_level, 0.0], (tc, 1))
        for s in ("l", "r")
    }
    sway = 0.015 * np.sin(w)
    h = []
    for s in ("l", "r"):
        dx = goals[s][:, 0] - (sway + hips[s][:, 0])
        dz = goals[s][:, 2] - hips[s][:, 2]
        h.append(
            goals[s][:, 1]
            - hips[s][:, 1]
            + np.sqrt(np.maximum((0.96 * reach) ** 2 - dx**2 - dz**2, 0))
        )
    base = min(float(rest[pel, 1, 3]), float(np.min(np.minimum(*h))))
    pelvis = np.stack([sway, base - 0.004 * (1 - breath), np.zeros(tc)], axis=1)
    pelvis, goals = _at_rest_spot(pelvis, goals, skeleton)
    world_rot = _solve_legs(world_rot, pelvis, goals, skeleton)
    return bake.make_clip(
        "idle", fps, world_rot, pelvis, np.zeros((tc, 3)), skeleton, loop=True
    ), None


def check_clip_names(names) -> tuple[str, ...]:
    """`names` as a tuple when every one is a built-in clip; UsageError naming
    ``clip_names`` otherwise.

    Examples
    --------
    >>> check_clip_names(["run", "walk"])
    ('run', 'walk')
    """
    names = tuple(names)
    for n in names:
        if n not in BUILTIN_CLIPS:
            raise UsageError(
                f"unknown clip {n!r}; built-in clips are {', '.join(BUILTIN_CLIPS)}",
                option="clip_names",
            )
    return names


def builtin_clip(name: str, skeleton: Skeleton, fps: float = 30, options=None) -> Clip:
    """One of `BUILTIN_CLIPS`, made for `skeleton` at `fps`, looping (last frame = first).

    `options` (a `MotionOptions`) may set the root mode ("in-place" by default: the Root
    joint stays put; "root-motion": it carries the forward travel) and fixed joints.
    """
    if name not in BUILTIN_CLIPS:
        raise UsageError(f"unknown built-in clip {name!r}; choose from {', '.join(BUILTIN_CLIPS)}")
    if fps <= 0:
        raise UsageError(f"frame rate {fps} must be positive")
    if name == "walk":
        clip, _ = _gait("walk", WALK, skeleton, fps)
    elif name == "run":
        clip, _ = _gait("run", RUN, skeleton, fps)
    elif name == "jump":
        clip, _ = _jump(skeleton, fps)
    else:
        clip, _ = _idle(skeleton, fps)
    root = "in-place" if options is None else options.root
    fixed = () if options is None else tuple(options.fix_joints)
    clip = bake.fix_joints(clip, skeleton, bake.resolve_fixed(skeleton.names, fixed))
    bake.check_root_mode(root)
    if root == "in-place":
        clip = bake.to_in_place(clip, skeleton)
    return clip
