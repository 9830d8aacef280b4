"""`wakeup demo`: `build` on the shipped sample (a person made from the template itself).

Writes ./wakeup-demo/ unless --out says otherwise; replaces an earlier demo output.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exporter.cli.build import add_build_arguments, run_build
from exporter.resources import SAMPLES

SAMPLE = SAMPLES / "person"


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="build the shipped sample into ./wakeup-demo/",
        description=__doc__.splitlines()[0],
    )
    add_build_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.errors import InputError

    if not (SAMPLE / "image.png").is_file():
        raise InputError(f"the shipped sample is missing from {SAMPLE} (a broken install?)")
    if not args.clips and not args.motion:
        args.clips = "run,walk,jump,idle"
    if args.out is None:
        args.out = Path("wakeup-demo")
        args.overwrite = True
    return run_build(args, SAMPLE / "image.png", SAMPLE / "keypoints.json", SAMPLE / "mask.png")
