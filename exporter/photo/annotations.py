"""Annotation files: the subject JSON, and importers for common 2D pose layouts.

`read_annotations` recognises, by content:
- the subject JSON this package writes (`schemas/subject.schema.json`, validated);
- `{"format": F, "joints": {name: [x, y(, conf)]}}` with F one of `keypoints.FORMATS`
  (the `keypoints.json` layout of the shared test data);
- COCO person-keypoint files (`annotations[*].keypoints`, 17 x (x, y, v)) or one entry;
- OpenPose JSON (`people[*].pose_keypoints_2d`, BODY_25);
- MediaPipe-33 landmark lists (`{"landmarks": [{x, y, visibility}...]}`, normalised or
  pixel coordinates);
- MPII entries (`joints` 16 x (x, y) with `joints_vis`, optionally under `annotation`);
- AnimatedDrawings `char_cfg.yaml` (its `skeleton` joint names and `width`/`height`).
All become canonical (K, 3) keypoints in photo pixels.
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from exporter.errors import InputError
from exporter.photo import keypoints as kpt
from exporter.photo.subject import Subject
from exporter.resources import SCHEMAS

SCHEMA_PATH = SCHEMAS / "subject.schema.json"
FORMAT = "wakeup.subject"


@dataclass(frozen=True)
class Annotations:
    """Keypoints read from a file, already in the photo's pixels."""

    keypoints: np.ndarray  # (K, 3) float32
    layout: str  # which file layout they came from
    mask_path: Path | None = None  # a mask the file names (subject JSON), if it exists
    image_path: Path | None = None  # the photo the file names (subject JSON), if any


@functools.cache
def subject_schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def _scale_to(kp: np.ndarray, src: tuple[float, float] | None, dst: tuple[int, int] | None):
    """Rescale keypoints annotated on an image of size `src` to the photo's size `dst`."""
    if src is None or dst is None or tuple(src) == tuple(dst):
        return kp
    sx, sy = dst[0] / src[0], dst[1] / src[1]
    if abs(sx - sy) > 0.01 * max(sx, sy):
        raise InputError(
            f"annotations are for a {src[0]:.0f}x{src[1]:.0f} image but the photo is "
            f"{dst[0]}x{dst[1]} (different aspect ratio)"
        )
    out = kp.copy()
    out[:, 0] *= sx
    out[:, 1] *= sy
    return out


def _values(v, path: Path, name: str) -> tuple[float, float, float]:
    if not isinstance(v, list | tuple) or len(v) not in (2, 3):
        raise InputError(f"{path}: joint {name!r} must be [x, y] or [x, y, confidence]")
    try:
        x, y = float(v[0]), float(v[1])
        c = float(v[2]) if len(v) == 3 else 1.0
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: joint {name!r} has a non-numeric value") from exc
    return x, y, c


def _coco_entry(entry: dict, path: Path) -> np.ndarray:
    values = np.asarray(entry.get("keypoints", []), np.float64)
    if values.size != 51:
        raise InputError(f"{path}: a COCO person needs 17 x 3 keypoint values, got {values.size}")
    values = values.reshape(17, 3)
    vis = values[:, 2]
    conf = np.where(vis >= 2, 1.0, np.where(vis >= 1, 0.5, 0.0))  # v: 0 none, 1 hidden, 2 seen
    return kpt.from_array(np.column_stack([values[:, :2], conf]), "coco17")


def _pick(items: list, key, what: str, path: Path, person: int | None):
    if not items:
        raise InputError(f"{path}: contains no {what}")
    if person is not None:
        if not 1 <= person <= len(items):
            raise InputError(f"{path}: has {len(items)} {what}; --person {person} is out of range")
        return items[person - 1]
    return max(items, key=key)


