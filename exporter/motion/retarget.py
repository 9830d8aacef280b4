"""Retargeting: source world bone directions onto the target rig's bone axes.

Both skeletons are brought, bone by bone, into one canonical rest (a T-pose facing +Z: spine
up, arms out along ±X, legs down, feet forward) by the smallest rotation of each bone's rest
direction onto its canonical direction (the pelvis and chest by two-vector frames: bone and
left-right line, so the twist of the hips and shoulders is carried exactly). With
``Swing_s``/``Swing_t`` those rotations, the target bone's world rotation in a frame is

    W_t(t) = C(t) · D_s(t) · Swing_s⁻¹ · Swing_t · R_t(rest)

where ``D_s(t)`` is the source joint's world rotation relative to its own rest (it carries the
twist) and ``C(t)`` is the small correction that puts the bone exactly on the source's actual
bone direction (needed when source joints in between also rotate). So the target's world
bone directions equal the source's whatever either rest pose is (T-pose, A-pose, the pose in
a photo), and nothing depends on either side's local axis conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics
from exporter.character import Skeleton
from exporter.motion.dialects import JointMap
from exporter.motion.rotations import align_frames, min_rotation, unit

SIDES = ("l", "r")
FINGER_NAMES = ("thumb", "index", "middle", "ring", "pinky")


def _tips() -> dict[str, str]:
    t = {
        "pelvis": "spine_01",
        "spine_01": "spine_02",
        "spine_02": "spine_03",
        "spine_03": "neck_01",
        "neck_01": "head",
    }
    for s in SIDES:
        t.update(
            {
                f"clavicle_{s}": f"upperarm_{s}",
                f"upperarm_{s}": f"lowerarm_{s}",
                f"lowerarm_{s}": f"hand_{s}",
                f"hand_{s}": f"middle_01_{s}",
                f"thigh_{s}": f"calf_{s}",
                f"calf_{s}": f"foot_{s}",
                f"foot_{s}": f"ball_{s}",
            }
        )
        for f in FINGER_NAMES:
            t[f"{f}_01_{s}"] = f"{f}_02_{s}"
            t[f"{f}_02_{s}"] = f"{f}_03_{s}"
    return t


TIPS = _tips()
_FOOT_DIR = unit(np.array([0.0, -0.45, 1.0]))


def canonical_direction(name: str) -> np.ndarray | None:
    """Direction of a bone in the canonical T-pose (our axes), None for unknown joints."""
    if name in ("pelvis", "head") or name.startswith(("spine", "neck")):
        return np.array([0.0, 1.0, 0.0])
    side = name[-2:]
    sign = 1.0 if side == "_l" else -1.0 if side == "_r" else 0.0
    if sign and name.startswith(("clavicle", "upperarm", "lowerarm", "hand", *FINGER_NAMES)):
        return np.array([sign, 0.0, 0.0])
    if sign and name.startswith(("thigh", "calf")):
        return np.array([0.0, -1.0, 0.0])
    if sign and name.startswith("foot"):
        return _FOOT_DIR.copy()
    if sign and name.startswith("ball"):
        return np.array([0.0, 0.0, 1.0])
    return None


# Joints aligned by a full frame (bone direction plus a left-right line), not by direction
# only: their twist carries the whole upper or lower body.
LATERAL = {"pelvis": ("thigh_l", "thigh_r"), "spine_03": ("upperarm_l", "upperarm_r")}


def _lateral(name: str, tindex: dict[str, int], jmap: JointMap):
    """((target l, r), (source l, r)) joints of `name`'s left-right line, or None."""
    pair = LATERAL.get(name)
    if pair is None or not all(p in tindex and p in jmap.joints for p in pair):
        return None
    return (tindex[pair[0]], tindex[pair[1]]), (jmap.joints[pair[0]], jmap.joints[pair[1]])


@dataclass(frozen=True)
class SourceWorld:
    """A source motion in our world: metres, +Y up, facing +Z at the start."""

    names: tuple[str, ...]
    parents: np.ndarray
    world: np.ndarray  # (T, J, 4, 4)
    rest: np.ndarray  # (J, 4, 4) zero-rotation pose
    end_sites: np.ndarray  # (J, 3) local End Site offsets in metres (NaN: none)


