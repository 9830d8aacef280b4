"""Options several commands share, declared once so they read and behave the same."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_export_arguments(
    p: argparse.ArgumentParser, usd_only_note: str = "", overwrite: bool = True
) -> None:
    """USD/glTF export options: up axis, units, influences, per-clip files, and (unless
    `overwrite` is False) --overwrite."""
    g = p.add_argument_group("export options")
    g.add_argument(
        "--up-axis",
        choices=("Y", "Z"),
        default="Y",
        help=f"USD up axis: Y (default; Apple, Unity) or Z (Unreal, Blender){usd_only_note}",
    )
    g.add_argument(
        "--meters-per-unit",
        type=float,
        choices=(1.0, 0.01),
        default=1.0,
        metavar="1|0.01",
        help=f"USD scene unit: metres (default) or centimetres (Unreal){usd_only_note}",
    )
    g.add_argument(
        "--influences",
        type=int,
        choices=(4, 8),
        default=4,
        metavar="4|8",
        help="joint influences per vertex (default 4)",
    )
    g.add_argument(
        "--split-clips",
        action="store_true",
        help="also write one .usda per clip, binding only that clip (Blender and Unreal "
        f"import only the bound animation){usd_only_note}",
    )
    if overwrite:
        add_overwrite_argument(g)


def add_overwrite_argument(p) -> None:
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")


def export_options(args: argparse.Namespace):
    """The USD writer's `ExportOptions` from `add_export_arguments` arguments."""
    from exporter.usd import ExportOptions

    return ExportOptions(
        up_axis=args.up_axis,
        meters_per_unit=args.meters_per_unit,
        max_influences=args.influences,
        split_clips=args.split_clips,
        overwrite=args.overwrite,
    )


def add_photo_arguments(p: argparse.ArgumentParser) -> None:
    """The photo and the user's corrections of its automatic analysis."""
    p.add_argument("photo", type=Path, help="photo or drawing of one whole, fairly frontal person")
    p.add_argument(
        "--annotations",
        type=Path,
        help="keypoints to use instead of detection: subject.json, COCO, OpenPose BODY_25, "
        "MediaPipe-33, MPII or keypoints.json / char_cfg.yaml",
    )
    p.add_argument("--mask", type=Path, help="person mask image to use (white = person)")
    p.add_argument("--person", type=int, help="which person when there are several (1 = leftmost)")


def check_person_option(args: argparse.Namespace) -> None:
    """`--person` counts from 1."""
    from exporter.errors import UsageError

    if args.person is not None and args.person < 1:
        raise UsageError(f"--person must be 1 or more (1 = leftmost), got {args.person}")


#: The flag of each library option whose name does not follow from its field's name
#: (``texture_size`` -> ``--texture-size``); nested options by their path in `BuildOptions`.
FLAGS = {
    "clip_names": "--clips",
    "motion_paths": "--motion",
    "max_influences": "--influences",
    "formats": "--format",
    "profiles": "--profile",
    "motion.meters_per_unit": "--units",
    "motion.up_axis": "--bvh-up",
    "motion.joint_map": "--motion-map",
    "motion.start_pose": "--pose",
}


def flag(option: str) -> str:
    """The CLI flag that sets a library option (`WakeupError.option`).

    Examples
    --------
    >>> flag("texture_size"), flag("clip_names"), flag("motion.fps")
    ('--texture-size', '--clips', '--fps')
    """
    return FLAGS.get(option, "--" + option.rpartition(".")[2].replace("_", "-"))


def error_message(exc: Exception) -> str:
    """The message of a library error as the command line says it: the options' flags in
    place of their library names.

    Examples
    --------
    >>> from exporter.errors import OperatingRangeError
    >>> error_message(OperatingRangeError("no overlap", see=("annotations", "mask")))
    'no overlap (see: --annotations, --mask)'
    """
    render = getattr(exc, "render", None)
    return str(exc) if render is None else render(flag)


def csv_list(text: str | None) -> tuple[str, ...]:
    """`a, b,c` -> ("a", "b", "c"): the comma lists of --clips, --format, --fix-joints, ..."""
    return tuple(s.strip() for s in (text or "").split(",") if s.strip())
