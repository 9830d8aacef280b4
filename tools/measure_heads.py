"""Does a built head read as a face? Figures measured on it, and 3/4 close-ups to look at.

Figures (`face_figures`), on the built mesh in its bind pose (the photo's pose) seen through
the photo camera, some beside the same figure of the fitted template:

* ``folded`` / ``sharp_fraction``: the head's welded edges folded past 150 degrees and the
  fraction sharper than 90 (as tools/measure_creases.py, head faces only).
* With the photo's facial keypoints (nose, both eyes): ``relief_mm``, how far the nose
  stands ahead of the eyes along the camera axis (surface depth at the keypoint pixels), and
  ``template_relief_mm``, the same between the fitted template's landmark vertices;
  ``eye_fold_deg``, the largest dihedral angle on the head in a band around the eye line (a
  fold across the eyes); ``mouth_step_mm``, the largest depth jump between neighbouring
  pixel rows on the vertical profile from under the nose to above the chin (steps at the
  mouth); ``nose_offset``, how far the geometry's nose (the surface point within one eye
  distance of the nose keypoint farthest ahead of the plane through that disk) lies from
  the texture's nose (the keypoint), in eye distances, and ``template_nose_offset``, the
  same on the fitted template about its nose landmark.

Head texture figures (`head_seam`), on the built mesh and atlas: ``seam_step``, the colour
step across the rim where the front chart meets the back chart on the head, as a viewer
sees it: the head rendered from the sides (`SEAM_VIEWS`), and at every pixel of a
front face next to a back face on the same surface (depth within `SEAM_DEPTH`), the mean
|delta| (0..255, over RGB) between the mean colour of the front pixels and that of the back
pixels within `SEAM_RADIUS` pixels, lit as `close_up` shows it; ``smear``, the fraction of
the head's front surface (seen through the photo camera) showing the photo's own colours
stretched more than `SMEAR_STRETCH` times (area per photo pixel 1 / cos of the surface to the
ray; beyond 1 / `GRAZING_COS` the texture synthesises the colours instead).

`close_up` renders the head (and neck) from a yaw angle, textured or plain grey, in the bind
pose or at a frame of the character's first clip::

    uv run python tools/measure_heads.py samples/person tests/data/photos/* --out build/heads
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from measure_creases import FOLD_DEG, SHARP_DEG, build_item, dihedral_angles, welded_faces

from exporter.body.fit import posed_keypoints
from exporter.body.parts import PART_INDEX
from exporter.body.skinning import forward_kinematics, skin_points
from exporter.body.template import load_template
from exporter.maps.raster import rasterize
from exporter.motion.bake import clip_locals
from exporter.photo.keypoints import KEYPOINT_NAMES
from exporter.render import rasterize_view, shaded

HEAD = PART_INDEX["head"]
#: Radius (m) around the head joint shown in a close-up (head, neck and collar).
CLOSE_UP_RADIUS = 0.22
#: Keypoints below this confidence are not used (as the head pose correction).
MIN_CONFIDENCE = 0.3
#: Half height of the eye band, and the mouth profile's span below the nose, in eye distances.
EYE_BAND = 0.3
MOUTH_SPAN = (0.2, 0.7)
#: Seam step: yaws (degrees) the head is seen from, raster side, neighbourhood radius
#: (pixels) and the largest depth gap (m) between front and back pixels on one surface.
SEAM_VIEWS = (90.0, -90.0, 135.0, -135.0)
SEAM_SIZE = 400
SEAM_RADIUS = 4
SEAM_DEPTH = 0.01
#: Smear: photo colours stretched more than this (1 / cos of the surface to the ray).
SMEAR_STRETCH = 3.0


@dataclass(frozen=True)
class FaceFigures:
    """Face-likeness figures of one built head (see the module docstring); None: no keypoints."""

    folded: int
    sharp_fraction: float
    relief_mm: float | None = None
    template_relief_mm: float | None = None
    eye_fold_deg: float | None = None
    mouth_step_mm: float | None = None
    nose_offset: float | None = None
    template_nose_offset: float | None = None

    def rounded(self) -> dict:
        """The figures as a plain dict, floats to three decimals."""
        return {k: round(v, 3) if isinstance(v, float) else v for k, v in asdict(self).items()}


def posed_points(character, frame: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(mesh points, joint world transforms) in the bind pose (None) or at `frame` of the first
    clip."""
    sk = character.skeleton
    if frame is None:
        return np.asarray(character.mesh.points, np.float64), sk.bind_world
    world = forward_kinematics(sk.parents, clip_locals(character.clips[0])[frame])
    return skin_points(character.mesh.points, character.skin, sk.bind_world, world), world


