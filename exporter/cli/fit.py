"""`wakeup fit PHOTO --out DIR`: the template's shape, pose and camera fitted to a photo.

Analyses the photo (person mask and 2D pose, or the given `--annotations` / `--mask`), fits
the template to it and writes `fit.json` (schema `schemas/fit.schema.json`) and
`fit_overlay.png` (the fitted template over the photo, observed keypoints filled, fitted
ones as rings) into DIR, all at once: DIR appears complete or not at all.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exporter.cli.common import add_photo_arguments, check_person_option
from exporter.fileio import atomic_path, check_output


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit",
        help="fit the template's shape, pose and camera to a photo",
        description=__doc__.splitlines()[0],
    )
    add_photo_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out folder")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.body.fit import fit_body
    from exporter.body.fit_io import draw_fit_overlay, fit_json
    from exporter.photo.analyze import analyze
    from exporter.photo.annotations import relative_path
    from exporter.png import encode_png

    check_person_option(args)
    check_output(args.out, args.overwrite)
    subject = analyze(args.photo, args.annotations, args.mask, args.person).subject
    fit = fit_body(subject)
    with atomic_path(args.out, args.overwrite) as tmp:
        tmp.mkdir()
        photo_ref = relative_path(args.photo, args.out)
        (tmp / "fit.json").write_text(fit_json(fit, subject.keypoints, photo_ref, subject.source))
        overlay = draw_fit_overlay(subject.image, fit, subject.keypoints)
        (tmp / "fit_overlay.png").write_bytes(encode_png(overlay))
    for w in subject.warnings:
        print(f"wakeup: warning: {w}", file=sys.stderr)
    r = fit.residuals
    print(
        f"{args.out}: keypoint error {r['mean_px']:.1f} px ({r['mean_percent_height']:.2f} % of "
        f"the person's height), height {fit.body.points[:, 1].max():.2f} m, focal "
        f"{fit.camera.focal_px:.0f} px"
        + (f", silhouette IoU {r['silhouette_iou']:.2f}" if "silhouette_iou" in r else "")
    )
    return 0
