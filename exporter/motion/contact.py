"""Foot contact: sliding and ground-penetration metrics, and a foot lock with ground clamp.

Sole points are the ankle (``foot_*``) and toe-base (``ball_*``) joints; their ground levels
are their heights in the rig's rest pose (the lower of the two sides, so a raised foot in a
photo pose does not count). A foot is in contact while its lower sole point is within
`height_tol` of its ground level.
"""

from __future__ import annotations

import numpy as np

from exporter.character import Clip, Skeleton
from exporter.motion.bake import clip_world
from exporter.motion.rotations import matrix_to_quat, min_rotation, quat_to_matrix, unit

SIDES = ("l", "r")
CONTACT_HEIGHT = 0.03  # metres
CONTACT_SPEED = 0.6  # metres per second, for the lock only


def sole_joints(names: tuple[str, ...]) -> dict[str, list[int]]:
    i = {n: k for k, n in enumerate(names)}
    return {s: [i[f"{b}_{s}"] for b in ("foot", "ball") if f"{b}_{s}" in i] for s in SIDES}


def ground_levels(skeleton: Skeleton) -> dict[int, float]:
    """Rest height of each sole joint, the lower of both sides for each kind."""
    from exporter.body.skinning import forward_kinematics

    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    soles = sole_joints(skeleton.names)
    levels: dict[int, float] = {}
    for kind in range(2):
        ks = [soles[s][kind] for s in SIDES if len(soles[s]) > kind]
        if ks:
            level = float(min(rest[k, 1, 3] for k in ks))
            for k in ks:
                levels[k] = level
    return levels


def foot_metrics(
    positions: np.ndarray,
    soles: dict[str, list[int]],
    levels: dict[int, float],
    height_tol: float = CONTACT_HEIGHT,
) -> dict[str, float]:
    """Sliding (cm per contact frame) and penetration (cm) of world joint positions (T, J, 3)."""
    slides: list[np.ndarray] = []
    contact_frames = 0
    pen = np.zeros(len(positions))
    for side in SIDES:
        ks = soles[side]
        if not ks:
            continue
        h = np.stack([positions[:, k, 1] - levels[k] for k in ks], axis=1)  # (T, n)
        low = np.argmin(h, axis=1)
        contact = h.min(axis=1) < height_tol
        pen = np.maximum(pen, np.maximum(0.0, -h.min(axis=1)))
        contact_frames += int(contact.sum())
        both = contact[1:] & contact[:-1]
        kk = np.array(ks)[low[1:]]
        t = np.arange(1, len(positions))
        d = positions[t, kk][:, [0, 2]] - positions[t - 1, kk][:, [0, 2]]
        slides.append(np.linalg.norm(d, axis=1)[both])
    s = np.concatenate(slides) if slides else np.zeros(0)
    return {
        "contact_frames": contact_frames,
        "sliding_cm_per_contact_frame": float(100.0 * s.mean()) if len(s) else 0.0,
        "sliding_cm_max": float(100.0 * s.max()) if len(s) else 0.0,
        "penetration_cm_mean": float(100.0 * pen.mean()),
        "penetration_cm_max": float(100.0 * pen.max()),
        "penetrating_frames": float((pen > 0.005).mean()),
    }


def clip_foot_metrics(clip: Clip, skeleton: Skeleton) -> dict[str, float]:
    """Foot metrics of a baked clip on its rig (ground = the rig's rest sole heights)."""
    pos = clip_world(clip, skeleton)[:, :, :3, 3]
    return foot_metrics(pos, sole_joints(skeleton.names), ground_levels(skeleton))


