"""Detached pieces of a character's mesh: where each lies in depth against the body around it.

The paper's layered part meshes leave each arm built as its own part a connected component
of its own (an arm in front of the torso, a hand cut apart where it touches the body). Such
a piece is seen in the photo, so it must not lie behind the body it is drawn beside or over,
and where the photo shows it touching the body it must not float centimetres away in 3D.

The mesh is welded first (`measure_creases.welded_faces`), split into connected components,
and the largest is the body. Per other component (a *piece*), at the photo's camera:

* ``behind_cm``: its nearest camera depth minus the farthest depth of the rest of the mesh
  near it in the image (the rest's vertices within `NEAR` of the person's height of one of
  its vertices, projected). Above 0 the whole piece lies behind everything around it.
* ``gap_cm``: the 3D distance from the piece's vertices to the rest's nearest surface sample
  (vertices and face centres): about 0 where it touches, the distance it floats otherwise;
  `posed_gaps`: its largest over the frames of the first clip.

Run on built items (a photo or drawing folder, with keypoints.json / mask.png when present;
``--detect`` ignores them and builds from the image alone)::

    uv run python tools/measure_pieces.py --detect tests/data/photos/pixabay_businessman_suit
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from measure_creases import welded_faces

from exporter.body.parts import PART_NAMES
from exporter.character import PhotoCamera

#: The rest of the mesh is "near" a piece within this fraction of the person's projected
#: height of one of its vertices in the image.
NEAR = 0.03


@dataclass(frozen=True)
class Piece:
    """One connected component apart from the body, at the photo's camera."""

    vertices: int
    parts: dict[str, int]  # vertices per part label
    pixel: tuple[float, float]  # mean image position
    depth: tuple[float, float]  # nearest and farthest camera depth (m)
    behind_cm: float  # nearest depth minus the farthest depth of the rest near it
    gap_cm: float  # 3D distance to the rest of the mesh


def mesh_pieces(
    points: np.ndarray, faces: np.ndarray, part_labels: np.ndarray, camera: PhotoCamera
) -> list[Piece]:
    """The pieces of a mesh (every connected component but the largest), largest first."""
    p = np.asarray(points, np.float64)
    f = welded_faces(p, faces)
    n = len(p)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    used = np.unique(f)
    sizes = np.bincount(comp[used], minlength=comp.max() + 1)
    order = np.argsort(-sizes, kind="stable")
    xy, z = camera.project(p), camera.depth(p)
    height = float(np.ptp(xy[used, 1]))
    labels = np.asarray(part_labels)
    out = []
    for c in order[1:]:
        if sizes[c] == 0:
            break
        mine = used[comp[used] == c]
        rest = used[comp[used] != c]
        rest_faces = f[comp[f[:, 0]] != c]
        samples = np.concatenate([p[rest], p[rest_faces].mean(1)])
        near = cKDTree(xy[mine]).query(xy[rest], distance_upper_bound=NEAR * height)[0]
        around = z[rest][np.isfinite(near)]
        behind = z[mine].min() - around.max() if around.size else float("nan")
        gap = cKDTree(samples).query(p[mine])[0].min()
        names, counts = np.unique(labels[mine], return_counts=True)
        out.append(
            Piece(
                vertices=len(mine),
                parts={
                    PART_NAMES[k] if k >= 0 else "none": int(m)
                    for k, m in zip(names, counts, strict=True)
                },
                pixel=tuple(np.round(xy[mine].mean(0), 1).tolist()),
                depth=(round(float(z[mine].min()), 3), round(float(z[mine].max()), 3)),
                behind_cm=round(100.0 * float(behind), 2),
                gap_cm=round(100.0 * float(gap), 2),
            )
        )
    return out


def posed_gaps(character, step: int = 3) -> list[float]:
    """Per piece (as `mesh_pieces` orders them), its largest ``gap_cm`` over every `step`-th
    frame of the character's first clip, the mesh skinned to each."""
    from exporter.body.skinning import forward_kinematics, skin_points
    from exporter.motion.bake import clip_locals

    m, clip = character.mesh, character.clips[0]
    local = clip_locals(clip)
    worst: list[float] = []
    for frame in range(0, clip.frame_count, step):
        world = forward_kinematics(character.skeleton.parents, local[frame])
        points = skin_points(m.points, character.skin, character.skeleton.bind_world, world)
        gaps = [q.gap_cm for q in mesh_pieces(points, m.faces, m.part_labels, character.camera)]
        worst = gaps if not worst else [max(a, b) for a, b in zip(worst, gaps, strict=True)]
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, metavar="FOLDER")
    parser.add_argument(
        "--detect", action="store_true", help="build from the image alone (no annotations)"
    )
    args = parser.parse_args(argv)
    from exporter.pipeline import BuildOptions, build

    for folder in args.folders:
        image = next(iter(sorted(folder.glob("image.*"))))
        ann, mask = folder / "keypoints.json", folder / "mask.png"
        given = not args.detect
        options = BuildOptions(
            annotations=ann if given and ann.is_file() else None,
            mask=mask if given and mask.is_file() else None,
            texture_size=256,
        )
        m = build(image, options).character
        pieces = mesh_pieces(m.mesh.points, m.mesh.faces, m.mesh.part_labels, m.camera)
        posed = posed_gaps(m)
        print(
            json.dumps(
                {
                    "item": folder.name,
                    "pieces": [asdict(q) for q in pieces],
                    f"posed_gap_cm ({m.clips[0].name})": posed,
                }
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