def _from_json(data, path: Path, size, person: int | None) -> Annotations:
    if isinstance(data, dict) and data.get("format") == FORMAT:
        import jsonschema  # here: 0.04 s of a cold build's imports, for subject files only

        try:
            jsonschema.validate(data, subject_schema())
        except jsonschema.ValidationError as exc:
            loc = "/".join(str(p) for p in exc.absolute_path) or "(top)"
            raise InputError(f"{path}: not a valid subject file at {loc}: {exc.message}") from exc
        joints = {n: _values(v, path, n) for n, v in data["keypoints"].items()}
        kp = kpt.from_named(joints, "wakeup")
        img = data["image"]
        kp = _scale_to(kp, (img["width"], img["height"]), size)
        mask = path.parent / data["mask"] if data.get("mask") else None
        image = path.parent / img["path"] if img.get("path") else None
        return Annotations(kp, "wakeup", mask if mask and mask.is_file() else None, image)
    if isinstance(data, dict) and "joints" in data and isinstance(data["joints"], dict):
        fmt = data.get("format")
        if fmt not in kpt.FORMATS:
            raise InputError(
                f"{path}: unknown keypoint format {fmt!r}; expected one of {', '.join(kpt.FORMATS)}"
            )
        joints = {n: _values(v, path, n) for n, v in data["joints"].items()}
        known = set(kpt.LAYOUT_NAMES[fmt])
        unknown = sorted(set(joints) - known)
        if unknown:
            raise InputError(f"{path}: joint names {unknown} are not part of the {fmt} layout")
        src = (data["width"], data["height"]) if "width" in data and "height" in data else None
        return Annotations(_scale_to(kpt.from_named(joints, fmt), src, size), fmt)
    if isinstance(data, dict) and "people" in data:
        people = [p for p in data["people"] if p.get("pose_keypoints_2d")]
        chosen = _pick(
            people,
            lambda p: float(np.sum(np.asarray(p["pose_keypoints_2d"])[2::3])),
            "people",
            path,
            person,
        )
        values = np.asarray(chosen["pose_keypoints_2d"], np.float64)
        if values.size != 75:
            raise InputError(
                f"{path}: OpenPose people need BODY_25 (75 values), got {values.size}; "
                "re-run OpenPose with --model_pose BODY_25"
            )
        return Annotations(kpt.from_array(values.reshape(25, 3), "body25"), "body25")
    if isinstance(data, dict) and isinstance(data.get("annotations"), list):
        people = [
            a for a in data["annotations"] if a.get("num_keypoints", 1) > 0 and "keypoints" in a
        ]
        chosen = _pick(
            people, lambda a: a.get("area", 0.0), "COCO person annotations", path, person
        )
        return Annotations(_coco_entry(chosen, path), "coco17")
    if isinstance(data, dict) and "keypoints" in data and isinstance(data["keypoints"], list):
        return Annotations(_coco_entry(data, path), "coco17")
    if isinstance(data, dict) and "landmarks" in data:
        marks = data["landmarks"]
        if len(marks) != 33:
            raise InputError(f"{path}: MediaPipe pose needs 33 landmarks, got {len(marks)}")
        rows = []
        for m in marks:
            if isinstance(m, dict):
                rows.append((m["x"], m["y"], m.get("visibility", 1.0)))
            else:
                vis = m[3] if len(m) > 3 else (m[2] if len(m) > 2 else 1.0)  # [x, y, (z,) vis]
                rows.append((m[0], m[1], vis))
        values = np.asarray(rows, np.float64)
        if data.get("normalized", bool(np.all(np.abs(values[:, :2]) <= 1.5))):
            if size is None:
                raise InputError(f"{path}: normalised MediaPipe landmarks need the photo size")
            values[:, 0] *= size[0]
            values[:, 1] *= size[1]
        return Annotations(kpt.from_array(values, "mediapipe33"), "mediapipe33")
    mpii = data.get("annotation", data) if isinstance(data, dict) else data
    if isinstance(mpii, list):
        mpii = _pick(mpii, lambda a: a.get("scale", 0.0), "MPII people", path, person)
    if isinstance(mpii, dict) and "joints" in mpii and len(mpii["joints"]) == 16:
        joints = np.asarray(mpii["joints"], np.float64)[:, :2]
        vis = np.asarray(mpii.get("joints_vis", [1] * 16), np.float64)
        vis[(joints[:, 0] < 0) | (joints[:, 1] < 0)] = 0  # MPII marks unlabelled as -1
        return Annotations(kpt.from_array(np.column_stack([joints, vis]), "mpii16"), "mpii16")
    raise InputError(
        f"{path}: annotation layout not recognised; use a wakeup subject.json, a COCO, "
        "OpenPose BODY_25, MediaPipe or MPII keypoint file, or an AnimatedDrawings char_cfg.yaml"
    )


