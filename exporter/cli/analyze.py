"""`wakeup analyze PHOTO --out DIR`: person mask and 2D pose of a photo.

Writes `subject.json` (keypoints, schema `schemas/subject.schema.json`), `mask.png` (white =
person) and `overlay.png` (mask outline and skeleton on the photo) into DIR, all at once: DIR
appears complete or not at all. Edit `subject.json` / `mask.png` and pass them back with
`--annotations` / `--mask` to correct the automatic result.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exporter.cli.common import add_photo_arguments, check_person_option
from exporter.fileio import atomic_path, check_output


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="person mask and 2D pose of a photo",
        description=__doc__.splitlines()[0],
    )
    add_photo_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out folder")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.photo.analyze import analyze
    from exporter.photo.annotations import relative_path, subject_json
    from exporter.photo.overlay import draw_overlay
    from exporter.png import encode_png

    check_person_option(args)
    check_output(args.out, args.overwrite)
    result = analyze(args.photo, args.annotations, args.mask, args.person)
    subject = result.subject
    with atomic_path(args.out, args.overwrite) as tmp:
        tmp.mkdir()
        photo_ref = relative_path(args.photo, args.out)
        (tmp / "subject.json").write_text(subject_json(subject, photo_ref, "mask.png"))
        (tmp / "mask.png").write_bytes(encode_png(subject.mask))
        overlay = draw_overlay(subject.image, subject.mask, subject.keypoints)
        (tmp / "overlay.png").write_bytes(encode_png(overlay))
    for w in subject.warnings:
        print(f"wakeup: warning: {w}", file=sys.stderr)
    found = int((subject.keypoints[:, 2] > 0).sum())
    print(
        f"{args.out}: {subject.size[0]}x{subject.size[1]}, {found}/{len(subject.keypoints)} "
        f"keypoints ({result.keypoint_source}), mask {int(subject.mask.sum())} px "
        f"({result.mask_source}); {len(subject.warnings)} warning(s)"
    )
    return 0
