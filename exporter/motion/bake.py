"""Baking retargeted rotations into a `Clip`: pelvis/root placement, in-place or root motion,
seamless loops and fixed joints. Clips hold absolute local transforms of the target rig.
"""

from __future__ import annotations

import numpy as np

from exporter.body.skinning import forward_kinematics
from exporter.character import Clip, Skeleton
from exporter.errors import UsageError
from exporter.motion.rotations import matrix_to_quat, quat_angle, quat_to_matrix, slerp, to_matrix4

ROOT_MODES = ("in-place", "root-motion")
LOOP_MODES = ("auto", "on", "off")

# Body-part names accepted by --fix-joints besides joint names.
PART_ALIASES: dict[str, tuple[str, ...]] = {
    "spine": ("spine_01", "spine_02", "spine_03"),
    "head": ("neck_01", "head"),
    **{
        f"arm_{s}": (f"clavicle_{s}", f"upperarm_{s}", f"lowerarm_{s}", f"hand_{s}")
        for s in ("l", "r")
    },
    **{f"leg_{s}": (f"thigh_{s}", f"calf_{s}", f"foot_{s}", f"ball_{s}") for s in ("l", "r")},
}


def check_root_mode(root: str) -> str:
    """`root` when it is one of `ROOT_MODES`; UsageError naming ``motion.root`` otherwise."""
    if root not in ROOT_MODES:
        raise UsageError(f"{root!r}: use one of {', '.join(ROOT_MODES)}", option="motion.root")
    return root


def leg_length(skeleton: Skeleton) -> float:
    """Thigh plus shin length of the target rig (metres), mean of both sides."""
    i = {n: k for k, n in enumerate(skeleton.names)}
    t = skeleton.rest_local[:, :3, 3]
    return float(
        np.mean(
            [
                np.linalg.norm(t[i[f"calf_{s}"]]) + np.linalg.norm(t[i[f"foot_{s}"]])
                for s in ("l", "r")
            ]
        )
    )


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0 with edge padding (window forced odd)."""
    window = max(1, int(window) | 1)
    if window == 1 or len(x) < 3:
        return x.copy()
    half = window // 2
    pad = np.concatenate([np.repeat(x[:1], half, 0), x, np.repeat(x[-1:], half, 0)])
    c = np.cumsum(np.concatenate([np.zeros((1, *x.shape[1:])), pad]), axis=0)
    return (c[window:] - c[:-window]) / window


def place_body(
    world_rot: np.ndarray,
    hips_src: np.ndarray,
    ground_src: float,
    ratio: float,
    skeleton: Skeleton,
    fps: float,
    root_mode: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis world positions (T, 3) and Root translations (T, 3) from the source hip centre.

    The target's hip centre follows the source's, scaled by the leg-length ratio: height
    above the lowest foot joint, horizontal displacement from the first frame. In root-motion
    mode the Root joint carries the smoothed horizontal path (1 s moving average) and the
    pelvis the rest; in-place drops that path.
    """
    check_root_mode(root_mode)
    names = skeleton.names
    i = {n: k for k, n in enumerate(names)}
    rest = forward_kinematics(skeleton.parents, skeleton.rest_local)
    pel = i["pelvis"]
    hc_rest = 0.5 * (rest[i["thigh_l"], :3, 3] + rest[i["thigh_r"], :3, 3])
    hc_local = rest[pel, :3, :3].T @ (hc_rest - rest[pel, :3, 3])
    foot_level = min(
        rest[i[f"{b}_{s}"], 1, 3] for b in ("foot", "ball") for s in "lr" if f"{b}_{s}" in i
    )
    hc = np.empty_like(hips_src)
    hc[:, 1] = foot_level + ratio * (hips_src[:, 1] - ground_src)
    hc[:, [0, 2]] = hc_rest[[0, 2]] + ratio * (hips_src[:, [0, 2]] - hips_src[:1, [0, 2]])
    pelvis = hc - world_rot[:, pel] @ hc_local
    path = np.zeros_like(pelvis)
    path[:, [0, 2]] = moving_average(hc[:, [0, 2]] - hc_rest[[0, 2]], round(fps))
    if root_mode == "in-place":
        pelvis = pelvis - path
        path = np.zeros_like(path)
    return pelvis, path


