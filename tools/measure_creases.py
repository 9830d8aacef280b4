"""Creases and folds of a character's mesh: sharp-edge fraction and edges folded back.

The mesh is welded first (UV-seam copies of a vertex are one vertex, `weld_ids`), then every
edge shared by exactly two triangles gets its dihedral angle: the angle between the two face
normals, 0 degrees on a flat surface, 180 where one triangle folds back onto the other.
Reported per mesh: the fraction of such edges sharper than 90 degrees, the count folded past
150 degrees, and the 99th / 99.9th percentile angles.

Built items also get the rim wiggle (`mesh_rim_wiggle`): the row-to-row depth wiggle beside
the silhouette against the inside's, front and back, at the working camera (streaks along the
sides of head and body show there).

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
from exporter.maps.raster import rasterize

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


#: The rim band: pixels more than one and at most `RIM_PX` (working pixels) from the
#: background; the inside band the wiggle is compared with lies farther in, up to `INSIDE_PX`.
#: The outermost pixels are left out: their centres lie 0-1 px inside the contour, where a
#: smooth wall's depth goes with the square root of the distance in, and a step along a
#: pixel axis that is not exactly the contour's direction crosses that steep, curved slope.
RIM_PX = 3
INSIDE_PX = 10
#: Only pixels where the silhouette runs within this angle (degrees) of a pixel axis are
#: measured, along that axis (for the same reason: at 20 degrees a smooth wall's own
#: curvature doubles the figure beside the rim).
AXIS_DEG = 10.0


@dataclass(frozen=True)
class RimWiggle:
    """Median row-to-row depth wiggle (mm) along the silhouette, beside the rim and inside."""

    rim_mm: float
    inside_mm: float

    @property
    def ratio(self) -> float:
        """The rim's wiggle over the inside's."""
        return self.rim_mm / max(self.inside_mm, 1e-9)


def _band_wiggle(depth: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(|second difference| (N,) in the depth's unit, distance (N,) px to the background) at
    the `mask` pixels of `depth` where the silhouette runs along a pixel axis, taken along it."""
    import cv2
    from scipy import ndimage as ndi

    dist = ndi.distance_transform_edt(mask)
    soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 2.0)
    gy, gx = np.gradient(soft)
    length = np.maximum(np.hypot(gx, gy), 1e-12)
    axis = np.cos(np.radians(AXIS_DEG))
    z = np.where(mask, depth, np.nan).astype(np.float64)
    values, dists = [], []
    for along_rows, steep in ((True, np.abs(gx) / length), (False, np.abs(gy) / length)):
        zz = z if along_rows else z.T
        d2 = np.full(zz.shape, np.nan)
        d2[1:-1] = zz[:-2] - 2.0 * zz[1:-1] + zz[2:]
        d2 = d2 if along_rows else d2.T
        use = mask & (steep >= axis) & np.isfinite(d2) & (length > 1e-3)
        values.append(np.abs(d2[use]))
        dists.append(dist[use])
    return np.concatenate(values), np.concatenate(dists)


def rim_wiggle(depth: np.ndarray, mask: np.ndarray) -> RimWiggle:
    """The wiggle of a depth map (m, NaN/inf outside `mask`): median |second difference| of
    depth along the silhouette's direction in the rim band (see `RIM_PX`) and between it
    and `INSIDE_PX`."""
    mask = np.asarray(mask, bool) & np.isfinite(depth)
    value, dist = _band_wiggle(np.asarray(depth, np.float64), mask)
    rim = value[(dist > 1.0) & (dist <= RIM_PX)]
    inside = value[(dist > RIM_PX) & (dist <= INSIDE_PX)]
    return RimWiggle(
        rim_mm=1000 * float(np.median(rim)) if len(rim) else 0.0,
        inside_mm=1000 * float(np.median(inside)) if len(inside) else 0.0,
    )


def mesh_rim_wiggle(points: np.ndarray, faces: np.ndarray, camera) -> tuple[RimWiggle, RimWiggle]:
    """`rim_wiggle` of a closed mesh's front (nearest) and back (farthest) surface seen
    through `camera` (the working camera: one pixel per integrated pixel)."""
    out = []
    for farthest in (False, True):
        r = rasterize(points, faces, camera, farthest=farthest)
        out.append(rim_wiggle(r.depth, r.mask))
    return out[0], out[1]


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
            result = build_item(folder)
        except WakeupError as exc:
            rows.append({"name": str(folder), "error": str(exc)})
            continue
        mesh = result.character.mesh
        sides = mesh_rim_wiggle(mesh.points, mesh.faces, result.recon.frame.camera)
        rim = {
            f"rim_{k}_mm": [round(w.rim_mm, 3), round(w.inside_mm, 3)]
            for k, w in zip(("front", "back"), sides, strict=True)
        }
        rows.append({**_row(str(folder), creases(mesh.points, mesh.faces)), **rim})
    for row in rows:
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
