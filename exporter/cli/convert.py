"""`wakeup convert IN OUT`: a character from USD to glTF binary, or from glTF binary to USD.

    wakeup convert character.usdz character.glb [--overwrite]
    wakeup convert character.glb character.usda [--up-axis Y|Z] [--meters-per-unit 1|0.01]
                   [--influences 4|8] [--split-clips] [--overwrite]

The formats follow the extensions: IN is .usda/.usdc/.usdz/.usd or .glb; OUT is .glb or
.usda/.usdc/.usdz. The character (mesh, skin, skeleton, material, every clip, photo camera)
is read into wakeup's `Character` and written again, so the output follows the same rules
as `wakeup build` (glTF: metres, +Y up; USD: the options above).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exporter.cli.common import add_export_arguments

USD = (".usda", ".usdc", ".usdz", ".usd")
USD_OUT = (".usda", ".usdc", ".usdz")
GLB = (".glb",)


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a character between USD (.usda/.usdc/.usdz) and glTF binary (.glb)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "input", type=Path, metavar="IN", help="a .usda/.usdc/.usdz/.usd or .glb character"
    )
    p.add_argument(
        "output", type=Path, metavar="OUT", help="the .glb or .usda/.usdc/.usdz to write"
    )
    add_export_arguments(p, usd_only_note=" (USD output only)")
    p.set_defaults(run=run)


def convert(source: Path, target: Path, args: argparse.Namespace | None = None) -> Path:
    """Read the character at `source` and write it to `target`; formats from the extensions."""
    from exporter.errors import InputError, UsageError
    from exporter.fileio import check_output

    overwrite = bool(getattr(args, "overwrite", False))
    influences = int(getattr(args, "influences", 4))
    src_ext, dst_ext = source.suffix.lower(), target.suffix.lower()
    if src_ext not in USD + GLB:
        raise UsageError(f"IN must be a USD ({', '.join(USD)}) or .glb file, not {source.name!r}")
    if dst_ext not in USD_OUT + GLB:
        raise UsageError(
            f"OUT must end in .glb or one of {', '.join(USD_OUT)}, not {target.name!r}"
        )
    if (src_ext in GLB) == (dst_ext in GLB):
        kind = "glTF" if src_ext in GLB else "USD"
        raise UsageError(
            f"{source.name} -> {target.name}: both are {kind}; convert goes between USD and .glb"
        )
    if not source.is_file():
        raise InputError(f"{source} does not exist or is not a file")
    if source.resolve() == target.resolve():
        raise UsageError("IN and OUT are the same file")
    check_output(target, overwrite)  # fail before reading

    if src_ext in GLB:
        from exporter.gltf import read_glb
        from exporter.usd import ExportOptions, write_character

        character = read_glb(source)
        options = ExportOptions(
            up_axis=getattr(args, "up_axis", "Y"),
            meters_per_unit=float(getattr(args, "meters_per_unit", 1.0)),
            max_influences=influences,
            split_clips=bool(getattr(args, "split_clips", False)),
            overwrite=overwrite,
        )
        return write_character(character, target, options)

    from exporter.gltf import write_glb
    from exporter.usd import read_character

    character = read_character(source)
    return write_glb(character, target, overwrite=overwrite, max_influences=influences)


def run(args: argparse.Namespace) -> int:
    path = convert(Path(args.input), Path(args.output), args)
    print(f"wrote {path}")
    return 0