@dataclass(frozen=True)
class _Bone:
    target: int  # target joint
    source: int  # source joint driving it
    tip_target: int  # target joint giving the bone direction (-1: none)
    tip_source: int  # source joint at the tip (-1: use tip_offset in `source`'s frame)
    tip_offset: np.ndarray  # (3,) local offset of the tip when tip_source == -1
    align: np.ndarray  # (3, 3) Swing_s⁻¹ · Swing_t
    has_tip: bool
    swing_s: np.ndarray | None = None  # (3, 3) for direction-aligned bones
    swing_t: np.ndarray | None = None


def _source_tip(
    src: SourceWorld, k: int, candidates: list[int], eps: float
) -> tuple[int, np.ndarray]:
    """(tip joint, or -1 with a local offset in joint k's frame) giving k's bone direction.

    In order: the first candidate (mapped joints along the target's tip chain) away from k;
    the first descendant away from k along first children (of a fan of three or more, such
    as a toe base's five toes, the middle one: `_middle_child`); an End Site on the way; else
    the continuation of the bone coming into k.
    """
    rest_pos = src.rest[:, :3, 3]
    far = lambda i: np.linalg.norm(rest_pos[i] - rest_pos[k]) > eps  # noqa: E731
    for c in candidates:
        if far(c):
            return c, np.zeros(3)
    children: dict[int, list[int]] = {}
    for c, p in enumerate(np.asarray(src.parents).tolist()):
        children.setdefault(p, []).append(c)
    j = k
    while True:
        end = src.end_sites[j]
        if not np.isnan(end[0]):
            tip_world = src.rest[j, :3, :3] @ end + rest_pos[j]
            if np.linalg.norm(tip_world - rest_pos[k]) > eps:
                off = src.rest[k, :3, :3].T @ (tip_world - rest_pos[k])
                return -1, off
        kids = children.get(j, [])
        if not kids:
            break
        j = _middle_child(kids, rest_pos, j)
        if far(j):
            return j, np.zeros(3)
    a = int(src.parents[k])
    while a >= 0 and not far(a):
        a = int(src.parents[a])
    if a < 0:
        return -2, np.zeros(3)
    return -1, src.rest[k, :3, :3].T @ (rest_pos[k] - rest_pos[a])


def _middle_child(kids: list[int], rest_pos: np.ndarray, j: int) -> int:
    """The child leading on from joint j: the first one, or of a fan of three or more (toes,
    fingers off one base) the one pointing closest to their mean direction, so that the
    bone aims along the middle digit and not at the first-listed outer one."""
    if len(kids) < 3:
        return kids[0]
    dirs = unit(rest_pos[kids] - rest_pos[j])
    return kids[int(np.argmax(dirs @ unit(dirs.sum(axis=0))))]


def _tip_positions(src_world: np.ndarray, bone: _Bone) -> np.ndarray:
    if bone.tip_source >= 0:
        return src_world[..., bone.tip_source, :3, 3]
    m = src_world[..., bone.source, :, :]
    return m[..., :3, :3] @ bone.tip_offset + m[..., :3, 3]


