"""Creases and folds of a character's mesh: sharp-edge fraction and edges folded back.

The mesh is welded first (UV-seam copies of a vertex are one vertex, `weld_ids`), then every
edge shared by exactly two triangles gets its dihedral angle: the angle between the two face
normals, 0 degrees on a flat surface, 180 where one triangle folds back onto the other.
Reported per mesh: the fraction of such edges sharper than 90 degrees, the count folded past
150 degrees, and the 99th / 99.9th percentile angles.

Run on written characters (.usda/.usdc/.usdz, read with `exporter.usd.read_character`), on
the template (``--template``), or build items first (``--build FOLDER``: a photo or drawing
folder with image.*, and keypoints.json / mask.png when present, like tests/data's items)::

    uv run python tools/measure_creases.py --template --build samples/person tests/data/photos/*
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from exporter.geometry import edge_face_pairs, face_normals, weld_ids

#: Weld tolerance relative to the bounding-box diagonal (as `exporter.usd.stretch`).
WELD = 1e-6
#: A sharp edge: dihedral angle above this (degrees).
SHARP_DEG = 90.0
#: A folded edge: dihedral angle above this (degrees).
FOLD_DEG = 150.0


@dataclass(frozen=True)
class Creases:
    """Dihedral-angle figures of one welded mesh."""

    edges: int  # interior edges (two incident triangles)
    sharp_fraction: float  # of `edges`, dihedral > SHARP_DEG
    folded: int  # edges with dihedral > FOLD_DEG
    p99_deg: float
    p999_deg: float


def welded_faces(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """`faces` on welded vertex ids, triangles made degenerate by the weld dropped."""
    p = np.asarray(points, np.float64)
    diag = float(np.linalg.norm(np.ptp(p, axis=0))) if len(p) else 0.0
    f = weld_ids(p, WELD * max(diag, 1e-12))[np.asarray(faces, np.int64)]
    return f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]


def dihedral_angles(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(angles (E,) degrees, edges (E, 2)) over the edges used by exactly two of `faces`."""
    p = np.asarray(points, np.float64)
    edges, pairs = edge_face_pairs(faces)
    n = face_normals(p, np.asarray(faces, np.int64), unit=True)
    cos = np.einsum("ij,ij->i", n[pairs[:, 0]], n[pairs[:, 1]])
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), edges


def creases(points: np.ndarray, faces: np.ndarray) -> Creases:
    """The crease figures of a mesh (welded first, see the module docstring)."""
    angles, _ = dihedral_angles(points, welded_faces(points, faces))
    return Creases(
        edges=len(angles),
        sharp_fraction=float(np.mean(angles > SHARP_DEG)) if len(angles) else 0.0,
        folded=int(np.count_nonzero(angles > FOLD_DEG)),
        p99_deg=float(np.percentile(angles, 99)) if len(angles) else 0.0,
        p999_deg=float(np.percentile(angles, 99.9)) if len(angles) else 0.0,
    )


def build_item(folder: Path, texture_size: int = 256, clip_names: tuple[str, ...] = ()):
    """Build a photo/drawing folder (image.*, optional keypoints.json and mask.png) with the
    built-in clips `clip_names` (default: run)."""
    from exporter.pipeline import BuildOptions, build

    image = next(iter(sorted(folder.glob("image.*"))))
    ann, mask = folder / "keypoints.json", folder / "mask.png"
    return build(
        image,
        BuildOptions(
            annotations=ann if ann.is_file() else None,
            mask=mask if mask.is_file() else None,
            texture_size=texture_size,
            clip_names=clip_names,
        ),
    )


def _row(name: str, c: Creases) -> dict:
    out = {k: round(v, 5) if isinstance(v, float) else v for k, v in asdict(c).items()}
    return {"name": name, **out}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("assets", nargs="*", type=Path, metavar="ASSET")
    parser.add_argument("--template", action="store_true", help="measure the template body")
    parser.add_argument("--build", nargs="*", type=Path, default=(), metavar="FOLDER")
    args = parser.parse_args(argv)
    rows = []
    if args.template:
        from exporter.body.template import load_template

        mesh = load_template().shape().mesh()
        rows.append(_row("template", creases(mesh.points, mesh.faces)))
    for path in args.assets:
        from exporter.usd import read_character

        mesh = read_character(path).mesh
        rows.append(_row(str(path), creases(mesh.points, mesh.faces)))
    for folder in args.build:
        from exporter.errors import WakeupError

        try:
            mesh = build_item(folder).character.mesh
        except WakeupError as exc:
            rows.append({"name": str(folder), "error": str(exc)})
            continue
        rows.append(_row(str(folder), creases(mesh.points, mesh.faces)))
    for row in rows:
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
