"""BVH files to baked clips: the whole chain, plus the options that steer it.

read → map joints (dialect or user map) → trim → resample → FK → units and axes → retarget
→ toe and finger limits → place pelvis / Root → loop → foot lock → fixed joints → in-place
→ lead-in from a start pose.

With a start pose (`MotionOptions.start_pose`, the editor's `pose.json`) every clip begins in
the edited pose and eases into the motion over `pose_blend` seconds (`pose.lead_in`); fixed
joints are held in the edited pose instead of the rest pose. `clips_from_options` then
returns, per motion, the lead-in clip under the motion's name (lead-in + one pass, not a
loop), for a looping motion also the unchanged cycle as ``<name>_loop`` (still a loop, so an
engine can play the lead-in once and then loop), and last a one-frame clip ``pose`` holding
the edited pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exporter.character import Clip, Skeleton
from exporter.errors import InputError, UsageError
from exporter.motion import bake, contact, source
from exporter.motion.bvh import Bvh, read_bvh
from exporter.motion.dialects import JointMap, detect_dialect, load_map, unmapped_error
from exporter.motion.limits import limit_rotations
from exporter.motion.procedural import builtin_clip, check_clip_names
from exporter.motion.retarget import SourceWorld, retarget_rotations


@dataclass(frozen=True)
class MotionOptions:
    """How BVH files become clips (the `--motion` family of CLI options)."""

    fps: float = 30.0  # output frame rate
    root: str = "in-place"  # "in-place" or "root-motion"
    start: float | None = None  # trim start, seconds
    end: float | None = None  # trim end, seconds
    loop: str = "auto"  # "auto", "on" or "off"
    fix_joints: tuple[str, ...] = ()  # joint names or parts: spine, head, arm_l, leg_r, ...
    foot_lock: bool = False
    joint_map: Path | None = None  # user joint map JSON (schemas/motion-map.schema.json)
    meters_per_unit: float | None = None  # override the detected units
    up_axis: str | None = None  # override the detected up axis: x, y, z, -x, -y, -z
    name: str | None = None  # clip name (default: the file's stem)
    start_pose: Path | None = None  # pose.json (schemas/pose.schema.json): clips start there
    pose_blend: float = 0.5  # seconds of lead-in from the start pose into each clip

    def __post_init__(self) -> None:
        if not self.fps > 0:
            raise UsageError(f"{self.fps}: the frame rate must be positive", option="motion.fps")
        bake.check_root_mode(self.root)
        if self.loop not in bake.LOOP_MODES:
            raise UsageError(
                f"{self.loop!r}: use one of {', '.join(bake.LOOP_MODES)}", option="motion.loop"
            )
        if self.meters_per_unit is not None and not self.meters_per_unit > 0:
            raise UsageError(
                f"{self.meters_per_unit}: metres per unit must be positive",
                option="motion.meters_per_unit",
            )
        if not (math.isfinite(self.pose_blend) and self.pose_blend >= 0):
            raise UsageError(
                f"{self.pose_blend}: the lead-in must be zero or more seconds",
                option="motion.pose_blend",
            )


@dataclass(frozen=True)
class SourceInfo:
    """What was found out about a BVH: dialect, units, axes, proportions."""

    path: str
    joints: int
    frames: int
    fps: float
    dialect: str
    units: str
    meters_per_unit: float
    units_assumed: bool
    height_units: float
    up_axis: str
    leg_length_m: float


@dataclass(frozen=True)
class Prepared:
    """A source motion in our world, ready to retarget."""

    info: SourceInfo
    jmap: JointMap
    world: SourceWorld


def joint_map_for(bvh: Bvh, map_path: Path | None) -> JointMap:
    if map_path is not None:
        return load_map(map_path, bvh.names)
    jmap = detect_dialect(bvh.names)
    if jmap is None:
        raise unmapped_error(bvh.source, bvh.names, bvh.parents)
    return jmap


def prepare(
    src: source.SourceMotion,
    jmap: JointMap,
    options: MotionOptions,
    path: str,
    raw_fps: float,
    raw_frames: int,
) -> Prepared:
    """Units, axes and world transforms (metres, +Y up, facing +Z) of a source motion."""
    up_axis = options.up_axis or jmap.up_axis
    if up_axis is not None and up_axis not in source.AXES:
        raise UsageError(f"BVH up axis {up_axis!r}: use one of {', '.join(source.AXES)}")
    leg_u, height_u = source.chain_lengths(src, jmap)
    mpu = options.meters_per_unit or jmap.meters_per_unit
    if mpu:
        units, assumed = "given", False
    else:
        units, mpu = source.detect_units(height_u)
        assumed = True
    world_raw, rest_raw = source.fk(src)
    basis, up = source.detect_basis(world_raw, jmap, up_axis, src.fps)
    world = source.to_world(world_raw, basis, mpu)
    rest = source.to_world(rest_raw, source.rest_basis(rest_raw, jmap, up), mpu)
    ends = src.end_sites * mpu
    info = SourceInfo(
        path=path,
        joints=len(src.names),
        frames=raw_frames,
        fps=raw_fps,
        dialect=jmap.dialect,
        units=units,
        meters_per_unit=float(mpu),
        units_assumed=assumed,
        height_units=float(height_u),
        up_axis=up,
        leg_length_m=float(leg_u * mpu),
    )
    return Prepared(info, jmap, SourceWorld(src.names, src.parents, world, rest, ends))


def load_source(path: str | Path, options: MotionOptions, resample: bool = True) -> Prepared:
    """Read, map, trim and (optionally) resample a BVH into our world."""
    bvh = read_bvh(path)
    jmap = joint_map_for(bvh, options.joint_map)
    src = source.from_bvh(bvh)
    src = source.trim(src, options.start, options.end)
    if resample:
        src = source.resample(src, options.fps)
    return prepare(src, jmap, options, str(path), bvh.fps, bvh.frame_count)


def source_ground(prep: Prepared) -> float:
    """Ground level of the source: the 5th percentile of its lowest foot joint's height."""
    j = prep.jmap.joints
    ks = [j[n] for n in ("foot_l", "foot_r", "ball_l", "ball_r") if n in j]
    low = prep.world.world[:, ks, 1, 3].min(axis=1)
    return float(np.percentile(low, 5))