def _from_char_cfg(data, path: Path, size) -> Annotations:
    try:
        joints = {j["name"]: (*map(float, j["loc"][:2]), 1.0) for j in data["skeleton"]}
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: char_cfg needs a `skeleton` list of {{name, loc}}") from exc
    src = (data["width"], data["height"]) if "width" in data and "height" in data else None
    kp = kpt.from_named(joints, "animated_drawings_char_cfg")
    return Annotations(_scale_to(kp, src, size), "animated_drawings_char_cfg")


def read_annotations(
    path: str | Path, size: tuple[int, int] | None = None, person: int | None = None
) -> Annotations:
    """Keypoints from an annotation file, in the pixels of a photo of `size` (w, h).

    `person` (1-based) picks one person from files that hold several.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"annotations file {path} does not exist")
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            data = yaml.safe_load(text)
            if isinstance(data, dict) and "skeleton" in data:
                ann = _from_char_cfg(data, path, size)
            else:
                ann = _from_json(data, path, size, person)
        else:
            ann = _from_json(json.loads(text), path, size, person)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot be parsed ({exc})") from exc
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: malformed annotation file ({exc})") from exc
    if not (ann.keypoints[:, 2] > 0).any():
        raise InputError(f"{path}: holds no labelled keypoints")
    return ann


def subject_to_dict(
    subject: Subject, image_path: str | None = None, mask_file: str | None = "mask.png"
) -> dict:
    """The subject JSON document (schema `schemas/subject.schema.json`)."""
    w, h = subject.size
    image: dict = {"width": w, "height": h}
    if image_path is not None:
        image["path"] = image_path
    doc = {
        "format": FORMAT,
        "version": 1,
        "image": image,
        "mask": mask_file,
        "source": subject.source,
        "keypoints": {
            n: [round(v, 3) for v in xyc] for n, xyc in kpt.to_named(subject.keypoints).items()
        },
        "warnings": list(subject.warnings),
    }
    import jsonschema

    jsonschema.validate(doc, subject_schema())
    return doc


def subject_json(
    subject: Subject, image_path: str | None = None, mask_file: str | None = "mask.png"
) -> str:
    """Deterministic JSON text of `subject_to_dict`, one keypoint per line (easy to edit)."""
    doc = subject_to_dict(subject, image_path, mask_file)
    text = json.dumps(doc, indent=2)
    # collapse each [x, y, confidence] triple onto its keypoint's line
    return (
        re.sub(r"\[\s+([^\[\]]*?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
        + "\n"
    )


def relative_path(target: str | Path, folder: str | Path) -> str:
    """`target` relative to `folder` when possible (portable output), else absolute."""
    target = Path(target).resolve()
    try:
        rel = os.path.relpath(target, Path(folder).resolve())
    except ValueError:  # other drive on Windows
        return str(target)
    return str(target) if rel.startswith(os.path.join("..", "..", "..")) else rel


def load_subject(path: str | Path, image_path: str | Path | None = None) -> Subject:
    """A full `Subject` back from a subject JSON, its photo and its mask file."""
    from exporter.photo.image import read_mask, read_photo

    path = Path(path)
    ann = read_annotations(path)
    if ann.layout != "wakeup":
        raise InputError(f"{path} is not a wakeup subject file (it is {ann.layout} keypoints)")
    photo_path = Path(image_path) if image_path is not None else ann.image_path
    if photo_path is None:
        raise InputError(f"{path} names no photo; pass the photo path")
    photo = read_photo(photo_path)
    data = json.loads(path.read_text())
    size = (data["image"]["width"], data["image"]["height"])
    if photo.size != size:
        raise InputError(f"{photo_path} is {photo.size} but {path} was made for {size}")
    if ann.mask_path is None:
        raise InputError(f"{path} names no mask file (or it is missing)")
    mask = read_mask(ann.mask_path, photo.size)
    return Subject(
        photo.image,
        mask,
        ann.keypoints,
        data.get("source", "annotations"),
        tuple(data.get("warnings", ())),
    )
