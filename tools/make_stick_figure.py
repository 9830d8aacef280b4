"""Write a pencil stick figure on paper (a drawing the photo room must build, with its joints).

A frontal stick figure with raised arms, as a child draws one: a round head outline with two
eye dots and a smile, one stroke for the spine, arms leaving the spine just below the head in
a V, elbows bent outward, legs spread from the spine's foot. Strokes are grey pencil lines of
a few pixels, wobbling slightly along their length; the paper is off-white with a faint
grain. The annotations are where a person would click the joints: shoulders and hips a
little way along their limb strokes, so the shoulders sit close together (about 0.15 of the
torso height apart), as they do in every stick figure.

Writes `image.png` and `keypoints.json` (`coco17`, the format of the shipped test data).
Deterministic (a fixed random seed): the same code writes the same bytes.

``uv run python tools/make_stick_figure.py [OUT_DIR]`` (default: tests/data/synthetic/stick_figure).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from exporter.fileio import atomic_path
from exporter.png import encode_png

ROOT = Path(__file__).resolve().parents[1]

SIZE = (480, 640)  # (w, h)
SEED = 15
PAPER = (238, 236, 230)  # off-white, RGB
PENCIL = (70, 70, 74)
STROKE_PX = 3

#: Joint positions in pixels (the figure's left is the image's right).
JOINTS: dict[str, tuple[float, float]] = {
    "head": (240, 105),  # centre of the head circle
    "neck": (240, 165),  # where the spine leaves the head
    "arms": (240, 190),  # where both arms leave the spine
    "left_elbow": (330, 140),
    "right_elbow": (150, 140),
    "left_wrist": (350, 55),
    "right_wrist": (130, 55),
    "crotch": (240, 390),  # the spine's foot, where both legs leave it
    "left_knee": (300, 490),
    "right_knee": (180, 490),
    "left_ankle": (330, 590),
    "right_ankle": (150, 590),
}
HEAD_RADIUS = 58
#: How far along each limb stroke (fraction of the upper bone) the annotator put the
#: shoulder and hip.
SHOULDER_ALONG = 0.22
HIP_ALONG = 0.15


def _wobbly(points: np.ndarray, rng: np.random.Generator, amount: float) -> np.ndarray:
    """A polyline resampled every few pixels and pushed sideways by smooth hand tremor."""
    seg = np.diff(points, axis=0)
    lengths = np.hypot(*seg.T)
    t = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.linspace(0.0, t[-1], max(2, int(t[-1] / 4)))
    x, y = np.interp(s, t, points[:, 0]), np.interp(s, t, points[:, 1])
    pts = np.column_stack([x, y])
    d = np.gradient(pts, axis=0)
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(*d.T), 1e-9)[:, None]
    noise = np.convolve(rng.normal(0.0, amount, len(s) + 8), np.ones(9) / 9, mode="valid")
    return pts + normal * noise[: len(s), None]


def _stroke(img: np.ndarray, points, rng: np.random.Generator) -> None:
    pts = _wobbly(np.asarray(points, np.float64), rng, 2.0)
    cv2.polylines(
        img, [np.round(pts * 4).astype(np.int32)], False, PENCIL, STROKE_PX, cv2.LINE_AA, shift=2
    )


def _along(a: str, b: str, f: float) -> list[float]:
    pa, pb = np.asarray(JOINTS[a]), np.asarray(JOINTS[b])
    return [round(float(v), 1) for v in pa + f * (pb - pa)]


def stick_figure() -> tuple[np.ndarray, dict]:
    """(image (H, W, 3) uint8 RGB, keypoints.json document)."""
    rng = np.random.default_rng(SEED)
    w, h = SIZE
    grain = rng.normal(0.0, 2.0, (h, w, 1))
    img = np.clip(np.asarray(PAPER, np.float64) + grain, 0, 255).astype(np.uint8)
    j = JOINTS
    cx, cy = j["head"]
    a = np.linspace(0.0, 2.0 * np.pi, 90)
    _stroke(img, np.column_stack([cx + HEAD_RADIUS * np.cos(a), cy + HEAD_RADIUS * np.sin(a)]), rng)
    for ex in (-20, 20):
        cv2.circle(img, (int(cx + ex), int(cy - 10)), 4, PENCIL, -1, cv2.LINE_AA)
    smile = np.linspace(0.2 * np.pi, 0.8 * np.pi, 20)
    _stroke(img, np.column_stack([cx + 26 * np.cos(smile), cy + 8 + 18 * np.sin(smile)]), rng)
    _stroke(img, [j["neck"], j["crotch"]], rng)
    for side in ("left", "right"):
        _stroke(img, [j["arms"], j[f"{side}_elbow"], j[f"{side}_wrist"]], rng)
        _stroke(img, [j["crotch"], j[f"{side}_knee"], j[f"{side}_ankle"]], rng)
    joints = {
        "nose": [cx, cy + 2],
        "left_eye": [cx + 20, cy - 10],
        "right_eye": [cx - 20, cy - 10],
    }
    for side in ("left", "right"):
        joints[f"{side}_shoulder"] = _along("arms", f"{side}_elbow", SHOULDER_ALONG)
        joints[f"{side}_hip"] = _along("crotch", f"{side}_knee", HIP_ALONG)
        for part in ("elbow", "wrist", "knee", "ankle"):
            joints[f"{side}_{part}"] = list(j[f"{side}_{part}"])
    doc = {"format": "coco17", "joints": {k: [float(v) for v in xy] for k, xy in joints.items()}}
    return img, doc


def write(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    img, doc = stick_figure()
    with atomic_path(out / "image.png", overwrite=True) as tmp:
        tmp.write_bytes(encode_png(img))
    with atomic_path(out / "keypoints.json", overwrite=True) as tmp:
        tmp.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "tests/data/synthetic/stick_figure"
    write(target)
    print(target)