def retarget_prepared(
    prep: Prepared, skeleton: Skeleton, options: MotionOptions, name: str
) -> tuple[Clip, np.ndarray]:
    """Rotations (toes and fingers within their anatomical limits) and root placement
    (root-motion form) → (clip, root path (T, 3))."""
    world_rot = limit_rotations(retarget_rotations(prep.world, prep.jmap, skeleton), skeleton)
    j = prep.jmap.joints
    hips = 0.5 * (
        prep.world.world[:, j["thigh_l"], :3, 3] + prep.world.world[:, j["thigh_r"], :3, 3]
    )
    ratio = bake.leg_length(skeleton) / max(prep.info.leg_length_m, 1e-9)
    pelvis, path = bake.place_body(
        world_rot, hips, source_ground(prep), ratio, skeleton, options.fps, "root-motion"
    )
    clip = bake.make_clip(name, options.fps, world_rot, pelvis, path, skeleton)
    return clip, path


def start_pose_locals(skeleton: Skeleton, options: MotionOptions) -> np.ndarray | None:
    """(J, 3, 3) local rotations of the edited start pose in `skeleton`'s joint frames, or
    None without `options.start_pose`."""
    if options.start_pose is None:
        return None
    from exporter.motion.pose import edited_locals, read_pose

    return edited_locals(skeleton, read_pose(options.start_pose, skeleton.names))


def finish(
    clip: Clip, skeleton: Skeleton, options: MotionOptions, pose: np.ndarray | None = None
) -> Clip:
    """Loop, foot lock, fixed joints (held in the start pose when one is given, read from
    `options` unless passed as `pose`) and in-place, in that order."""
    clip = bake.make_loop(clip, skeleton, options.loop)
    if options.foot_lock:
        clip = cyclic_foot_lock(clip, skeleton) if clip.loop else contact.foot_lock(clip, skeleton)
    fixed = bake.resolve_fixed(skeleton.names, tuple(options.fix_joints))
    if pose is None:
        pose = start_pose_locals(skeleton, options)
    clip = bake.fix_joints(clip, skeleton, fixed, pose)
    if options.root == "in-place":
        clip = bake.to_in_place(clip, skeleton)
    return clip


def cyclic_foot_lock(clip: Clip, skeleton: Skeleton) -> Clip:
    """Foot lock of a loop: lock three copies in a row (so contacts across the seam are one
    contact), keep the middle copy, then close the small remaining seam."""
    n = clip.frame_count - 1  # the last frame repeats the first
    rot = np.concatenate([clip.rotations[:n]] * 3 + [clip.rotations[:1]])
    tr = clip.translations.astype(np.float64)
    step = np.zeros(tr.shape[1:])
    if skeleton.names[0] != "pelvis":
        step[0, [0, 2]] = tr[-1, 0, [0, 2]] - tr[0, 0, [0, 2]]  # Root travel per cycle
    tiled = np.concatenate([tr[:n] + k * step for k in range(3)] + [tr[:1] + 3 * step])
    long = Clip(clip.name, clip.fps, rot, tiled.astype(np.float32), None, True)
    locked = contact.foot_lock(long, skeleton)
    mid = slice(n, 2 * n + 1)
    out = Clip(
        clip.name,
        clip.fps,
        locked.rotations[mid],
        (locked.translations[mid] - step).astype(np.float32),
        clip.scales,
        True,
    )
    return bake.close_loop(out, skeleton, 0, out.frame_count - 1)