def plan_bones(src: SourceWorld, jmap: JointMap, skeleton: Skeleton) -> list[_Bone]:
    """Per mapped target joint: its source joint, tips and rest alignment rotation."""
    names = skeleton.names
    tindex = {n: i for i, n in enumerate(names)}
    trest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    tpos, _trot = trest[:, :3, 3], trest[:, :3, :3]
    spos, srot = src.rest[:, :3, 3], src.rest[:, :3, :3]
    bones: dict[str, _Bone] = {}
    eps = 1e-4 * max(float(np.ptp(spos, axis=0).max()), 1e-9)
    for j, name in enumerate(names):
        if name not in jmap.joints:
            continue
        k = jmap.joints[name]
        canon = canonical_direction(name)
        # Target direction: towards the named tip (or first child), else continuing the bone
        # coming in (head, toes, finger tips).
        tc = TIPS.get(name)
        tip_t = tindex.get(tc, -1) if tc else -1
        if tip_t < 0:
            kids = [c for c in range(len(names)) if skeleton.parents[c] == j]
            tip_t = kids[0] if kids else -1
        if tip_t >= 0 and np.linalg.norm(tpos[tip_t] - tpos[j]) > 1e-6:
            dt = tpos[tip_t] - tpos[j]
        else:
            a = int(skeleton.parents[j])
            while a >= 0 and np.linalg.norm(tpos[j] - tpos[a]) < 1e-6:
                a = int(skeleton.parents[a])
            dt = tpos[j] - tpos[a] if a >= 0 else np.zeros(3)
        # Source direction: mapped joints along the tip chain, else its own geometry.
        candidates = []
        walk = tc
        while walk:
            if walk in jmap.joints:
                candidates.append(jmap.joints[walk])
            walk = TIPS.get(walk)
        tip_s, off = _source_tip(src, k, candidates, eps)
        has_tip = canon is not None and tip_s != -2 and np.linalg.norm(dt) > 1e-6
        if has_tip:
            ds = (spos[tip_s] if tip_s >= 0 else srot[k] @ off + spos[k]) - spos[k]
            has_tip = np.linalg.norm(ds) > eps
        lateral = _lateral(name, tindex, jmap)
        if has_tip and lateral is not None:
            (tl, tr), (sl, sr) = lateral
            lat_t = tpos[tl] - tpos[tr]
            lat_s = spos[sl] - spos[sr]
            x, y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
            swing_t = align_frames(dt, lat_t, y, x)
            swing_s = align_frames(ds, lat_s, y, x)
            align = swing_s.T @ swing_t
        elif has_tip:
            swing_s, swing_t = min_rotation(ds, canon), min_rotation(dt, canon)
            align = swing_s.T @ swing_t
        else:
            parent = int(skeleton.parents[j])
            pb = bones.get(names[parent]) if parent >= 0 else None
            align = pb.align if pb is not None else np.eye(3)
        bones[name] = _Bone(
            target=j,
            source=k,
            tip_target=tip_t if has_tip else -1,
            tip_source=tip_s if has_tip else -2,
            tip_offset=off,
            align=align,
            has_tip=bool(has_tip),
            swing_s=swing_s if has_tip and lateral is None else None,
            swing_t=swing_t if has_tip and lateral is None else None,
        )
    _hinge_twist(src, bones)
    _follow_parent_twist(bones)
    return [bones[n] for n in names if n in bones]


def _hinges() -> dict[str, tuple[str, str, np.ndarray]]:
    """Joint -> (upper bone, lower bone, canonical hinge axis) of the knee/elbow/ankle that
    fixes its twist: in the canonical T-pose knees bend about +X, ankles about -X, the left
    elbow about -Y and the right one about +Y."""
    x, y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    out = {}
    for s, sign in (("l", -1.0), ("r", 1.0)):
        out[f"thigh_{s}"] = (f"thigh_{s}", f"calf_{s}", x)
        out[f"calf_{s}"] = (f"thigh_{s}", f"calf_{s}", x)
        out[f"foot_{s}"] = (f"calf_{s}", f"foot_{s}", -x)
        out[f"upperarm_{s}"] = (f"upperarm_{s}", f"lowerarm_{s}", sign * y)
        out[f"lowerarm_{s}"] = (f"upperarm_{s}", f"lowerarm_{s}", sign * y)
    return out


HINGES = _hinges()
MIN_BEND = 0.05  # mean sine of the bend angle below which a hinge is not trusted


def _hinge_twist(src: SourceWorld, bones: dict[str, _Bone]) -> None:
    """Fix the twist of limb bones from the motion itself (in place).

    The smallest swing of a source bone from its rest to the canonical T-pose leaves its
    twist as the rest pose had it, which for BVH rests that are not a T-pose (zero-rotation
    poses with legs forward, random frames) is arbitrary. The knee or elbow, though, bends
    about one axis fixed in the bone: its mean over the clip, carried into the canonical
    pose, must be the canonical hinge. The bone's swing is turned about its own axis until
    it is.
    """
    dirs: dict[str, np.ndarray] = {}

    def direction(name: str) -> np.ndarray:
        if name not in dirs:
            b = bones[name]
            dirs[name] = unit(_tip_positions(src.world, b) - src.world[:, b.source, :3, 3])
        return dirs[name]

    for name, (upper, lower, hinge) in HINGES.items():
        b = bones.get(name)
        if b is None or b.swing_s is None or upper not in bones or lower not in bones:
            continue
        if not (bones[upper].has_tip and bones[lower].has_tip):
            continue
        n = np.cross(direction(upper), direction(lower))  # (T, 3), |n| = sin(bend)
        if np.linalg.norm(n, axis=-1).mean() < MIN_BEND:
            continue
        rot = src.world[:, b.source, :3, :3]
        h_local = np.einsum("tji,tj->i", rot, n)  # sum of hinge axes in the bone's frame
        if np.linalg.norm(h_local) < MIN_BEND * len(n) * 0.5:
            continue  # bends about changing axes: no stable hinge
        h_can = b.swing_s @ src.rest[b.source, :3, :3] @ unit(h_local)
        axis = unit(canonical_direction(name))
        p = h_can - np.dot(h_can, axis) * axis
        q = hinge - np.dot(hinge, axis) * axis
        if np.linalg.norm(p) < 1e-6 or np.linalg.norm(q) < 1e-6:
            continue
        angle = np.arctan2(np.dot(np.cross(p, q), axis), np.dot(p, q))
        twist = Rotation.from_rotvec(axis * angle).as_matrix()
        swing_s = twist @ b.swing_s
        bones[name] = replace(b, swing_s=swing_s, align=swing_s.T @ b.swing_t)