def close_up(
    character, view: float, frame: int | None = None, textured: bool = True, size: int = 360
) -> np.ndarray:
    """RGB close-up of the head from yaw `view` (degrees, 0 = front), cropped to the head."""
    import cv2

    pts, world = posed_points(character, frame)
    centre = world[character.skeleton.names.index("head")][:3, 3]
    near = np.linalg.norm(pts - centre, axis=1) < CLOSE_UP_RADIUS
    faces = character.mesh.faces[near[character.mesh.faces].all(1)]
    mesh = character.mesh
    colour = {"uvs": mesh.uvs, "texture": character.material.base_color_texture}
    tile = shaded(pts, faces, view=view, size=2 * size, **(colour if textured else {}))
    rows, cols = np.nonzero((tile < 250).any(-1))
    tile = tile[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
    scale = size / max(tile.shape[:2])
    tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    out = np.full((size, size, 3), 255, np.uint8)
    out[: tile.shape[0], : tile.shape[1]] = tile
    return out


def _head_faces(mesh) -> np.ndarray:
    labels = np.asarray(mesh.part_labels)
    return np.asarray(mesh.faces)[(labels[mesh.faces] == HEAD).all(1)]


def _depth_at(depth: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Raster depth at the pixels holding the points `xy` (N, 2); NaN where empty."""
    h, w = depth.shape
    c = np.clip(np.floor(xy[:, 0]).astype(int), 0, w - 1)
    r = np.clip(np.floor(xy[:, 1]).astype(int), 0, h - 1)
    d = depth[r, c].astype(np.float64)
    return np.where(np.isfinite(d), d, np.nan)


def _mouth_step(nose: np.ndarray, eyes: np.ndarray, depth: np.ndarray) -> float:
    """The largest depth jump between neighbouring pixel rows of a depth raster on the
    vertical through the `nose` pixel, `MOUTH_SPAN` eye distances below it."""
    ed = float(np.linalg.norm(eyes[0] - eyes[1]))
    y = np.arange(nose[1] + MOUTH_SPAN[0] * ed, nose[1] + MOUTH_SPAN[1] * ed)
    profile = _depth_at(depth, np.stack([np.full_like(y, nose[0]), y], 1))
    return float(np.nanmax(np.abs(np.diff(profile)))) if len(profile) > 1 else 0.0


def _nose_offset(raster, faces, labels, nose: np.ndarray, ed: float) -> float:
    """Distance, in eye distances `ed`, from the `nose` pixel to the geometry's nose tip: the
    head surface point of `raster` within one eye distance of it that stands farthest ahead
    of the plane fitted to that disk's depths (so a head turned or tilted as a whole does not
    move it)."""
    h, w = raster.depth.shape
    yy, xx = np.mgrid[0:h, 0:w]
    on_head = raster.mask & (labels[faces[np.maximum(raster.tri, 0), 0]] == HEAD)
    dx, dy = xx + 0.5 - nose[0], yy + 0.5 - nose[1]
    disk = on_head & (dx**2 + dy**2 < ed**2)
    a = np.stack([dx[disk], dy[disk], np.ones(int(disk.sum()))], 1)
    z = raster.depth[disk].astype(np.float64)
    ahead = a @ np.linalg.lstsq(a, z, rcond=None)[0] - z
    k = int(np.argmax(ahead))
    return float(np.hypot(dx[disk][k], dy[disk][k]) / ed)


def seam_step(points, faces, face_side, uvs, texture, views=SEAM_VIEWS) -> float:
    """Mean colour step (0..255) across the front/back rim of a textured mesh as `shaded`
    shows it from `views` (see the module docstring); `face_side` (F,) 0 front, 1 back."""
    import cv2

    # only the faces' vertices: the views are framed on the points' bounds
    used, faces = np.unique(np.asarray(faces, np.int64), return_inverse=True)
    faces = faces.reshape(-1, 3)
    points, uvs = np.asarray(points)[used], np.asarray(uvs)[used]
    side_of = np.asarray(face_side, np.int8)
    k = np.ones((2 * SEAM_RADIUS + 1,) * 2, np.float32)
    steps = []
    for view in views:
        raster, _ = rasterize_view(points, faces, view, SEAM_SIZE, closed=True)
        colour = shaded(
            points, faces, view=view, size=SEAM_SIZE, uvs=uvs, texture=texture, closed=True
        ).astype(np.float32)
        m = raster.mask
        side = np.full(m.shape, -1, np.int8)
        side[m] = side_of[raster.tri[m]]
        depth = np.where(m, raster.depth, 1e9)
        means = []
        for s in (0, 1):
            w = (side == s).astype(np.float32)
            n = cv2.filter2D(w, -1, k, borderType=cv2.BORDER_CONSTANT)
            c = cv2.filter2D(colour * w[..., None], -1, k, borderType=cv2.BORDER_CONSTANT)
            means.append((c / np.maximum(n, 1e-6)[..., None], n))
        # front pixels with a back pixel beside them on the same surface
        rim = np.zeros(m.shape, bool)
        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            nb_side = np.roll(side, (dr, dc), (0, 1))
            nb_depth = np.roll(depth, (dr, dc), (0, 1))
            rim |= (side == 0) & (nb_side == 1) & (np.abs(nb_depth - depth) < SEAM_DEPTH)
        rim &= (means[0][1] > 0) & (means[1][1] > 0)
        if rim.any():
            steps.append(np.abs(means[0][0][rim] - means[1][0][rim]).mean(1))
    return float(np.concatenate(steps).mean()) if steps else 0.0


def head_seam(result) -> dict:
    """``seam_step`` and ``smear`` of a `BuildResult`'s head (see the module docstring)."""
    from exporter.texture.synth import GRAZING_COS, _vertex_normal_cos

    mesh = result.character.mesh
    faces = np.asarray(mesh.faces, np.int64)
    labels = np.asarray(mesh.part_labels)
    head = (labels[faces] == HEAD).all(1)
    pts = np.asarray(mesh.points, np.float64)
    side = np.asarray(result.recon.surface.face_side)  # the split mesh keeps the faces' order
    texture = result.character.material.base_color_texture
    step = seam_step(pts, faces[head], side[head], mesh.uvs, texture)
    camera = result.fit.camera
    front = rasterize(pts, faces, camera, closed=True)
    cos = _vertex_normal_cos(pts, faces, np.asarray(mesh.normals, np.float64), front, camera)
    on_head = front.mask & (labels[faces[np.maximum(front.tri, 0), 0]] == HEAD)
    area = np.where(on_head, 1.0 / np.maximum(cos, 1e-3), 0.0)  # surface area per pixel
    # the photo's own colours: the grazing band (GRAZING_COS) is refilled
    smeared = (cos > GRAZING_COS) & (cos < 1.0 / SMEAR_STRETCH)
    return {"seam_step": step, "smear": float(area[smeared].sum() / max(area.sum(), 1e-12))}


def face_figures(result) -> FaceFigures:
    """The figures of a `BuildResult` (see the module docstring)."""
    mesh = result.character.mesh
    points = np.asarray(mesh.points, np.float64)
    head = welded_faces(points, _head_faces(mesh))
    angles, edges = dihedral_angles(points, head)
    folded = int(np.count_nonzero(angles > FOLD_DEG))
    sharp = float(np.mean(angles > SHARP_DEG)) if len(angles) else 0.0
    kp = np.asarray(result.subject.keypoints, np.float64)
    rows = [KEYPOINT_NAMES.index(n) for n in ("nose", "left_eye", "right_eye")]
    if np.any(kp[rows, 2] < MIN_CONFIDENCE):
        return FaceFigures(folded, sharp)
    camera = result.fit.camera
    nose, eyes = kp[rows[0], :2], kp[rows[1:], :2]
    ed = float(np.linalg.norm(eyes[0] - eyes[1]))
    built = rasterize(points, mesh.faces, camera)
    at = _depth_at(built.depth, kp[rows, :2])
    relief = float(np.mean(at[1:]) - at[0])
    # The template's landmarks: its eye vertices lie on the lower lids' margins.
    landmarks = posed_keypoints(result.fit)[rows]
    t_at = camera.depth(landmarks)
    q = camera.project(landmarks)
    template = rasterize(result.fit.points, result.recon.front.faces, camera)
    # Fold across the eyes: dihedral angles of head edges whose middle projects in the band.
    mid = camera.project(points[edges].mean(1))
    margin = np.array([0.5, EYE_BAND]) * ed
    lo, hi = eyes.min(0) - margin, eyes.max(0) + margin
    band = np.all((mid >= lo) & (mid <= hi), axis=1)
    eye_fold = float(angles[band].max()) if band.any() else 0.0
    t_labels = load_template().part_labels
    offset = _nose_offset(built, np.asarray(mesh.faces), np.asarray(mesh.part_labels), nose, ed)
    t_faces = np.asarray(result.recon.front.faces)
    t_offset = _nose_offset(template, t_faces, t_labels, q[0], float(np.linalg.norm(q[1] - q[2])))
    return FaceFigures(
        folded,
        sharp,
        relief_mm=1000 * relief,
        template_relief_mm=1000 * float(np.mean(t_at[1:]) - t_at[0]),
        eye_fold_deg=eye_fold,
        mouth_step_mm=1000 * _mouth_step(nose, eyes, built.depth),
        nose_offset=offset,
        template_nose_offset=t_offset,
    )


def contact_sheet(character, views=(35.0, -35.0), frame: int | None = None) -> np.ndarray:
    """Textured and grey close-ups from each yaw in `views` side by side, bind pose first, then
    the first clip's frame `frame` (a third of the way in when None)."""
    from exporter.render import grid

    run = character.clips[0].frame_count // 3 if frame is None else frame
    tiles = [
        close_up(character, v, at, textured)
        for at in (None, run)
        for textured in (True, False)
        for v in views
    ]
    return grid(tiles, 2 * len(views))


def main(argv: list[str] | None = None) -> int:
    import cv2

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, metavar="FOLDER")
    parser.add_argument("--out", type=Path, help="write <folder name>.png close-ups here")
    args = parser.parse_args(argv)
    for folder in args.folders:
        result = build_item(folder, texture_size=1024)
        seam = {k: round(v, 3) for k, v in head_seam(result).items()}
        print(json.dumps({"name": str(folder), **face_figures(result).rounded(), **seam}))
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
            sheet = contact_sheet(result.character)
            cv2.imwrite(str(args.out / f"{folder.name}.png"), sheet[..., ::-1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
