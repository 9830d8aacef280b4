"""Write the shipped demo sample `samples/person/` (a synthetic photo with known truth).

The template, shaped and in a natural frontal pose, is rendered through a known camera with
simple shading and procedural clothes: a striped shirt over the torso and upper arms,
trousers, shoes; the clothes' silhouette is a few pixels wider than the body, like cloth.
Writes `image.png`, `mask.png`, `keypoints.json` (canonical keypoint names) and `truth.json`
(shape sliders, pose, camera, image size). Deterministic: the same code writes the same bytes.

``uv run python tools/make_sample.py [OUT_DIR]`` (default: samples/person beside tools/).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

import make_synthetic as ms

from exporter.body.macros import ShapeParams
from exporter.fileio import atomic_path
from exporter.maps.raster import rasterize
from exporter.photo.keypoints import KEYPOINT_NAMES
from exporter.png import encode_png

SIZE = (512, 768)
PARAMS = ShapeParams(gender=0.7, age=0.5, muscle=0.55, weight=0.55, height=0.55, proportions=0.6)
POSE = "natural"
CLOTH_GROW_PX = 4  # how far the clothes stand off the body in the image
SKIN = (0.86, 0.67, 0.55)
SHIRT, STRIPE = (0.20, 0.45, 0.70), (0.92, 0.92, 0.88)
TROUSERS, SHOES, HAIR = (0.22, 0.22, 0.30), (0.30, 0.18, 0.10), (0.18, 0.12, 0.08)
STRIPE_PERIOD = 0.07  # metres of height per stripe pair


def clothing(body, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex (colour (V, 3) in [0, 1], garment id (V,): 0 skin, 1 shirt, 2 trousers)."""
    names = body.names
    dominant = np.array([names[j] for j in body.skin.indices[:, 0]])
    shirt = np.isin(dominant, ["pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l",
                               "clavicle_r", "upperarm_l", "upperarm_r"])  # fmt: skip
    legs = np.char.startswith(dominant, "thigh") | np.char.startswith(dominant, "calf")
    feet = np.char.startswith(dominant, "foot") | np.char.startswith(dominant, "ball")
    top = points[:, 1].max()
    head = dominant == "head"
    nose_z = points[head, 2].max()
    crown = points[:, 1] > top - 0.045
    back = (points[:, 1] > top - 0.15) & (points[:, 2] < nose_z - 0.12)
    hair = head & (crown | back)
    colour = np.tile(np.array(SKIN), (len(points), 1))
    stripes = (np.floor(points[:, 1] / (STRIPE_PERIOD / 2)) % 2).astype(bool)
    colour[shirt] = np.where(stripes[shirt, None], STRIPE, SHIRT)
    colour[legs] = TROUSERS
    colour[feet] = SHOES
    colour[hair] = HAIR
    garment = np.zeros(len(points), np.int8)
    garment[shirt] = 1
    garment[legs] = 2
    return colour, garment


def make() -> dict:
    """The sample's files as {name: bytes}."""
    body, rot, _world, points = ms.posed(PARAMS, POSE)
    cam = ms.camera_for(points, *SIZE, focal_per_side=1.2, yaw_deg=0.0, pitch_deg=4.0, fill=0.86)
    colour, garment = clothing(body, points)
    s = ms.synthetic(POSE, PARAMS, SIZE, camera=cam, colors=colour)
    # clothes stand off the body: grow each garment's pixels outwards over the background
    r = rasterize(points, body.faces, cam)
    tri_garment = garment[body.faces[:, 0]]
    image, mask = s.image.copy(), s.mask.copy()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * CLOTH_GROW_PX + 1,) * 2)
    for g, rgb in ((2, TROUSERS), (1, SHIRT)):
        region = (r.tri >= 0) & (tri_garment[np.maximum(r.tri, 0)] == g)
        grown = cv2.dilate(region.astype(np.uint8), kernel).astype(bool) & ~mask
        shade = np.asarray(rgb) * 0.8 * 255
        image[grown] = shade.round().astype(np.uint8)
        mask |= grown
    image = cv2.GaussianBlur(image, (3, 3), 0.6)  # soften the aliasing like a camera would
    kp = {n: [round(float(x), 3), round(float(y), 3), 1.0] for n, (x, y, _) in
          zip(KEYPOINT_NAMES, s.keypoints, strict=True)}  # fmt: skip
    moved = [j for j in range(len(body.names)) if not np.allclose(rot[j], np.eye(3))]
    truth = {
        "image": {"width": SIZE[0], "height": SIZE[1]},
        "shape": PARAMS.as_dict(),
        "pose": {
            body.names[j]: {
                "rotvec": np.round(Rotation.from_matrix(rot[j]).as_rotvec(), 6).tolist(),
                "quaternion_wxyz": np.round(
                    Rotation.from_matrix(rot[j]).as_quat(scalar_first=True), 6
                ).tolist(),
            }
            for j in moved
        },
        "pose_convention": "rotation in each joint's rest frame: local = rest_local @ R",
        "camera": {
            "focal_px": round(cam.focal_px, 6),
            "principal": list(cam.principal),
            "world_from_camera": np.round(cam.world_from_camera, 9).tolist(),
        },
        "height_m": round(float(body.points[:, 1].max()), 6),
        "clothing_grow_px": CLOTH_GROW_PX,
    }
    return {
        "image.png": encode_png(image),
        "mask.png": encode_png(mask),
        "keypoints.json": (
            json.dumps({"format": "wakeup", "joints": kp}, indent=1) + "\n"
        ).encode(),
        "truth.json": (json.dumps(truth, indent=1) + "\n").encode(),
    }


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "samples" / "person"
    files = make()
    with atomic_path(out, overwrite=True) as tmp:
        tmp.mkdir()
        for name, data in files.items():
            (tmp / name).write_bytes(data)
    print(out, {k: len(v) for k, v in files.items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
