"""Occlusion room: a synthetic forearm-across-the-torso scene with known labels, and timings.

`crossed_forearm_scene()` poses the template with its right forearm across the torso (the
"photo": shape and pose of the truth, coloured per part with noise) and a slightly wrong
"fit" (other shape, arm a little off), as the occlusion stage sees them. `run()` times
`body_layout` and `reconstruct_parts` on it and reports label accuracy (overall and inside
O), completed-torso IoU and the mesh's silhouette IoU as JSON-ready numbers.

``uv run python tools/bench_occlusion.py [OUT_DIR]`` prints the dict (and writes pictures).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_synthetic import camera_for, posed

from exporter.body.macros import ShapeParams
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.character import PhotoCamera, Skin
from exporter.maps import View, label_map, render
from exporter.occlusion.layout import BODY_PARTS, render_part

TRUTH_POSE = {
    "upperarm_r": (0.5, 0.0, 0.7),
    "lowerarm_r": (0.0, 0.0, 1.4),
    "upperarm_l": (0.05, 0.0, -0.3),
}
FIT_POSE = {
    "upperarm_r": (0.45, 0.0, 0.75),
    "lowerarm_r": (0.0, 0.0, 1.25),
    "upperarm_l": (0.05, 0.0, -0.25),
}
#: Per-part "clothing" colours (RGB) of the synthetic photo, in PART_NAMES order.
PART_COLOURS = np.array(
    [[180, 60, 50], [220, 180, 150], [50, 90, 170], [60, 150, 90], [90, 80, 70], [120, 60, 140]],
    np.float64,
)


@dataclass(frozen=True)
class Scene:
    image: np.ndarray  # (H, W, 3) uint8
    mask: np.ndarray  # (H, W) bool
    truth_labels: np.ndarray  # (H, W) int16 true projected part labels
    truth_body: np.ndarray  # (H, W) bool true B silhouette (head, torso, legs without arms)
    truth_view: View
    front: View  # the "fitted" template's views
    back: View
    fit_points: np.ndarray
    skin: Skin
    camera: PhotoCamera


def crossed_forearm_scene(
    width: int = 256,
    height: int = 512,
    noise: float = 10.0,
    truth_pose: dict | None = None,
    fit_pose: dict | None = None,
) -> Scene:
    """The synthetic occlusion scene (deterministic); other poses can be given."""
    t = load_template()
    _, _, _, truth = posed(ShapeParams(weight=0.8), truth_pose or TRUTH_POSE)
    fit_body, _, _, fit = posed(ShapeParams(), fit_pose or FIT_POSE)
    cam = camera_for(truth, width, height)
    tv = render(truth, t.faces, cam)
    labels = label_map(tv, t.part_labels)
    rng = np.random.default_rng(0)
    img = np.where((labels >= 0)[..., None], PART_COLOURS[np.maximum(labels, 0)], 235.0)
    img = np.clip(img + rng.normal(0.0, noise, img.shape), 0, 255).astype(np.uint8)
    body_ids = tuple(PART_INDEX[n] for n in BODY_PARTS)
    truth_body = render_part(truth, t.faces, t.part_labels, body_ids, cam, "front", cull=False).mask
    return Scene(
        image=img,
        mask=tv.mask,
        truth_labels=labels,
        truth_body=truth_body,
        truth_view=tv,
        front=render(fit, t.faces, cam, "front"),
        back=render(fit, t.faces, cam, "back"),
        fit_points=fit,
        skin=fit_body.skin,
        camera=cam,
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def run(out_dir: str | None = None) -> dict:
    """Timings and quality numbers of the occlusion stage on the synthetic scene."""
    from exporter.occlusion import body_layout
    from exporter.surface import reconstruct_parts

    t = load_template()
    s = crossed_forearm_scene()
    t0 = time.perf_counter()
    lay = body_layout(s.image, s.mask, s.front, t.part_labels)
    t1 = time.perf_counter()

    class _Options:
        triangles = 20_000
        max_influences = 4

    mesh = reconstruct_parts(
        lay, s.front, s.back, s.fit_points, t.faces, t.part_labels, s.camera, s.skin, _Options
    )
    t2 = time.perf_counter()
    seen = render(mesh.points.astype(np.float64), mesh.faces, s.camera)
    m, o = s.mask, lay.occlusion
    arm_r = PART_INDEX["arm_r"]
    over = s.truth_body & (s.truth_labels == arm_r)
    nearest = label_map(seen, mesh.part_labels)
    result = {
        "layout_s": round(t1 - t0, 3),
        "reconstruct_parts_s": round(t2 - t1, 3),
        "pixels": int(m.sum()),
        "occlusion_px": int(o.sum()),
        "label_accuracy_init": round(float((lay.initial[m] == s.truth_labels[m]).mean()), 4),
        "label_accuracy": round(float((lay.labels[m] == s.truth_labels[m]).mean()), 4),
        "label_accuracy_in_O_init": round(float((lay.initial[o] == s.truth_labels[o]).mean()), 4),
        "label_accuracy_in_O": round(float((lay.labels[o] == s.truth_labels[o]).mean()), 4),
        "visible_body_iou": round(iou(np.isin(lay.labels, [0, 1, 4, 5]), s.truth_body), 4),
        "completed_body_iou": round(iou(lay.completed, s.truth_body), 4),
        "parts": [p.name for p in lay.parts],
        "mesh_silhouette_iou": round(iou(seen.mask, m), 4),
        "arm_in_front_fraction": round(float((nearest[over] == arm_r).mean()), 4),
        "triangles": len(mesh.faces),
    }
    if out_dir:
        import cv2

        from exporter.occlusion.pictures import label_image, layout_images

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        pics = [s.image, label_image(s.truth_labels), *layout_images(lay).values()]
        pics.append(label_image(nearest))
        cv2.imwrite(str(out / "occlusion_synthetic.png"), np.hstack(pics)[..., ::-1])
    return result


if __name__ == "__main__":
    import json

    print(json.dumps(run(sys.argv[1] if len(sys.argv) > 1 else None), indent=2))
