"""Head pose correction (Photo Wake-Up, "Final Steps"): a smooth warp that aligns the face.

The fit turns the template's head so its facial fiducials (nose and eyes) project as close
to the photo's as the body allows; a few pixels of mismatch remain, and the silhouette warp
f, which only matches outlines, does not remove them. Then the nose of the geometry sits
beside the nose of the texture. `align_face` adds to f, over the head only, a smooth
displacement that is exact at the fiducials, f'(p_k) = q_k (photo fiducial p_k, template
fiducial q_k, both in the working image), and fades to zero at the head region's border, so
the silhouette, the neck and the front/back rim are untouched.

The displacement is w(x) Σ_j c_j exp(-|x - p_j|² / 2σ²): w fades from 0 on the region's
border to 1 at `FADE` of its inscribed radius inside, σ is half the region's equivalent
radius, and the K coefficients solve the K x K system that makes it exact. When the face or
its fiducials are not detected, or they disagree with the template by more than
`MAX_SHIFT` of the head's size (a wrong detection), the step is skipped and says why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from exporter.body.fit import BodyFit, posed_keypoints
from exporter.body.parts import PART_INDEX
from exporter.body.template import Template
from exporter.character import PhotoCamera
from exporter.maps.views import View
from exporter.photo.keypoints import KEYPOINT_NAMES
from exporter.sampling import sample_bilinear
from exporter.warp.part import PartWarp

#: The canonical keypoints used as facial fiducials (ears sit on the outline: the boundary
#: matching already places them).
FIDUCIALS = ("nose", "left_eye", "right_eye")
#: Detections below this confidence are not used.
MIN_CONFIDENCE = 0.3
#: Largest accepted mismatch, as a fraction of the head region's equivalent diameter.
MAX_SHIFT = 0.25
#: Fraction of the region's inscribed radius over which the correction fades in.
FADE = 0.5


@dataclass(frozen=True)
class FaceAlignment:
    """The face correction of one front warp, and how well it aligns the fiducials."""

    names: tuple[str, ...]  # fiducials used
    image_points: np.ndarray  # (K, 2) photo fiducials p_k, working pixels
    template_points: np.ndarray  # (K, 2) projected template fiducials q_k, working pixels
    before_px: np.ndarray  # (K,) |f(p_k) - q_k|
    after_px: np.ndarray  # (K,) |f'(p_k) - q_k|
    offset: np.ndarray | None  # (H, W, 2) float32 added to f; None when skipped
    skipped: str | None = None  # why the correction was not applied

    def report(self) -> dict:
        """Plain numbers for report.json."""
        out: dict = {"applied": self.offset is not None, "fiducials": list(self.names)}
        if self.skipped:
            out["skipped"] = self.skipped
        if len(self.names):
            out["before_px"] = [round(float(v), 3) for v in self.before_px]
            out["after_px"] = [round(float(v), 3) for v in self.after_px]
        return out


def face_offset(
    region: np.ndarray, image_points: np.ndarray, shifts: np.ndarray
) -> np.ndarray | None:
    """(H, W, 2) smooth displacement inside `region`, equal to `shifts` (K, 2) at the
    `image_points` (K, 2) and zero on and outside the region's border; None when a point
    is not well inside the region."""
    h, w = region.shape
    inside = ndi.distance_transform_edt(region)
    radius = float(inside.max())
    fade = np.clip(inside / max(FADE * radius, 1.0), 0.0, 1.0)
    fade = fade * fade * (3.0 - 2.0 * fade)  # smoothstep: no crease where it reaches 1
    p = np.asarray(image_points, np.float64)
    wk = sample_bilinear(fade.astype(np.float32), p)
    if np.any(wk < 0.2):
        return None
    sigma = 0.5 * np.sqrt(region.sum() / np.pi)
    d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
    coef = np.linalg.solve(np.exp(-d2 / (2 * sigma**2)), np.asarray(shifts) / wk[:, None])
    rows, cols = np.nonzero(region)
    xy = np.stack([cols + 0.5, rows + 0.5], 1)
    g = np.exp(-((xy[:, None, :] - p[None, :, :]) ** 2).sum(-1) / (2 * sigma**2))
    out = np.zeros((h, w, 2), np.float32)
    out[rows, cols] = (fade[rows, cols, None] * (g @ coef)).astype(np.float32)
    return out


def align_face(
    f: np.ndarray,
    region: np.ndarray,
    names: tuple[str, ...],
    image_points: np.ndarray,
    template_points: np.ndarray,
) -> FaceAlignment:
    """The correction of the inverse warp `f` (H, W, 2) over the head `region` (H, W) bool
    that takes each photo fiducial `image_points[k]` to its template point
    `template_points[k]` (see the module docstring)."""
    p = np.asarray(image_points, np.float64).reshape(-1, 2)
    q = np.asarray(template_points, np.float64).reshape(-1, 2)
    names = tuple(names)
    empty = np.zeros(0)
    if len(p) == 0:
        return FaceAlignment(names, p, q, empty, empty, None, "no facial fiducials detected")
    if not region.any():
        return FaceAlignment(names, p, q, empty, empty, None, "no head region in the warp")
    shifts = q - sample_bilinear(np.asarray(f, np.float32), p)
    before = np.linalg.norm(shifts, axis=1)
    size = 2.0 * np.sqrt(region.sum() / np.pi)
    if before.max() > MAX_SHIFT * size:
        why = (
            f"the facial fiducials disagree with the fitted head by {before.max():.1f} px "
            f"(over {MAX_SHIFT:.0%} of the head): probably a wrong detection"
        )
        return FaceAlignment(names, p, q, before, before, None, why)
    offset = face_offset(region, p, shifts)
    if offset is None:
        why = "a facial fiducial lies on the head's outline"
        return FaceAlignment(names, p, q, before, before, None, why)
    after = np.linalg.norm(q - sample_bilinear((f + offset).astype(np.float32), p), axis=1)
    return FaceAlignment(names, p, q, before, after, offset)


def face_alignment(
    warp: PartWarp,
    view: View,
    keypoints: np.ndarray,
    fit: BodyFit,
    template: Template,
    camera: PhotoCamera,
    to_working: Callable[[np.ndarray], np.ndarray],
) -> FaceAlignment:
    """The head pose correction of the front `warp` (of the template `view`) from the photo's
    facial keypoints.

    The head region is the person's pixels whose warped template point lies on the head
    (holes take the nearest label); the template fiducials are the fitted body's landmark
    vertices projected through the working `camera`; `to_working` takes photo pixels to
    working pixels (`WorkingFrame.to_working`).
    """
    rows = [KEYPOINT_NAMES.index(n) for n in FIDUCIALS]
    seen = [k for k in rows if keypoints[k, 2] >= MIN_CONFIDENCE]
    names = tuple(KEYPOINT_NAMES[k] for k in seen)
    image_pts = to_working(keypoints[seen, :2])
    template_pts = camera.project(posed_keypoints(fit)[seen])
    known = warp.tri >= 0
    lab = np.full(warp.tri.shape, -1, np.int64)
    lab[known] = template.part_labels[view.faces[warp.tri[known], 0]]
    if known.any() and not known.all():
        near = ndi.distance_transform_edt(~known, return_indices=True)[1]
        lab = lab[near[0], near[1]]
    head = warp.mask & (lab == PART_INDEX["head"])
    comps, n = ndi.label(head)
    if n > 1:  # the largest piece (a hand raised to the face can be a second one)
        head = comps == 1 + int(np.argmax(ndi.sum(head, comps, range(1, n + 1))))
    head = ndi.binary_fill_holes(head) & warp.mask
    return align_face(warp.f, head, names, image_pts, template_pts)


def face_picture(image: np.ndarray, face: FaceAlignment, zoom: int = 4) -> np.ndarray:
    """The head of the working photo (RGB), enlarged, with the photo's fiducials (green), the
    fitted template's (red, arrows to where the correction takes them) and the shift in
    pixels; the correction's extent is tinted. For `--debug-dir`."""
    import cv2

    h, w = image.shape[:2]
    pts = np.vstack([face.image_points, face.template_points]).reshape(-1, 2)
    if face.offset is not None:
        rows, cols = np.nonzero(np.linalg.norm(face.offset, axis=2) > 0)
        box = [cols.min(), rows.min(), cols.max() + 1, rows.max() + 1]
    elif len(pts):
        c = pts.mean(0)
        box = [c[0] - 30, c[1] - 30, c[0] + 30, c[1] + 30]
    else:
        box = [0, 0, w, h]
    x0, y0 = max(0, int(box[0]) - 8), max(0, int(box[1]) - 8)
    x1, y1 = min(w, int(box[2]) + 8), min(h, int(box[3]) + 8)
    crop = np.asarray(image[y0:y1, x0:x1], np.float64)
    if face.offset is not None:
        inside = np.linalg.norm(face.offset[y0:y1, x0:x1], axis=2) > 0
        crop[inside] = 0.8 * crop[inside] + 0.2 * np.array([80, 160, 255])
    big = cv2.resize(crop.astype(np.uint8), None, fx=zoom, fy=zoom, interpolation=cv2.INTER_CUBIC)

    def at(p):
        return round(float(p[0] - x0) * zoom), round(float(p[1] - y0) * zoom)

    for p, q in zip(face.image_points, face.template_points, strict=True):
        cv2.arrowedLine(big, at(q), at(p), (255, 60, 60), 1, cv2.LINE_AA, tipLength=0.2)
        cv2.circle(big, at(q), 4, (255, 60, 60), 1, cv2.LINE_AA)
        cv2.circle(big, at(p), 4, (40, 220, 40), 1, cv2.LINE_AA)
    label = (
        f"fiducial mismatch {face.before_px.max():.1f} px -> {face.after_px.max():.2f} px"
        if face.offset is not None
        else f"skipped: {face.skipped}"
    )
    cv2.putText(big, label[:60], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return big