def make_clip(
    name: str,
    fps: float,
    world_rot: np.ndarray,
    pelvis_world: np.ndarray,
    root_path: np.ndarray,
    skeleton: Skeleton,
    loop: bool = False,
) -> Clip:
    """Absolute local transforms from world rotations and the pelvis / Root placement.

    `pelvis_world` (T, 3) is where the pelvis is in the world (travel included); `root_path`
    (T, 3) is the travel the root joint above the pelvis carries (the pelvis's local
    translation is then relative to it). Every other joint keeps its rest translation.
    """
    parents = skeleton.parents
    t = world_rot.shape[0]
    local = world_rot.copy()
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            local[:, j] = np.swapaxes(world_rot[:, p], -1, -2) @ world_rot[:, j]
    trans = np.broadcast_to(skeleton.rest_local[:, :3, 3], (t, len(parents), 3)).copy()
    i = {n: k for k, n in enumerate(skeleton.names)}
    pel = i["pelvis"]
    p = int(parents[pel])
    chain = []
    while p >= 0:
        chain.append(p)
        p = int(parents[p])
    if chain:
        top = chain[-1]
        trans[:, top] = trans[:, top] + root_path  # the root joint carries the path
        above = forward_kinematics(parents[:pel], to_matrix4(local[:, :pel], trans[:, :pel]))[
            :, chain[0]
        ]
        inv_r = np.swapaxes(above[:, :3, :3], -1, -2)
        trans[:, pel] = np.einsum("tij,tj->ti", inv_r, pelvis_world - above[:, :3, 3])
    else:
        trans[:, pel] = pelvis_world  # the pelvis is the root: it carries the path itself
    return Clip(
        name=name,
        fps=float(fps),
        rotations=matrix_to_quat(local).astype(np.float32),
        translations=trans.astype(np.float32),
        loop=loop,
    )


def clip_locals(clip: Clip) -> np.ndarray:
    """(T, J, 4, 4) local joint transforms of a clip (rotation, scale, translation)."""
    m = to_matrix4(quat_to_matrix(clip.rotations.astype(np.float64)), clip.translations)
    if clip.scales is not None:
        m[..., :3, :3] *= clip.scales[..., None, :]
    return m


def clip_world(clip: Clip, skeleton: Skeleton) -> np.ndarray:
    """(T, J, 4, 4) world joint transforms of a clip."""
    return forward_kinematics(skeleton.parents, clip_locals(clip))


def seam_degrees(clip: Clip) -> float:
    """Largest joint rotation difference (degrees) between the last and first frames."""
    return float(np.degrees(quat_angle(clip.rotations[0], clip.rotations[-1]).max()))


def resolve_fixed(names: tuple[str, ...], requested: tuple[str, ...]) -> list[int]:
    """Joint indices for `MotionOptions.fix_joints` entries (joint names or body parts)."""
    index = {n: k for k, n in enumerate(names)}
    out: list[int] = []
    for item in requested:
        joints = PART_ALIASES.get(item, (item,))
        for jn in joints:
            if jn not in index:
                known = ", ".join([*PART_ALIASES, "or a joint name such as upperarm_l"])
                raise UsageError(
                    f"{item!r} is not a joint or body part ({known})", option="motion.fix_joints"
                )
            out.append(index[jn])
    return sorted(set(out))


def fix_joints(
    clip: Clip, skeleton: Skeleton, joints: list[int], pose: np.ndarray | None = None
) -> Clip:
    """Keep the given joints at one local rotation in every frame: the rest (bind) pose's,
    or with `pose` ((J, 3, 3) local rotations, e.g. an edited start pose) that pose's."""
    if not joints:
        return clip
    held = skeleton.rest_local[:, :3, :3] if pose is None else pose
    rest_q = matrix_to_quat(np.asarray(held, dtype=np.float64)).astype(np.float32)
    rot = clip.rotations.copy()
    rot[:, joints] = rest_q[joints]
    return Clip(clip.name, clip.fps, rot, clip.translations, clip.scales, clip.loop)