def bvh_cycle(
    path: str | Path, skeleton: Skeleton, options: MotionOptions, pose: np.ndarray | None
) -> Clip:
    """A BVH retargeted and baked, fixed joints held in `pose` if given; no lead-in."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"BVH file {path} does not exist")
    prep = load_source(path, options)
    clip, _ = retarget_prepared(prep, skeleton, options, options.name or path.stem)
    return finish(clip, skeleton, options, pose)


def builtin_cycle(
    name: str, skeleton: Skeleton, options: MotionOptions, pose: np.ndarray | None
) -> Clip:
    """A built-in clip, fixed joints held in `pose` if given (else in the rest pose)."""
    clip = builtin_clip(name, skeleton, fps=options.fps, options=options)
    if pose is None:
        return clip
    return bake.fix_joints(
        clip, skeleton, bake.resolve_fixed(skeleton.names, options.fix_joints), pose
    )


def begin_in_pose(
    clip: Clip, skeleton: Skeleton, options: MotionOptions, pose: np.ndarray | None
) -> Clip:
    """The clip with a lead-in from the start pose `pose` (unchanged when None)."""
    if pose is None:
        return clip
    from exporter.motion.pose import lead_in

    return lead_in(clip, skeleton, pose, options.pose_blend)


def bvh_clip(path: str | Path, skeleton: Skeleton, options: MotionOptions | None = None) -> Clip:
    """A BVH file retargeted onto `skeleton` and baked at `options.fps`; with
    `options.start_pose` it begins in the edited pose (lead-in, not a loop)."""
    options = options or MotionOptions()
    pose = start_pose_locals(skeleton, options)
    return begin_in_pose(bvh_cycle(path, skeleton, options, pose), skeleton, options, pose)


def posed_builtin_clip(name: str, skeleton: Skeleton, options: MotionOptions | None = None) -> Clip:
    """`builtin_clip` honouring `options.start_pose` (lead-in, fixed joints in the pose)."""
    options = options or MotionOptions()
    pose = start_pose_locals(skeleton, options)
    return begin_in_pose(builtin_cycle(name, skeleton, options, pose), skeleton, options, pose)


def clips_from_options(
    skeleton: Skeleton,
    motion_paths: tuple[str | Path, ...] | list[str | Path] = (),
    clip_names: str | tuple[str, ...] | list[str] | None = None,
    options: MotionOptions | None = None,
) -> tuple[Clip, ...]:
    """Clips for `--motion PATH ...` and `--clips run,walk`: BVHs first, then built-ins.

    With neither given, the paper's default: the built-in ``run``. Clip names stay unique
    (a suffix is added on clashes). With `options.start_pose`: per motion the lead-in clip
    (its name) and, for a loop, the cycle as ``<name>_loop``; then the one-frame ``pose``.

    Examples
    --------
    >>> from exporter.body.template import load_template
    >>> skeleton = load_template().shape().skeleton()
    >>> [c.name for c in clips_from_options(skeleton, clip_names="walk,idle")]
    ['walk', 'idle']
    >>> [c.name for c in clips_from_options(skeleton)]
    ['run']
    """
    from exporter.motion.pose import STILL_NAME, still_clip

    options = options or MotionOptions()
    if isinstance(clip_names, str):
        clip_names = tuple(n.strip() for n in clip_names.split(",") if n.strip())
    names = check_clip_names(clip_names or ())
    if not motion_paths and not names:
        names = ("run",)
    out: list[Clip] = []
    used: set[str] = set()

    def unique(clip: Clip) -> Clip:
        base, k, name = clip.name, 2, clip.name
        while name in used:
            name, k = f"{base}_{k}", k + 1
        used.add(name)
        if name == clip.name:
            return clip
        return Clip(name, clip.fps, clip.rotations, clip.translations, clip.scales, clip.loop)

    pose = start_pose_locals(skeleton, options)  # a bad pose file fails before any baking
    cycles = [bvh_cycle(p, skeleton, options, pose) for p in motion_paths]
    cycles += [builtin_cycle(n, skeleton, options, pose) for n in names]
    for cycle in cycles:
        led = unique(begin_in_pose(cycle, skeleton, options, pose))
        out.append(led)
        if pose is not None and cycle.loop:
            looped = Clip(
                f"{led.name}_loop", cycle.fps, cycle.rotations, cycle.translations,
                cycle.scales, True,
            )  # fmt: skip
            out.append(unique(looped))
    if pose is not None:
        out.append(unique(still_clip(skeleton, pose, options.fps, STILL_NAME)))
    return tuple(out)
