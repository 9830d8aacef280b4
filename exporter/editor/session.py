"""The editor's state and its edits: keypoints, person mask, body label map, fitted pose.

Everything the web page can do is a method here taking plain JSON-like values, so the HTTP
layer (`exporter.editor.server`) only parses and routes, and tests can drive edits directly.
Bad values raise `UsageError` with a message the page shows as is. Coordinates are always
full-resolution photo pixels (x right, y down, origin at the top-left pixel's corner).
"""

from __future__ import annotations

import shlex
import threading
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage as ndi

from exporter.body.parts import PART_NAMES
from exporter.editor import pose as ps
from exporter.errors import UsageError
from exporter.fileio import atomic_path
from exporter.occlusion import label_image as lab
from exporter.photo import keypoints as kpt
from exporter.photo.annotations import relative_path, subject_json
from exporter.photo.subject import Subject
from exporter.png import encode_png

VIEW_MAX = 1024  # longest side of the overlay pictures the page draws over the photo
LABEL_MAX = 512  # longest side at which the template label map and its MRF are computed
UNDO_DEPTH = 30
MAX_STROKE_POINTS = 5000
CLIPS = ("run", "walk", "jump", "idle")
BACKS = ("mirror", "inpaint")


def _number(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise UsageError(f"{what} must be a finite number, got {v!r}")
    return float(v)


def _xy(v, what: str) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise UsageError(f"{what} must be [x, y], got {v!r}")
    return _number(v[0], f"{what} x"), _number(v[1], f"{what} y")


class EditorSession:
    """One photo being corrected; thread-safe (the server handles requests in threads)."""

    def __init__(self, photo: Path, out: Path, subject: Subject, template=None) -> None:
        self.photo = Path(photo)
        self.out = Path(out)
        self.subject = subject
        self.keypoints = subject.keypoints.copy()
        self.mask = subject.mask.copy()
        self.labels: np.ndarray | None = None  # (H, W) int16, -1 = none
        self.fit = None
        self.template = template
        self.delta: np.ndarray | None = None  # (J, 3, 3) pose edits relative to the fit
        self.fix_joints: list[str] = []
        self.clips: list[str] = ["run"]
        self.back = "mirror"
        self.history: dict[str, list] = {"mask": [], "labels": [], "pose": []}
        self.saved: list[str] = []
        self.lock = threading.RLock()
        self.build_state: dict = {"status": "idle", "events": []}
        h, w = self.mask.shape
        self.view_scale = min(1.0, VIEW_MAX / max(w, h))
        self.view_size = (max(1, round(w * self.view_scale)), max(1, round(h * self.view_scale)))

    # -- reading --------------------------------------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        return self.subject.size

    def state(self) -> dict:
        """Everything the page needs to draw (JSON-ready)."""
        with self.lock:
            w, h = self.size
            doc = {
                "photo": self.photo.name,
                "width": w,
                "height": h,
                "view": {"width": self.view_size[0], "height": self.view_size[1]},
                "keypoint_names": list(kpt.KEYPOINT_NAMES),
                "keypoints": self.keypoints.round(3).tolist(),
                "edges": [[kpt.INDEX[a], kpt.INDEX[b]] for a, b in kpt.SKELETON_EDGES],
                "parts": list(PART_NAMES),
                "palette": [list(map(int, c)) for c in lab.COLOURS[:-1]],
                "mask_pixels": int(self.mask.sum()),
                "has_labels": self.labels is not None,
                "unlabelled": self._unlabelled(),
                "fitted": self.fit is not None,
                "undo": {k: len(v) for k, v in self.history.items()},
                "source": self.subject.source,
                "warnings": list(self.subject.warnings),
                "out": str(self.out),
                "saved": self.saved,
                "command": self.command(),
                "options": {"fix_joints": self.fix_joints, "clips": self.clips, "back": self.back},
                "build": {k: v for k, v in self.build_state.items() if k != "thread"},
            }
            if self.fit is not None:
                doc["skeleton"] = self._skeleton()
            return doc

    def _unlabelled(self) -> int:
        if self.labels is None:
            return 0
        return int((self.mask & (self.labels < 0)).sum())

    def _skeleton(self) -> dict:
        t = self.template
        world = ps.posed_world(self.fit, t.parents, self.delta)
        xy = self.fit.camera.project(world[:, :3, 3])
        side = ps.side_camera(self.fit).project(world[:, :3, 3])
        shown = ps.shown_joints(t.names)
        keep = set(shown)
        return {
            "names": [t.names[i] for i in shown],
            "index": shown,
            "xy": xy[shown].round(2).tolist(),
            "side_xy": side[shown].round(2).tolist(),
            "parents": [int(t.parents[i]) if int(t.parents[i]) in keep else -1 for i in shown],
            "edited": [
                t.names[i] for i in range(len(t.names)) if not np.allclose(self.delta[i], np.eye(3))
            ],
        }

    def mask_overlay(self) -> bytes:
        """RGBA PNG at view size: the person mask tinted, transparent elsewhere."""
        with self.lock:
            m = cv2.resize(self.mask.astype(np.uint8), self.view_size, interpolation=cv2.INTER_AREA)
        rgba = np.zeros((*m.shape, 4), np.uint8)
        rgba[..., :3] = (0, 200, 255)
        rgba[..., 3] = m.astype(np.float32) * 110
        edge = cv2.morphologyEx(m, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
        rgba[edge] = (255, 255, 255, 230)
        return _png_rgba(rgba)

    def labels_overlay(self) -> bytes:
        """RGBA PNG at view size: the body label map in the palette colours."""
        with self.lock:
            if self.labels is None:
                raise UsageError("no body label map yet: fit the template first (Fit button)")
            small = _nearest(self.labels, self.view_size)
        rgba = np.zeros((*small.shape, 4), np.uint8)
        rgba[..., :3] = lab.labels_to_rgb(small)
        rgba[..., 3] = np.where(small >= 0, 150, 0)
        return _png_rgba(rgba)

    def posed_overlay(self, view: str = "photo") -> bytes:
        """RGBA PNG at view size: the edited template mesh, faint, so the skeleton shows;
        `view` "photo" (through the photo's camera) or "side" (`pose.side_camera`)."""
        from exporter.maps import render

        with self.lock:
            self._need_fit()
            world = ps.posed_world(self.fit, self.template.parents, self.delta)
            points = self._skin(world)
        s = self.view_scale
        base = ps.side_camera(self.fit) if view == "side" else self.fit.camera
        cam = base.cropped(0.0, 0.0, s, *self.view_size)
        view = render(points, self.template.faces, cam)
        from exporter.maps import label_map

        parts = label_map(view, self.template.part_labels)
        rgba = np.zeros((*parts.shape, 4), np.uint8)
        rgba[..., :3] = lab.labels_to_rgb(parts)
        rgba[..., 3] = np.where(parts >= 0, 90, 0)
        return _png_rgba(rgba)

    def _skin(self, world: np.ndarray) -> np.ndarray:
        from exporter.body.skinning import skin_points

        b = self.fit.body
        return skin_points(b.points, b.skin, b.rest_world, world)

    # -- keypoints ------------------------------------------------------------------------
    def set_keypoints(self, keypoints) -> None:
        """Replace keypoints from {name: [x, y, confidence]} (confidence 0 = missing)."""
        if not isinstance(keypoints, dict) or not keypoints:
            raise UsageError("'keypoints' must be an object {name: [x, y, confidence]}")
        w, h = self.size
        new = self.keypoints.copy()
        for name, v in keypoints.items():
            if name not in kpt.INDEX:
                raise UsageError(
                    f"unknown keypoint {name!r}; known: {', '.join(kpt.KEYPOINT_NAMES)}"
                )
            if not isinstance(v, (list, tuple)) or len(v) != 3:
                raise UsageError(f"keypoint {name!r} must be [x, y, confidence]")
            x, y, c = (_number(a, f"keypoint {name!r}") for a in v)
            if not 0.0 <= c <= 1.0:
                raise UsageError(f"keypoint {name!r}: confidence must be in [0, 1], got {c}")
            if c > 0 and not (-0.5 * w <= x <= 1.5 * w and -0.5 * h <= y <= 1.5 * h):
                raise UsageError(
                    f"keypoint {name!r} at ({x}, {y}) is far outside the {w}x{h} photo"
                )
            new[kpt.INDEX[name]] = (x, y, c) if c > 0 else (0.0, 0.0, 0.0)
        with self.lock:
            self.keypoints = new.astype(np.float32)

    # -- painting -------------------------------------------------------------------------
    def paint(self, target: str, mode: str, radius, points, label=None) -> None:
        """One brush stroke on the mask or the label map.

        `mode` "paint" or "erase", `radius` in photo pixels, `points` the stroke's [x, y]
        path; on the label map "paint" needs `label` (a part name) and only touches the
        person, "erase" clears labels.
        """
        if target not in ("mask", "labels"):
            raise UsageError(f"target must be 'mask' or 'labels', got {target!r}")
        if mode not in ("paint", "erase"):
            raise UsageError(f"mode must be 'paint' or 'erase', got {mode!r}")
        r = _number(radius, "radius")
        if not 0.5 <= r <= 2000:
            raise UsageError(f"radius must be 0.5 to 2000 pixels, got {r}")
        if not isinstance(points, list) or not 1 <= len(points) <= MAX_STROKE_POINTS:
            raise UsageError(f"points must be a list of 1 to {MAX_STROKE_POINTS} [x, y] pairs")
        path = np.array([_xy(p, f"points[{i}]") for i, p in enumerate(points)])
        value = None
        if target == "labels" and mode == "paint":
            if label not in PART_NAMES:
                raise UsageError(f"label must be one of {', '.join(PART_NAMES)}, got {label!r}")
            value = PART_NAMES.index(label)
        brush = _stroke(self.mask.shape, path, r)
        with self.lock:
            if target == "mask":
                self._push("mask", np.packbits(self.mask))
                self.mask = self.mask | brush if mode == "paint" else self.mask & ~brush
            else:
                if self.labels is None:
                    raise UsageError("no body label map yet: fit the template first (Fit button)")
                self._push("labels", self.labels.copy())
                if value is None:
                    self.labels[brush] = -1
                else:
                    self.labels[brush & self.mask] = value

    def undo(self, target: str) -> None:
        """Undo the last mask, label or pose edit."""
        if target not in self.history:
            raise UsageError(f"target must be one of {', '.join(self.history)}, got {target!r}")
        with self.lock:
            if not self.history[target]:
                raise UsageError(f"nothing to undo on the {target}")
            prev = self.history[target].pop()
            if target == "mask":
                self.mask = np.unpackbits(prev, count=self.mask.size).reshape(self.mask.shape) > 0
            elif target == "labels":
                self.labels = prev
            else:
                self.delta = prev

    def _push(self, target: str, value) -> None:
        stack = self.history[target]
        stack.append(value)
        del stack[:-UNDO_DEPTH]

    # -- fit, labels, pose ----------------------------------------------------------------
    def run_fit(self) -> dict:
        """Fit the template to the current keypoints and mask; (re)sets the body label map
        to the template's projected parts relabelled over the mask (L_init, §4.2) and the
        pose edits to none."""
        from exporter.body.fit import fit_body
        from exporter.body.template import load_template

        with self.lock:
            subject = replace(self.subject, keypoints=self.keypoints.copy(), mask=self.mask.copy())
        if not subject.mask.any():
            raise UsageError("the mask is empty: paint the person first")
        self.template = self.template or load_template()
        fit = fit_body(subject, self.template)
        labels = template_labels(fit, self.template, subject.mask)
        with self.lock:
            if self.labels is not None:
                self._push("labels", self.labels.copy())
            self.fit, self.labels = fit, labels
            self.delta = np.repeat(np.eye(3)[None], len(self.template.names), axis=0)
            self.history["pose"].clear()
        return {"residuals": _plain(fit.residuals)}

    def _need_fit(self) -> None:
        if self.fit is None:
            raise UsageError("fit the template first (Fit button): pose editing needs a fit")

    def drag_joint(self, joint, target, begin=True, view="photo") -> None:
        """Turn the bone ending at rig joint `joint` (a name) so it points at pixel `target`
        of the photo view, or of the side view (`view="side"`, turning the bone towards or
        away from the photo's camera).

        A mouse drag sends many of these; only the one with `begin` true is an undo step."""
        self._need_fit()
        names = self.template.names
        shown = {names[i] for i in ps.shown_joints(names)}
        if joint not in shown or self.template.parents[names.index(joint)] <= 0:
            raise UsageError(
                f"joint must be a draggable rig joint (not Root/pelvis), got {joint!r}"
            )
        if not isinstance(begin, bool):
            raise UsageError(f"begin must be true or false, got {begin!r}")
        if view not in ("photo", "side"):
            raise UsageError(f"view must be 'photo' or 'side', got {view!r}")
        xy = np.array(_xy(target, "target"))
        with self.lock:
            cam = ps.side_camera(self.fit) if view == "side" else None
            new = ps.drag(self.fit, self.template.parents, self.delta, names.index(joint), xy, cam)
            if begin:
                self._push("pose", self.delta.copy())
            self.delta = new

    def reset_pose(self) -> None:
        self._need_fit()
        with self.lock:
            self._push("pose", self.delta.copy())
            self.delta = np.repeat(np.eye(3)[None], len(self.template.names), axis=0)

    def set_options(self, fix_joints=None, clips=None, back=None) -> None:
        """Animation and texture choices that go into the build command."""
        from exporter.body.parts import PART_NAMES as parts

        with self.lock:
            if fix_joints is not None:
                known = set(parts) | set(self.template.names if self.template else ())
                if not isinstance(fix_joints, list) or any(j not in known for j in fix_joints):
                    raise UsageError(f"fix_joints must list parts ({', '.join(parts)}) or joints")
                self.fix_joints = sorted(set(fix_joints))
            if clips is not None:
                if not isinstance(clips, list) or not clips or any(c not in CLIPS for c in clips):
                    raise UsageError(f"clips must be a non-empty list of {', '.join(CLIPS)}")
                self.clips = [c for c in CLIPS if c in clips]
            if back is not None:
                if back not in BACKS:
                    raise UsageError(f"back must be one of {', '.join(BACKS)}, got {back!r}")
                self.back = back

    # -- saving ---------------------------------------------------------------------------
    def current_subject(self) -> Subject:
        with self.lock:
            return replace(
                self.subject,
                keypoints=self.keypoints.copy(),
                mask=self.mask.copy(),
                source=f"wakeup edit of: {self.subject.source}",
            )

    def save(self) -> list[str]:
        """Write subject.json, mask.png, labels.png (after a fit) and pose.json (after a
        fit), each atomically (temporary file, then rename); returns the paths written."""
        subject = self.current_subject()
        if not subject.mask.any():
            raise UsageError("the mask is empty: paint the person before saving")
        self.out.mkdir(parents=True, exist_ok=True)
        files: dict[str, bytes] = {
            "subject.json": subject_json(
                subject, relative_path(self.photo, self.out), "mask.png"
            ).encode(),
            "mask.png": encode_png(subject.mask),
        }
        with self.lock:
            if self.labels is not None:
                files["labels.png"] = lab.encode_labels(np.where(self.mask, self.labels, -1))
            if self.fit is not None:
                import json

                extra = {"fix_joints": self.fix_joints, "clips": self.clips, "back": self.back}
                doc = ps.pose_document(self.template.names, self.delta, extra)
                files["pose.json"] = (json.dumps(doc, indent=1) + "\n").encode()
        written = []
        for name, data in files.items():
            with atomic_path(self.out / name, overwrite=True) as tmp:
                tmp.write_bytes(data)
            written.append(str(self.out / name))
        with self.lock:
            self.saved = written
        return written

    def command(self) -> str:
        """The `wakeup build` command that uses the saved corrections."""
        out = self.out
        parts = [
            "wakeup", "build", str(self.photo),
            "--annotations", str(out / "subject.json"),
            "--mask", str(out / "mask.png"),
            "--out", str(out / "build"),
        ]  # fmt: skip
        if self.clips != ["run"]:
            parts += ["--clips", ",".join(self.clips)]
        if self.fix_joints:
            parts += ["--fix-joints", ",".join(self.fix_joints)]
        if self.back != "mirror":
            parts += ["--back", self.back]
        if self.fit is not None:  # save() writes the edited pose after a fit
            parts += ["--pose", str(out / "pose.json")]
        if self.labels is not None:  # and the body-label map
            parts += ["--labels", str(out / "labels.png")]
        return shlex.join([*parts, "--overwrite"])


def template_labels(fit, template, mask: np.ndarray) -> np.ndarray:
    """The body label map over `mask` (H, W) int16: the fitted template's projected part
    labels (L_SMPL) relabelled over the person by the occlusion room's MRF (L_init), at up
    to `LABEL_MAX` pixels, then carried to every full-resolution person pixel."""
    from exporter.maps import label_map, render
    from exporter.occlusion.labels import initial_labels

    h, w = mask.shape
    s = min(1.0, LABEL_MAX / max(w, h))
    size = (max(1, round(w * s)), max(1, round(h * s)))
    cam = fit.camera.cropped(0.0, 0.0, s, *size)
    l_smpl = label_map(render(fit.points, template.faces, cam), template.part_labels)
    small_mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0
    if not small_mask.any():
        small_mask = _nearest(mask.astype(np.int16), size) > 0
    small = initial_labels(small_mask, l_smpl, len(PART_NAMES))
    # every full-res person pixel takes the label of the nearest labelled small pixel
    _, (ri, ci) = ndi.distance_transform_edt(small < 0, return_indices=True)
    rows, cols = np.nonzero(mask)
    sr = np.minimum(((rows + 0.5) * s).astype(int), size[1] - 1)
    sc = np.minimum(((cols + 0.5) * s).astype(int), size[0] - 1)
    out = np.full(mask.shape, -1, np.int16)
    out[rows, cols] = small[ri[sr, sc], ci[sr, sc]]
    return out


def _stroke(shape: tuple[int, int], path: np.ndarray, radius: float) -> np.ndarray:
    """(H, W) bool pixels within `radius` of the polyline `path` (pixel centres)."""
    canvas = np.zeros(shape, np.uint8)
    shift = 4  # sub-pixel precision of cv2's drawing
    pts = np.round((path - 0.5) * (1 << shift)).astype(np.int32)
    r = round(radius * (1 << shift))
    for p in pts:
        cv2.circle(canvas, tuple(map(int, p)), r, 1, -1, cv2.LINE_8, shift)
    if len(pts) > 1:
        cv2.polylines(canvas, [pts], False, 1, max(1, round(2 * radius)), cv2.LINE_8, shift)
    return canvas > 0


def _nearest(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`a` resampled to `size` (width, height) at the nearest pixel centre."""
    h, w = a.shape
    rows = ((np.arange(size[1]) + 0.5) * h / size[1]).astype(int)
    cols = ((np.arange(size[0]) + 0.5) * w / size[0]).astype(int)
    return a[rows[:, None], cols[None, :]]


def _png_rgba(rgba: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def _plain(v):
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v
