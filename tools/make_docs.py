"""Write docs/stages/: one short page per stage of the build, made from the code itself.

    uv run python tools/make_docs.py [--out docs/stages]

Each page says what the stage does (its room's docstring), what goes in and comes out (the
fields of the dataclasses it hands on) and shows its `--debug-dir` pictures of the shipped
sample, built here with the options below. Run it after changing a stage; the markdown is
checked against the code by tests/test_make_docs.py, so the pages cannot go stale unseen.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import re
import sys
import typing
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SAMPLE = REPO / "samples" / "person"
#: Build options of the pictures (cheap where the pictures do not need detail).
OPTIONS = {"texture_size": 512, "clip_names": ("run",)}
#: Pictures are shrunk to this height (the pages show them small; the repository stays small).
PICTURE_PX = 256


@dataclasses.dataclass(frozen=True)
class Stage:
    name: str  # the progress stage
    room: str  # the module whose docstring says what the stage does
    takes: tuple[str, ...]  # "module:Class" handed in
    gives: tuple[str, ...]  # "module:Class" handed on
    pictures: tuple[str, ...]  # `output.stage_pictures` names, in order


STAGES = (
    Stage(
        "analyze",
        "exporter.photo",
        (),
        ("exporter.photo:Subject",),
        ("photo", "mask_skeleton"),
    ),
    Stage(
        "fit",
        "exporter.body",
        ("exporter.photo:Subject",),
        ("exporter.body.fit:BodyFit",),
        ("fit",),
    ),
    Stage(
        "maps",
        "exporter.maps",
        ("exporter.body.fit:BodyFit",),
        ("exporter.maps:View",),
        ("template_normals_front", "template_normals_back", "depth_template"),
    ),
    Stage(
        "occlusion",
        "exporter.occlusion",
        ("exporter.maps:View",),
        ("exporter.occlusion:PartLayout", "exporter.occlusion:Part"),
        (
            "labels_template",
            "labels_initial",
            "occlusion_mask",
            "labels_final",
            "contacts",
            "parts",
        ),
    ),
    Stage(
        "warp",
        "exporter.warp",
        ("exporter.occlusion:Part", "exporter.maps:View"),
        ("exporter.warp:PartWarp",),
        ("warp_grid", "warped_normals_front", "warped_normals_back", "face_alignment"),
    ),
    Stage(
        "surface",
        "exporter.surface",
        ("exporter.warp:PartWarp", "exporter.occlusion:PartLayout"),
        ("exporter.surface:SkinnedMesh",),
        ("depth_front", "mesh_front", "mesh_side", "mesh_back"),
    ),
    Stage(
        "texture",
        "exporter.texture",
        ("exporter.surface:SkinnedMesh",),
        ("exporter.texture:Textured",),
        ("atlas", "textured_front", "textured_back", "textured_photo_view"),
    ),
    Stage(
        "motion",
        "exporter.motion",
        ("exporter.character:Skeleton",),
        ("exporter.character:Clip",),
        ("animated",),
    ),
)


def resolve(ref: str) -> type:
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def summary(module: str) -> str:
    """The first paragraph of a module's docstring, on one line."""
    doc = importlib.import_module(module).__doc__ or ""
    return " ".join(doc.strip().split("\n\n")[0].split())


def field_notes(cls: type) -> dict[str, str]:
    """The trailing ``# comment`` of each field line in a dataclass's source."""
    notes = {}
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"\s+(\w+): [^#]*#\s*(.*)$", line)
        if m:
            notes[m.group(1)] = m.group(2).strip()
    return notes


def fields_table(ref: str) -> list[str]:
    """A markdown table of a dataclass's fields, their types and their comments."""
    cls = resolve(ref)
    hints = typing.get_type_hints(cls)
    notes = field_notes(cls)
    doc = " ".join((cls.__doc__ or "").strip().split("\n\n")[0].split())
    rows = [f"`{ref.partition(':')[2]}` (`{ref.partition(':')[0]}`): {doc}", ""]
    rows += ["| field | type | what |", "|---|---|---|"]
    for f in dataclasses.fields(cls):
        kind = getattr(hints.get(f.name), "__name__", None) or str(hints.get(f.name, f.type))
        what = notes.get(f.name, "").replace("|", "&#124;")
        rows.append(f"| `{f.name}` | `{kind.replace('|', '&#124;')}` | {what} |")
    return [*rows, ""]


def page(index: int, stage: Stage, debug_names: list[str]) -> str:
    lines = [f"# {index}. {stage.name}", "", summary(stage.room), ""]
    lines += [f"Room: `{stage.room.replace('.', '/')}/`; progress stage `{stage.name}`.", ""]
    lines += ["## In", ""] + (
        [x for ref in stage.takes for x in fields_table(ref)] or ["The photo file.", ""]
    )
    lines += ["## Out", ""] + [x for ref in stage.gives for x in fields_table(ref)]
    lines += ["## On the sample", ""]
    for name in stage.pictures:
        if name in debug_names:
            n = debug_names.index(name)
            lines += [
                f"![{name}](img/{name}.png)",
                "",
                f"`--debug-dir` file `{n:02d}_{name}.png`",
                "",
            ]
    return "\n".join(lines).rstrip("\n") + "\n"


def index_page() -> str:
    lines = ["# Stages of a build", ""]
    lines += [
        "Generated by `tools/make_docs.py` from the code and a build of `samples/person`.",
        "",
    ]
    lines += [f"{i}. [{s.name}]({i:02d}_{s.name}.md)" for i, s in enumerate(STAGES, 1)]
    return "\n".join(lines) + "\n"


def small(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    if h <= PICTURE_PX:
        return img
    size = (max(1, round(w * PICTURE_PX / h)), PICTURE_PX)
    return cv2.resize(np.ascontiguousarray(img), size, interpolation=cv2.INTER_AREA)


def pictures() -> dict[str, np.ndarray]:
    """The sample's stage pictures, as `--debug-dir` writes them."""
    from exporter import BuildOptions, build
    from exporter.output import stage_pictures

    options = BuildOptions(
        annotations=SAMPLE / "keypoints.json", mask=SAMPLE / "mask.png", **OPTIONS
    )
    return stage_pictures(build(SAMPLE / "image.png", options))


def write(out: Path, with_pictures: bool = True) -> list[Path]:
    """Write the pages (and with `with_pictures` their pictures) into `out`."""
    from exporter.png import encode_png

    out.mkdir(parents=True, exist_ok=True)
    pics = pictures()
    names = list(pics)
    written = []
    if with_pictures:
        (out / "img").mkdir(exist_ok=True)
        for stage in STAGES:
            for name in stage.pictures:
                if name in pics:
                    path = out / "img" / f"{name}.png"
                    path.write_bytes(encode_png(small(pics[name])))
                    written.append(path)
    for i, stage in enumerate(STAGES, 1):
        path = out / f"{i:02d}_{stage.name}.md"
        path.write_text(page(i, stage, names))
        written.append(path)
    (out / "README.md").write_text(index_page())
    return [*written, out / "README.md"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "stages")
    parser.add_argument("--no-pictures", action="store_true", help="write the pages only")
    args = parser.parse_args(argv)
    for path in write(args.out, not args.no_pictures):
        print(path.relative_to(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
