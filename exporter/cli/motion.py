"""`wakeup motion info|preview`: inspect a BVH clip and check its retargeting by eye.

    wakeup motion info CLIP.bvh [--motion-map MAP.json] [--json]
    wakeup motion preview CLIP.bvh|run|walk|jump|idle --out strip.png [--frames N]
                          [clip options] [--overwrite]

`info` prints the joints, frame rate, frame count, detected dialect, units and up axis, the
joint map, and foot sliding / penetration of the source and of the clip retargeted onto the
template. `preview` renders stick figures, source (blue) beside the retargeted template rig
(orange), front view above, side view below.

`add_clip_options` / `options_from_args` give other commands (template, build) the same clip
options.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from exporter.cli.common import csv_list


def add_clips_argument(p: argparse.ArgumentParser) -> None:
    """``--clips run,walk``: the built-in clips to bake (`build`, `template`, `batch`)."""
    p.add_argument(
        "--clips",
        default="",
        metavar="NAMES",
        help="built-in clips to bake, comma separated: run, walk, jump, idle "
        "(default: run, unless --motion is given)",
    )


def add_clip_options(p: argparse.ArgumentParser) -> None:
    """The options turning BVH files into clips (see `exporter.motion.MotionOptions`)."""
    g = p.add_argument_group("clip options")
    g.add_argument("--fps", type=float, default=30.0, help="output frame rate (default 30)")
    g.add_argument(
        "--root",
        choices=("in-place", "root-motion"),
        default="in-place",
        help="in-place: the Root joint stays put; root-motion: it carries the travel",
    )
    g.add_argument("--start", type=float, help="trim: first second to keep")
    g.add_argument("--end", type=float, help="trim: last second to keep")
    g.add_argument(
        "--loop",
        choices=("auto", "on", "off"),
        default="auto",
        help="auto: close the loop when the clip cycles; on: cut the best cycle; off",
    )
    g.add_argument(
        "--fix-joints",
        default="",
        metavar="LIST",
        help="comma list of joints or parts kept still: in the bind pose, or in the --pose "
        "pose when given (spine, head, arm_l, arm_r, leg_l, leg_r, or joint names)",
    )
    g.add_argument(
        "--pose",
        type=Path,
        metavar="POSE.json",
        help="start pose from `wakeup edit` (schemas/pose.schema.json): every clip begins in "
        "it and eases into the motion; a looping clip is also kept as NAME_loop, and a "
        "one-frame clip 'pose' holds the pose",
    )
    g.add_argument(
        "--pose-blend",
        type=float,
        default=0.5,
        metavar="SECONDS",
        help="lead-in from the --pose pose into each clip (default 0.5 s)",
    )
    g.add_argument(
        "--foot-lock", action="store_true", help="pin feet in contact and clamp them to the ground"
    )
    g.add_argument(
        "--motion-map",
        type=Path,
        metavar="JSON",
        help="joint map for BVH names wakeup does not know (schemas/motion-map.schema.json)",
    )
    g.add_argument("--units", type=float, metavar="M", help="metres per BVH unit (else detected)")
    g.add_argument(
        "--bvh-up", choices=("x", "y", "z", "-x", "-y", "-z"), help="BVH up axis (else detected)"
    )


def options_from_args(args: argparse.Namespace):
    """A `MotionOptions` from parsed `add_clip_options` arguments."""
    from exporter.motion import MotionOptions

    options = MotionOptions(
        fps=args.fps,
        root=args.root,
        start=args.start,
        end=args.end,
        loop=args.loop,
        fix_joints=csv_list(args.fix_joints),
        foot_lock=args.foot_lock,
        joint_map=args.motion_map,
        meters_per_unit=args.units,
        up_axis=args.bvh_up,
        start_pose=args.pose,
        pose_blend=args.pose_blend,
    )
    if args.pose is not None:  # a bad pose file fails before any work (the rig's names)
        from exporter.body.template import load_template
        from exporter.motion.pose import read_pose

        read_pose(args.pose, load_template().names)
    return options


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "motion",
        help="inspect a BVH clip (info) or render a stick-figure strip (preview)",
        description=__doc__.split("\n\n")[0],
    )
    msub = p.add_subparsers(dest="motion_command", required=True, parser_class=type(p))
    info = msub.add_parser("info", help="joints, frame rate, frames, dialect, units of a BVH")
    info.add_argument("bvh", type=Path)
    info.add_argument("--motion-map", type=Path, metavar="JSON")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(run=run_info)
    prev = msub.add_parser("preview", help="stick figures: source beside the retargeted rig")
    prev.add_argument("bvh", help="a BVH file, or a built-in clip name (run, walk, jump, idle)")
    prev.add_argument("--out", type=Path, required=True, help="output PNG")
    prev.add_argument("--frames", type=int, default=8, help="number of frames shown (default 8)")
    prev.add_argument("--overwrite", action="store_true")
    add_clip_options(prev)
    prev.set_defaults(run=run_preview)
    p.set_defaults(run=run_info)


def _template_skeleton():
    from exporter.body.template import load_template

    return load_template().shape().skeleton()


def describe(path: Path, map_path: Path | None = None) -> dict:
    """Everything `motion info` reports, as a JSON-ready dict."""
    from exporter.motion import MotionOptions
    from exporter.motion.bvh import read_bvh
    from exporter.motion.clips import load_source, retarget_prepared
    from exporter.motion.contact import clip_foot_metrics, source_foot_metrics

    bvh = read_bvh(path)
    options = MotionOptions(joint_map=map_path, loop="off")
    prep = load_source(path, options)
    info = prep.info
    j = prep.jmap.joints
    soles = {s: [j[n] for n in (f"foot_{s}", f"ball_{s}") if n in j] for s in ("l", "r")}
    skeleton = _template_skeleton()
    clip, _ = retarget_prepared(prep, skeleton, options, path.stem)
    return {
        "file": str(path),
        "joints": len(bvh.names),
        "joint_names": list(bvh.names),
        "fps": round(bvh.fps, 4),
        "frames": bvh.frame_count,
        "duration_s": round((bvh.frame_count - 1) * bvh.frame_time, 4),
        "dialect": info.dialect,
        "units": info.units,
        "meters_per_unit": info.meters_per_unit,
        "units_assumed": info.units_assumed,
        "height_m": round(info.height_units * info.meters_per_unit, 3),
        "up_axis": info.up_axis,
        "joint_map": {t: bvh.names[k] for t, k in j.items()},
        "source_feet_at_30fps": source_foot_metrics(prep.world.world[:, :, :3, 3], soles),
        "retargeted_feet_at_30fps": clip_foot_metrics(clip, skeleton),
    }


def run_info(args: argparse.Namespace) -> int:
    d = describe(Path(args.bvh), getattr(args, "motion_map", None))
    if getattr(args, "json", False):
        print(json.dumps(d, indent=2))
        return 0
    units = (
        f"{d['units']} ({d['meters_per_unit']:.4g} m per unit, assumed from a skeleton height "
        f"of {d['height_m']:.2f} m; override with --units)"
        if d["units_assumed"]
        else f"{d['meters_per_unit']:.4g} m per unit (given)"
    )
    src, tgt = d["source_feet_at_30fps"], d["retargeted_feet_at_30fps"]
    lines = [
        f"file:      {d['file']}",
        f"joints:    {d['joints']}",
        f"fps:       {d['fps']:g}",
        f"frames:    {d['frames']} ({d['duration_s']:.2f} s)",
        f"dialect:   {d['dialect']}",
        f"units:     {units}",
        f"up axis:   {d['up_axis']}",
        "feet:      sliding {:.2f} cm/contact frame source, {:.2f} retargeted; "
        "penetration max {:.1f} cm source, {:.1f} retargeted".format(
            src["sliding_cm_per_contact_frame"],
            tgt["sliding_cm_per_contact_frame"],
            src["penetration_cm_max"],
            tgt["penetration_cm_max"],
        ),
        "joint map: " + ", ".join(f"{t}<-{s}" for t, s in d["joint_map"].items()),
        "joint names: " + ", ".join(d["joint_names"]),
    ]
    print("\n".join(lines))
    return 0


def run_preview(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from exporter.errors import OutputError, UsageError
    from exporter.fileio import atomic_path, check_output
    from exporter.motion import BUILTIN_CLIPS
    from exporter.motion.bake import clip_world, leg_length
    from exporter.motion.clips import (
        begin_in_pose,
        finish,
        load_source,
        posed_builtin_clip,
        retarget_prepared,
        source_ground,
        start_pose_locals,
    )
    from exporter.motion.dialects import is_left
    from exporter.motion.preview import render_strip

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--out must be a .png file, not {out.name!r}")
    if args.frames < 1 or args.frames > 64:
        raise UsageError(f"--frames {args.frames}: show between 1 and 64 frames")
    check_output(out, args.overwrite)
    options = options_from_args(args)
    skeleton = _template_skeleton()
    tleft = np.array([n.endswith("_l") for n in skeleton.names])
    if args.bvh in BUILTIN_CLIPS and not Path(args.bvh).exists():
        clip = posed_builtin_clip(args.bvh, skeleton, options)
        target = clip_world(clip, skeleton)[:, :, :3, 3]
        src, sparents, sleft = target, skeleton.parents, tleft
        centres = (skeleton.names.index("pelvis"),) * 2
    else:
        prep = load_source(Path(args.bvh), options)
        clip, _ = retarget_prepared(prep, skeleton, options, Path(args.bvh).stem)
        # No loop cutting here, so that frames stay aligned with the source.
        pose = start_pose_locals(skeleton, options)
        clip = finish(clip, skeleton, replace(options, loop="off"), pose)
        lead = clip.frame_count
        clip = begin_in_pose(clip, skeleton, options, pose)
        lead = clip.frame_count - lead  # the source holds its first frame during a lead-in
        target = clip_world(clip, skeleton)[:, :, :3, 3]
        src = prep.world.world[:, :, :3, 3].copy()
        src = np.concatenate([np.repeat(src[:1], lead, 0), src])
        ratio = leg_length(skeleton) / max(prep.info.leg_length_m, 1e-9)
        src[..., 1] -= source_ground(prep)
        src *= ratio
        sparents = prep.world.parents
        centres = (prep.jmap.joints["pelvis"], skeleton.names.index("pelvis"))
        sleft = np.array([is_left(n) for n in prep.world.names])
    frames = np.unique(np.linspace(0, len(target) - 1, args.frames).round().astype(int))
    labels = tuple(f"t = {f / options.fps:.2f} s" for f in frames)
    img = render_strip(
        src,
        sparents,
        sleft,
        target,
        skeleton.parents,
        tleft,
        frames,
        labels=labels,
        centres=centres,
    )
    with atomic_path(out, args.overwrite) as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise OutputError(f"cannot write {out}")
    print(f"wrote {out}")
    return 0
