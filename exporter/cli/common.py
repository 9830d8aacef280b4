"""Options several commands share, declared once so they read and behave the same."""

from __future__ import annotations

import argparse


def add_export_arguments(p: argparse.ArgumentParser, usd_only_note: str = "") -> None:
    """USD/glTF export options: up axis, units, influences, per-clip files, overwrite."""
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
    g.add_argument("--overwrite", action="store_true", help="replace existing outputs")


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
