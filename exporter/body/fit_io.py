"""A `BodyFit` as a document (`fit.json`, schema `schemas/fit.schema.json`) and a picture.

The document holds what a person or another tool needs to reuse or judge a fit: the shape
sliders, the per-joint pose (unit quaternions w, x, y, z in each joint's rest frame, the
`posed_locals` convention), the root translation, the posed joint positions, the photo
camera, and each keypoint's observed and fitted pixel position with its error. Numbers are
rounded so the same fit always writes the same bytes (no timings are written).
"""

from __future__ import annotations

import json
from functools import cache

import cv2
import jsonschema
import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.fit import BodyFit, posed_keypoints
from exporter.photo.keypoints import KEYPOINT_NAMES, SKELETON_EDGES
from exporter.resources import SCHEMAS

FORMAT = "wakeup.fit"
SCHEMA = SCHEMAS / "fit.schema.json"


@cache
def fit_schema() -> dict:
    return json.loads(SCHEMA.read_text())


def _r(v, nd: int = 6):
    return np.round(np.asarray(v, dtype=np.float64), nd).tolist()


def fit_to_dict(
    fit: BodyFit, keypoints: np.ndarray, image_path: str | None = None, source: str = ""
) -> dict:
    """The `fit.json` document of `fit` against the observed `keypoints` (K, 3)."""
    cam = fit.camera
    image: dict = {"width": cam.width, "height": cam.height}
    if image_path is not None:
        image["path"] = image_path
    quats = Rotation.from_matrix(fit.rotations).as_quat(scalar_first=True)
    moved = ~np.all(np.isclose(fit.rotations, np.eye(3), atol=1e-9), axis=(1, 2))
    fitted = cam.project(posed_keypoints(fit))
    kps = {}
    for i, name in enumerate(KEYPOINT_NAMES):
        if keypoints[i, 2] <= 0:
            continue
        kps[name] = {
            "observed": _r(keypoints[i], 3),
            "fitted": _r(fitted[i], 3),
            "error_px": round(float(np.linalg.norm(fitted[i] - keypoints[i, :2])), 3),
        }
    res = fit.residuals
    residuals = {
        k: round(float(res[k]), 6)
        for k in (
            "mean_px",
            "mean_percent_height",
            "max_percent_height",
            "person_height_px",
            "penetration_mm",
            "silhouette_iou",
            "template_outside_mask",
        )
        if k in res
    }
    residuals["stages"] = {
        name: {"cost": round(v["cost"], 6), "evaluations": v["evaluations"]}
        for name, v in res.get("stages", {}).items()
    }
    body = fit.body
    doc = {
        "format": FORMAT,
        "version": 1,
        "image": image,
        "source": source,
        "shape": {k: round(v, 6) for k, v in fit.params.as_dict().items()},
        "height_m": round(float(body.points[:, 1].max() - body.points[:, 1].min()), 6),
        "camera": {
            "focal_px": round(cam.focal_px, 6),
            "principal": _r(cam.principal),
            "world_from_camera": _r(cam.world_from_camera),
        },
        "root_translation": _r(fit.root_translation),
        "pose": {body.names[j]: _r(quats[j]) for j in np.flatnonzero(moved)},
        "joints": {n: _r(fit.posed_world[j, :3, 3]) for j, n in enumerate(body.names)},
        "keypoints": kps,
        "residuals": residuals,
    }
    jsonschema.validate(doc, fit_schema())
    return doc


def fit_json(fit: BodyFit, keypoints: np.ndarray, image_path: str | None = None, source: str = ""):
    """Deterministic JSON text of `fit_to_dict`."""
    return json.dumps(fit_to_dict(fit, keypoints, image_path, source), indent=1) + "\n"


def draw_fit_overlay(image: np.ndarray, fit: BodyFit, keypoints: np.ndarray) -> np.ndarray:
    """RGB uint8: the shaded template through the fitted camera blended over the photo, its
    outline, the observed keypoints (filled, with their skeleton) and the fitted ones (rings),
    each pair joined by a line."""
    from exporter.maps.raster import rasterize
    from exporter.render import shaded

    cam = fit.camera
    # The template body is closed: back faces are culled (same pictures, half the work).
    faces = fit.body.faces
    render = shaded(fit.points, faces, camera=cam, colors=_part_colours(fit), closed=True)
    tmask = rasterize(fit.points, faces, cam, closed=True).mask
    out = image.astype(np.float32).copy()
    out[tmask] = 0.45 * out[tmask] + 0.55 * render[tmask]
    out = out.round().astype(np.uint8)
    h, w = tmask.shape
    scale = max(h, w) / 800.0
    thick = max(1, round(2 * scale))
    contours, _ = cv2.findContours(tmask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, (255, 255, 255), thick, cv2.LINE_AA)
    fitted = cam.project(posed_keypoints(fit))
    index = {n: i for i, n in enumerate(KEYPOINT_NAMES)}

    def pt(p) -> tuple[int, int]:
        return round(float(p[0])), round(float(p[1]))

    for a, b in SKELETON_EDGES:
        ia, ib = index[a], index[b]
        if keypoints[ia, 2] > 0 and keypoints[ib, 2] > 0:
            cv2.line(out, pt(keypoints[ia]), pt(keypoints[ib]), (255, 210, 0), thick, cv2.LINE_AA)
    r = max(2, round(4 * scale))
    for i in range(len(KEYPOINT_NAMES)):
        if keypoints[i, 2] <= 0:
            continue
        cv2.line(out, pt(keypoints[i]), pt(fitted[i]), (255, 0, 255), max(1, thick // 2))
        cv2.circle(out, pt(keypoints[i]), r, (255, 210, 0), -1, cv2.LINE_AA)
        cv2.circle(out, pt(fitted[i]), r + 1, (255, 0, 255), thick, cv2.LINE_AA)
    return out


def _part_colours(fit: BodyFit) -> np.ndarray:
    """Per-vertex colours by body part (torso grey, head tan, left blue, right red)."""
    palette = np.array(
        [[0.75, 0.75, 0.75], [0.9, 0.75, 0.6], [0.45, 0.6, 1.0], [1.0, 0.5, 0.45],
         [0.35, 0.5, 0.9], [0.9, 0.4, 0.35]]
    )  # fmt: skip
    return palette[np.asarray(fit.body.part_labels)]