# Bones whose twist no hinge of their own fixes, taken from their parent's aligned frame: the
# toes turn with the foot (whose ankle hinge fixed its twist), so a source rest pose that
# has foot and toes in one line (Character Creator's zero pose) does not roll the toes.
TWIST_PARENT = {f"ball_{s}": f"foot_{s}" for s in SIDES}


def _follow_parent_twist(bones: dict[str, _Bone]) -> None:
    """Align `TWIST_PARENT` bones by their parent's rest alignment followed by the smallest
    swing onto their own canonical direction, on both rigs (in place)."""
    for name, parent in TWIST_PARENT.items():
        b, p = bones.get(name), bones.get(parent)
        if b is None or p is None or b.swing_s is None or p.swing_s is None:
            continue
        canon = canonical_direction(name)
        swing_s = min_rotation(p.swing_s @ b.swing_s.T @ canon, canon) @ p.swing_s
        swing_t = min_rotation(p.swing_t @ b.swing_t.T @ canon, canon) @ p.swing_t
        bones[name] = replace(b, swing_s=swing_s, swing_t=swing_t, align=swing_s.T @ swing_t)


def retarget_rotations(src: SourceWorld, jmap: JointMap, skeleton: Skeleton) -> np.ndarray:
    """(T, J, 3, 3) target world joint rotations for every source frame."""
    bones = plan_bones(src, jmap, skeleton)
    trest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    trot = trest[:, :3, :3]
    rest_local_rot = skeleton.rest_local[:, :3, :3]
    t = src.world.shape[0]
    n = len(skeleton.names)
    world = np.empty((t, n, 3, 3))
    by_target = {b.target: b for b in bones}
    tindex = {nm: i for i, nm in enumerate(skeleton.names)}
    srest = src.rest[:, :3, :3]
    spos_rest = src.rest[:, :3, 3]
    for j in range(n):
        b = by_target.get(j)
        p = int(skeleton.parents[j])
        if b is None:
            world[:, j] = rest_local_rot[j] if p < 0 else world[:, p] @ rest_local_rot[j]
            continue
        d = src.world[:, b.source, :3, :3] @ srest[b.source].T  # (T, 3, 3)
        rot = d @ (b.align @ trot[j])
        if b.has_tip:
            rest_dir = (
                spos_rest[b.tip_source]
                if b.tip_source >= 0
                else srest[b.source] @ b.tip_offset + spos_rest[b.source]
            ) - spos_rest[b.source]
            u = d @ rest_dir
            v = _tip_positions(src.world, b) - src.world[:, b.source, :3, 3]
            lateral = _lateral(skeleton.names[j], tindex, jmap)
            if lateral is not None:
                _, (sl, sr) = lateral
                ls = src.world[:, sl, :3, 3] - src.world[:, sr, :3, 3]
                lr = spos_rest[sl] - spos_rest[sr]
                corr = align_frames(u, d @ lr, v, ls)
            else:
                corr = min_rotation(u, v)
            rot = corr @ rot
        world[:, j] = rot
    return world


def local_rotations(world_rot: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(T, J, 3, 3) parent-relative rotations from world rotations."""
    local = world_rot.copy()
    for j, p in enumerate(np.asarray(parents).tolist()):
        if p >= 0:
            local[:, j] = np.swapaxes(world_rot[:, p], -1, -2) @ world_rot[:, j]
    return local
