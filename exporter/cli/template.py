"""`wakeup template`: export the template body as an animated UsdSkel character.

    wakeup template --out PATH [--clips run,walk,...] [--motion BVH]... [--up-axis Y|Z]
                    [--meters-per-unit 1|0.01] [--influences 4|8] [--split-clips]
                    [--overwrite] [--debug-dir D]

The format follows the extension of PATH (.usda, .usdc, .usdz). Without --clips and --motion
the built-in run cycle is baked. --debug-dir writes `bind.png` and `clip.png` renders of the
written asset as USD itself skins it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exporter.cli.common import add_export_arguments, csv_list, export_options
from exporter.cli.motion import add_clip_options, add_clips_argument
from exporter.errors import NotImplementedYet, OutputError, UsageError
from exporter.fileio import check_output

FORMATS = (".usda", ".usdc", ".usdz")
DEBUG_RENDERS = ("bind", "clip")  # see exporter.usd.preview.skinned_points_project_world


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "template",
        help="export the template body as an animated UsdSkel character",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--out", required=True, type=Path, help="output .usda, .usdc or .usdz")
    add_clips_argument(p)
    p.add_argument(
        "--motion", action="append", default=[], type=Path, metavar="BVH", help="BVH to bake"
    )
    p.add_argument(
        "--debug-dir", type=Path, metavar="D", help="write bind-pose and clip-frame renders here"
    )
    add_export_arguments(p)
    add_clip_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.cli.motion import options_from_args
    from exporter.pipeline import template_character
    from exporter.usd import write_character

    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        raise UsageError(f"--out must end in one of {', '.join(FORMATS)}, not {out.name!r}")
    options = export_options(args)
    check_output(out, args.overwrite)  # fail before any work
    if args.debug_dir:
        for name in DEBUG_RENDERS:
            check_output(Path(args.debug_dir) / f"{name}.png", args.overwrite)
    character = template_character(
        csv_list(args.clips), tuple(args.motion), args.influences, options_from_args(args)
    )
    path = write_character(character, out, options)
    print(f"wrote {path}")
    if args.debug_dir:
        for written in write_debug_renders(path, Path(args.debug_dir), args.overwrite):
            print(f"wrote {written}")
    return 0


def write_debug_renders(asset: Path, folder: Path, overwrite: bool) -> list[Path]:
    """Render the asset's bind pose and its bound clip's middle frame, as USD skins them,
    to `folder/bind.png` and `folder/clip.png`."""
    import cv2
    import numpy as np

    from exporter.fileio import atomic_path
    from exporter.usd.preview import skinned_points_project_world

    try:
        from exporter.render import shaded
    except ImportError as exc:
        raise NotImplementedYet("--debug-dir needs exporter.render (maps room)") from exc
    frames = skinned_points_project_world(asset)
    written = []
    for name, (points, faces) in frames.items():
        target = folder / f"{name}.png"
        img = np.concatenate(
            [shaded(points, faces, view="front", size=512), shaded(points, faces, view="side")],
            axis=1,
        )
        with atomic_path(target, overwrite) as tmp:
            if not cv2.imwrite(str(tmp), img[..., ::-1]):
                raise OutputError(f"cannot write {target}")
        written.append(target)
    return written
