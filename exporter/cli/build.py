"""`wakeup build PHOTO --out DIR`: the whole job, photo to animated, validated character.

    wakeup build PHOTO --out DIR [--annotations F] [--mask M] [--labels L] [--person N]
                 [--motion BVH]... [--clips run,walk,...] [--triangles N]
                 [--texture-size N] [--back mirror|inpaint] [--body auto|neutral|female|male]
                 [--format usdz,usda,glb]
                 [--profile core,arkit,...] [--up-axis Y|Z] [--meters-per-unit 1|0.01]
                 [--influences 4|8] [--split-clips] [--ar-scene] [--debug-dir D]
                 [--overwrite] [--quiet | --progress text|json]

Writes DIR/character.usdz, character.usda (+ textures/), character.glb, report.json,
preview.png and background.png (with --ar-scene also scene.usdz: the character in front of
its photo, for AR viewers). DIR appears complete or not at all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exporter.cli.common import add_photo_arguments, check_person_option, csv_list
from exporter.errors import UsageError


def add_build_arguments(p: argparse.ArgumentParser) -> None:
    """The options `build` and `demo` share."""
    p.add_argument("--out", type=Path, help="output folder")
    add_item_options(p)
    p.add_argument("--debug-dir", type=Path, metavar="D", help="write every stage's pictures here")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument(
        "--progress",
        choices=("text", "json"),
        default="text",
        help="progress on stderr: a line per stage, or JSON events",
    )
    from exporter.cli.common import add_overwrite_argument

    add_overwrite_argument(p)


def add_item_options(p: argparse.ArgumentParser) -> None:
    """What to build from one photo: the options `build` shares with `batch build` (where
    they apply to every item and a manifest row may override them)."""
    from exporter.cli.common import add_export_arguments
    from exporter.cli.motion import add_clip_options, add_clips_argument

    p.add_argument(
        "--motion",
        action="append",
        default=[],
        type=Path,
        metavar="BVH",
        help="BVH mocap file to retarget and bake (repeatable)",
    )
    add_clips_argument(p)
    # No defaults here: unset values take `BuildOptions`' (the figures in the help are
    # checked against it by tests/test_api.py).
    p.add_argument("--triangles", type=int, help="triangle budget, at least 500 (default 20000)")
    p.add_argument(
        "--texture-size",
        type=int,
        help="atlas size in pixels, a power of two from 64 to 8192 (default 2048)",
    )
    p.add_argument(
        "--back",
        choices=("mirror", "inpaint"),
        default="mirror",
        help="back texture: mirrored front (default) or inpainted per body part",
    )
    p.add_argument(
        "--body",
        choices=("auto", "neutral", "female", "male"),
        default="auto",
        help="body shape: neutral unless the silhouette's proportions clearly say female or "
        "male (auto, default), or the one given",
    )
    p.add_argument(
        "--format",
        default="usdz,usda,glb",
        metavar="LIST",
        help="assets to write, from usdz, usda, glb (default: all three)",
    )
    p.add_argument(
        "--profile",
        default=None,
        metavar="LIST",
        help="validation profiles the asset must pass "
        "(default core,arkit,unreal,unity,blender,gltf)",
    )
    p.add_argument("--no-validate", action="store_true", help="skip validating the output")
    p.add_argument(
        "--ar-scene",
        action="store_true",
        help="also write scene.usdz: the character standing in front of its photo (the person "
        "removed), anchored to the floor, for AR Quick Look and other AR viewers",
    )
    add_export_arguments(p, overwrite=False)
    add_clip_options(p)


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "build",
        help="photo to rigged, textured, animated character",
        description=__doc__.split("\n\n")[0],
    )
    add_photo_arguments(p)
    p.add_argument(
        "--labels",
        type=Path,
        help="corrected body-part label map (labels.png saved by `wakeup edit`, photo size)",
    )
    add_build_arguments(p)
    p.set_defaults(run=run)


def item_options(args: argparse.Namespace, annotations, mask):
    """(`BuildOptions`, `SaveOptions`) from parsed `add_item_options` arguments; the option
    classes raise UsageError for values out of range."""
    from exporter.cli.motion import options_from_args
    from exporter.output import SaveOptions
    from exporter.pipeline import BuildOptions

    given = {"triangles": args.triangles, "texture_size": args.texture_size}
    save = SaveOptions(
        formats=csv_list(args.format),
        profiles=csv_list(args.profile) or None,
        up_axis=args.up_axis,
        meters_per_unit=args.meters_per_unit,
        split_clips=args.split_clips,
        overwrite=getattr(args, "overwrite", False),
        debug_dir=getattr(args, "debug_dir", None),
        validate=not args.no_validate,
        ar_scene=args.ar_scene,
    )
    options = BuildOptions(
        annotations=annotations,
        mask=mask,
        person=getattr(args, "person", None),
        motion_paths=tuple(args.motion),
        clip_names=csv_list(args.clips),
        motion=options_from_args(args),
        max_influences=args.influences,
        back=args.back,
        body=args.body,
        labels=getattr(args, "labels", None),
        **{k: v for k, v in given.items() if v is not None},
    )
    return options, save


def run_build(args: argparse.Namespace, photo: Path, annotations, mask) -> int:
    from exporter.fileio import check_input_file, check_output, remove_leftovers

    if args.out is None:
        raise UsageError("--out DIR is required")
    # the commonest mistakes fail before the pipeline's imports (about a second, cold)
    check_output(args.out, args.overwrite)
    check_input_file(photo, "photo")

    from exporter.lock import folder_lock
    from exporter.output import save_build, skip_notes
    from exporter.pipeline import build
    from exporter.progress import Progress

    options, save = item_options(args, annotations, mask)
    progress = Progress(mode="quiet" if args.quiet else args.progress)
    with folder_lock(args.out) as stale:  # before anything is written: a second writer fails
        if stale is not None:  # a killed build's temporaries
            remove_leftovers(args.out)
        check_output(args.out, args.overwrite)
        result = build(photo, options, progress)
        report = save_build(result, args.out, save, progress)
    if not args.quiet:
        for line in skip_notes(report["validation"]):
            if args.progress == "json":  # every stderr line but the summary is an event
                progress.info(line.removeprefix("note: "))
            else:
                print(line, file=sys.stderr)
        m = report["metrics"]
        print(
            f"wrote {args.out}/ ({', '.join(report['assets'])}): {m['vertices']} vertices, "
            f"{len(result.character.clips)} clip(s), silhouette IoU {m['silhouette_iou']:.3f}",
            file=sys.stderr if args.progress == "json" else sys.stdout,
        )
    return 0


def run(args: argparse.Namespace) -> int:
    check_person_option(args)
    return run_build(args, args.photo, args.annotations, args.mask)