def source_foot_metrics(positions: np.ndarray, soles: dict[str, list[int]]) -> dict[str, float]:
    """Foot metrics of a source motion (metres, +Y up); ground = 5th height percentile."""
    levels = {k: float(np.percentile(positions[:, k, 1], 5)) for ks in soles.values() for k in ks}
    return foot_metrics(positions, soles, levels)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of True runs."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def detect_contacts(pos: np.ndarray, k: int, level: float, fps: float) -> np.ndarray:
    """(T,) bool: the joint is low and slow; runs shorter than 3 frames dropped."""
    h = pos[:, k, 1] - level
    v = np.zeros(len(pos))
    v[1:] = np.linalg.norm(np.diff(pos[:, k][:, [0, 2]], axis=0), axis=1) * fps
    v[0] = v[1] if len(v) > 1 else 0.0
    c = (h < CONTACT_HEIGHT + 0.02) & (v < CONTACT_SPEED)
    for a, b in _runs(c):
        if b - a < 3:
            c[a:b] = False
    return c


def two_bone_ik(
    hip: np.ndarray,
    knee: np.ndarray,
    ankle: np.ndarray,
    goal: np.ndarray,
    bend_axis: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (T, 3, 3) for the thigh (about the hip) and extra for the calf (about the knee)
    that bring the ankle onto `goal`, keeping the knee in its bend plane.

    Returns (thigh_delta, calf_delta): world-space rotations; the new calf world rotation is
    ``thigh_delta @ calf_delta @ calf_world``.
    """
    l1 = np.linalg.norm(knee - hip, axis=-1)
    l2 = np.linalg.norm(ankle - knee, axis=-1)
    d = np.linalg.norm(goal - hip, axis=-1)
    d = np.clip(d, np.abs(l1 - l2) + 1e-4, l1 + l2 - 1e-4)
    u = hip - knee
    w = ankle - knee
    cur = np.arctan2(np.linalg.norm(np.cross(u, w), axis=-1), np.sum(u * w, axis=-1))
    want = np.arccos(np.clip((l1**2 + l2**2 - d**2) / (2 * l1 * l2), -1.0, 1.0))
    m = np.cross(w, u)
    mn = np.linalg.norm(m, axis=-1, keepdims=True)
    m = np.where(mn > 1e-6, m / np.maximum(mn, 1e-12), unit(bend_axis))
    from scipy.spatial.transform import Rotation

    calf_delta = Rotation.from_rotvec(m * (cur - want)[:, None]).as_matrix()
    ankle2 = knee + np.einsum("tij,tj->ti", calf_delta, w)
    thigh_delta = min_rotation(ankle2 - hip, goal - hip)
    return thigh_delta, calf_delta


def _pinned_ankle(pos, ft, ball, levels, fps, contact=None, ramp=3):
    """Where the ankle must be (horizontally) to keep the pinned sole point still.

    In each contact run the lower sole point of each frame is pinned: the ankle itself while
    the foot is flat, the ball once the heel lifts (the ankle then rolls over the ball).
    Returns (weight (T,), ankle xz (T, 2)); weights ramp over `ramp` frames at run ends.
    """
    t_count = len(pos)
    points = [ft] if ball is None else [ft, ball]
    h = np.stack([pos[:, k, 1] - levels[k] for k in points], axis=1)
    low = np.argmin(h, axis=1)
    low_joint = np.array(points)[low]
    speed = np.zeros(t_count)
    step = np.linalg.norm(np.diff(pos[np.arange(t_count), low_joint][:, [0, 2]], axis=0), axis=1)
    speed[1:] = step * fps
    speed[0] = speed[1] if t_count > 1 else 0.0
    if contact is None:
        # The metric's contact test (low sole point within CONTACT_HEIGHT of the ground), so
        # a foot skimming the floor counts as planted; lone frames are dropped.
        contact = h.min(axis=1) < CONTACT_HEIGHT
        for a, b in _runs(contact):
            if b - a < 2:
                contact[a:b] = False
    weight = np.zeros(t_count)
    target = pos[:, ft][:, [0, 2]].copy()
    offset = (pos[:, ft] - pos[np.arange(t_count), low_joint])[:, [0, 2]]  # ankle - pinned
    for a, b in _runs(contact):
        frames = np.arange(a, b)
        anchors = {}
        for k in set(low_joint[frames].tolist()):
            sel = frames[low_joint[frames] == k]
            anchors[k] = pos[sel[np.argmin(speed[sel])], k][[0, 2]]  # where it is stillest
        for i in frames:
            target[i] = anchors[int(low_joint[i])] + offset[i]
            weight[i] = 1.0
        for r in range(1, ramp + 1):
            wv = 1.0 - r / (ramp + 1)
            for i, edge in ((a - r, a), (b - 1 + r, b - 1)):
                if 0 <= i < t_count and weight[i] < wv:
                    k = int(low_joint[edge])
                    weight[i] = wv
                    target[i] = anchors[k] + (pos[i, ft] - pos[i, k])[[0, 2]]
    return weight, target


def foot_lock(
    clip: Clip, skeleton: Skeleton, contacts: dict[str, np.ndarray] | None = None
) -> Clip:
    """Pin feet during contact (horizontal lock, 3-frame blends) and clamp soles above ground,
    by two-bone IK on thigh and calf (foot world orientation kept), then lift the pelvis by
    any penetration left. `contacts` (side -> (T,) bool) overrides detection.
    """
    names = skeleton.names
    idx = {n: k for k, n in enumerate(names)}
    parents = skeleton.parents
    world = clip_world(clip, skeleton)
    pos = world[:, :, :3, 3]
    rot = world[:, :, :3, :3].copy()
    levels = ground_levels(skeleton)
    local_rot = quat_to_matrix(clip.rotations.astype(np.float64))
    trans = clip.translations.astype(np.float64).copy()
    t_count = len(pos)
    for side in SIDES:
        th, ca, ft = idx[f"thigh_{side}"], idx[f"calf_{side}"], idx[f"foot_{side}"]
        ball = idx.get(f"ball_{side}")
        goal = pos[:, ft].copy()
        pinned = _pinned_ankle(
            pos, ft, ball, levels, clip.fps, None if contacts is None else contacts[side]
        )
        weight, target = pinned
        goal[:, [0, 2]] = (1 - weight[:, None]) * goal[:, [0, 2]] + weight[:, None] * target
        # Ground clamp: ankle not below its level, and raise it by any toe penetration.
        lift = np.maximum(0.0, levels[ft] - goal[:, 1])
        if ball is not None:
            lift = np.maximum(lift, levels[ball] - pos[:, ball, 1])
        goal[:, 1] += lift
        pel_rot = rot[:, int(parents[th])]
        bend = np.einsum("tij,j->ti", pel_rot, [1.0, 0.0, 0.0])  # fallback: character's left
        dth, dca = two_bone_ik(pos[:, th], pos[:, ca], pos[:, ft], goal, bend)
        new_th = dth @ rot[:, th]
        new_ca = dth @ dca @ rot[:, ca]
        p = int(parents[th])
        local_rot[:, th] = np.swapaxes(rot[:, p], -1, -2) @ new_th
        local_rot[:, ca] = np.swapaxes(new_th, -1, -2) @ new_ca
        local_rot[:, ft] = np.swapaxes(new_ca, -1, -2) @ rot[:, ft]
    out = Clip(
        clip.name,
        clip.fps,
        matrix_to_quat(local_rot).astype(np.float32),
        trans.astype(np.float32),
        clip.scales,
        clip.loop,
    )
    # Whatever IK could not reach: lift the whole body.
    pos2 = clip_world(out, skeleton)[:, :, :3, 3]
    soles = sole_joints(names)
    pen = np.zeros(t_count)
    for side in SIDES:
        for k in soles[side]:
            pen = np.maximum(pen, levels[k] - pos2[:, k, 1])
    pen = np.maximum(pen, 0.0)
    if pen.max() > 1e-5:
        pel = idx["pelvis"]
        pp = int(parents[pel])
        up = np.array([0.0, 1.0, 0.0])
        if pp >= 0:
            r = clip_world(out, skeleton)[:, pp, :3, :3]
            delta = np.einsum("tji,j->ti", r, up) * pen[:, None]
        else:
            delta = up * pen[:, None]
        trans[:, pel] += delta
        out = Clip(out.name, out.fps, out.rotations, trans.astype(np.float32), out.scales, out.loop)
    return out