def _pose_distance(rot: np.ndarray, a: int, b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean joint angle between frame `a` and frames `b` (radians)."""
    ang = quat_angle(rot[a][None], rot[b])  # (len(b), J)
    return ang @ weights / weights.sum()


def find_cycle(
    rot: np.ndarray, vel: np.ndarray, fps: float, starts: range, min_end: int
) -> tuple[int, int, float]:
    """(start, end, cost) of the most cyclic stretch: pose and velocity most alike at both
    ends. Starts from `starts`, ends at `min_end` or later; cost in radians, the mean angle
    over the joints that move at all in the clip.
    """
    t = rot.shape[0]
    moving = np.ptp(rot, axis=0).max(axis=-1) > 1e-4
    weights = moving.astype(np.float64) if moving.any() else np.ones(rot.shape[1])
    best = (0, t - 1, np.inf)
    for a in starts:
        b = np.arange(max(a + 2, min_end), t)
        if not len(b):
            break
        cost = _pose_distance(rot, a, b, weights)
        dv = np.linalg.norm(vel[b] - vel[a], axis=-1) @ weights / weights.sum()
        cost = cost + 0.5 * dv
        k = int(np.argmin(cost - 1e-4 * (b - a) / fps))  # prefer longer among equals
        if cost[k] < best[2]:
            best = (a, int(b[k]), float(cost[k]))
    return best


def close_loop(clip: Clip, skeleton: Skeleton, start: int, end: int) -> Clip:
    """Cut frames [start, end] and spread the end-to-start mismatch over the clip so that the
    last frame equals the first (root path progress is kept, only the pose is closed).
    """
    rot = clip.rotations[start : end + 1].astype(np.float64)
    tr = clip.translations[start : end + 1].astype(np.float64)
    t = len(rot)
    w = np.linspace(0.0, 1.0, t)
    w = w * w * (3 - 2 * w)  # smoothstep: no velocity kink at the ends
    # Rotation residual per joint: r = q0 · q_end⁻¹, applied fractionally.
    from scipy.spatial.transform import Rotation

    r0 = Rotation.from_quat(rot[0], scalar_first=True)
    r1 = Rotation.from_quat(rot[-1], scalar_first=True)
    resid = (r0 * r1.inv()).as_rotvec()  # (J, 3)
    corr = Rotation.from_rotvec((w[:, None, None] * resid[None]).reshape(-1, 3))
    new = corr * Rotation.from_quat(rot.reshape(-1, 4), scalar_first=True)
    rot = new.as_quat(scalar_first=True).reshape(rot.shape)
    # Translations: close every joint except the root path's horizontal progress.
    names = skeleton.names
    top = 0
    delta = tr[0] - tr[-1]
    keep_progress = np.zeros_like(delta, dtype=bool)
    if names[top] != "pelvis":
        keep_progress[top, [0, 2]] = True
    delta = np.where(keep_progress, 0.0, delta)
    tr = tr + w[:, None, None] * delta[None]
    rot = np.where(rot[..., :1] < 0, -rot, rot)
    return Clip(
        clip.name, clip.fps, rot.astype(np.float32), tr.astype(np.float32), clip.scales, True
    )


def make_loop(clip: Clip, skeleton: Skeleton, mode: str, threshold_deg: float = 6.0) -> Clip:
    """`mode` "off": as is. "auto": when the clip comes back to its start pose (ends, within
    half a second of trimming, differ by less than `threshold_deg` on average), cut there and
    close the seam. "on": cut the most cyclic stretch spanning at least half the clip, and
    close it whatever the mismatch.
    """
    if mode == "off" or clip.frame_count < 4:
        return clip
    if mode not in LOOP_MODES:
        raise UsageError(f"{mode!r}: use one of {', '.join(LOOP_MODES)}", option="motion.loop")
    rot = clip.rotations.astype(np.float64)
    vel = np.diff(rot, axis=0, prepend=rot[:1])
    t = clip.frame_count
    if mode == "auto":
        w = max(1, int(0.5 * clip.fps))
        a, b, cost = find_cycle(rot, vel, clip.fps, range(min(w, t // 4)), t - 1 - w)
        if np.degrees(cost) > threshold_deg:
            return clip
    else:
        a, b, cost = find_cycle(rot, vel, clip.fps, range(max(1, t // 3)), t // 2)
    return close_loop(clip, skeleton, a, b)


def blend_slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    return slerp(q0, q1, w)


def to_in_place(clip: Clip, skeleton: Skeleton) -> Clip:
    """Drop the Root joint's path (Root back at rest); the pelvis keeps its sway."""
    names = skeleton.names
    trans = clip.translations.copy()
    pel = names.index("pelvis")
    if int(skeleton.parents[pel]) < 0:
        # No separate root: remove the smoothed path from the pelvis itself.
        xz = trans[:, pel][:, [0, 2]].astype(np.float64)
        path = moving_average(xz - xz[:1], round(clip.fps))
        trans[:, pel, 0] -= path[:, 0]
        trans[:, pel, 2] -= path[:, 1]
    else:
        trans[:, 0] = skeleton.rest_local[0, :3, 3]
    return Clip(clip.name, clip.fps, clip.rotations, trans, clip.scales, clip.loop)
