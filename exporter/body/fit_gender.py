"""Which body the photo supports: the MakeHuman gender slider from silhouette evidence.

Sex is not guessed from nothing. The 2D keypoints carry no sound evidence for it: fitting the
gender slider to them put three men of the shared photos at 0.15 … 0.43 (the template's
female chest) and a woman at 0.58. So the fit's body is neutral (gender 0.5) unless the
silhouette's proportions say otherwise, or the user says so (`--body`).

The evidence is two width ratios of the person mask, each measured across one image row
through the torso's centre line (shoulder keypoints' midpoint → hips' midpoint):

- shoulders / hips: the row a tenth of the way from the shoulders to the hips (deltoids
  included) over the row through the hip keypoints;
- waist / hips: the row at 0.6 of that way over the hip row.

The same ratios of the fitted template, rendered in the fitted pose and camera as fully
female (gender 0) and fully male (gender 1), at its own projected keypoints (arms left out of
the waist and hip rows), give the range a body of the fitted build spans; each photo ratio is
placed on it as t = (photo - female) / (male - female). Clothes, hair and held things widen
silhouettes in ways no template explains (a hoodie's hem reads as wide hips, a suit's pads as
wide shoulders), so the rule is conservative:

- evidence only from a plain standing posture and clean rows: the torso upright (within
  `MAX_LEAN_DEG` of the image's vertical), the upper arms hanging (within `MAX_ARM_DEG` of
  straight down) and the thighs near vertical (within `MAX_THIGH_DEG`: a leg lifted to the
  side widens the hip row), each row's mask run free of the arms (no elbow-wrist segment
  crosses it, nor an upper arm the waist and hip rows), every arm and leg keypoint present,
  and a template range of at least `MIN_RANGE`;
- male only when both ratios sit at `DECIDE` or more of the way to the male template,
  female only when both sit at 1 - `DECIDE` or less;
- evidence moves the slider half way (`EVIDENCE_GENDER`: 0.25 or 0.75), never to an extreme.

On the synthetic renders of the template (`tools/make_synthetic.py`) gender 0 and 1 are
recognised in the rest, walk and natural poses and 0.5 stays neutral. On the sample and the
shared photos every build stays neutral: arms over the waist or hips, hands on the hips, a
lifted leg, a template range too narrow to tell, or (the sample, a gender 0.7 body) ratios
75-80 % of the way to the male body's, short of clear.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from exporter.body.fit_landmarks import template_landmarks
from exporter.body.parts import PART_INDEX
from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
from exporter.errors import UsageError
from exporter.photo.keypoints import INDEX

#: `--body` choices and their gender slider (None: neutral unless the silhouette decides).
BODIES: dict[str, float | None] = {"auto": None, "neutral": 0.5, "female": 0.0, "male": 1.0}
#: Where the shoulder, waist and hip rows sit on the way from the shoulders to the hips.
ROWS: dict[str, float] = {"shoulder": 0.1, "waist": 0.6, "hip": 1.0}
MAX_LEAN_DEG = 20.0  # torso axis from the image's vertical
MAX_ARM_DEG = 50.0  # shoulder → elbow from straight down (an A-pose is about 42)
MAX_THIGH_DEG = 25.0  # hip → knee from straight down
MIN_RANGE = 0.05  # smallest female-to-male spread of a template ratio that can tell them apart
DECIDE = 0.75  # share of the female → male range both ratios must pass
EVIDENCE_GENDER = {"female": 0.25, "male": 0.75, "none": 0.5}
WORK_HEIGHT = 320  # person height (px) the widths are measured at
_ARM_SEGMENTS = {"upper": ("shoulder", "elbow"), "fore": ("elbow", "wrist")}


def body_gender(body: str) -> float | None:
    """The gender slider of a `--body` choice (None for "auto"); UsageError otherwise."""
    if body not in BODIES:
        raise UsageError(f"must be one of {', '.join(BODIES)}, got {body!r}", option="body")
    return BODIES[body]


@dataclass(frozen=True)
class GenderEvidence:
    """The silhouette's width ratios, the template's female / male ratios and the verdict."""

    photo: tuple[float, float]  # shoulders / hips, waist / hips (nan: row not clean)
    female: tuple[float, float]
    male: tuple[float, float]
    verdict: str  # "female", "male" or "none"
    reason: str

    @property
    def gender(self) -> float:
        return EVIDENCE_GENDER[self.verdict]

    def report(self) -> dict:
        def r(v):
            return [None if not np.isfinite(x) else round(float(x), 3) for x in v]

        return {
            "verdict": self.verdict,
            "reason": self.reason,
            "shoulder_hip_waist_hip": {"photo": r(self.photo), "female": r(self.female),
                                       "male": r(self.male)},
        }  # fmt: skip


def _run(mask: np.ndarray, x: int, y: int) -> tuple[int, int] | None:
    """The [left, right] columns of the mask run through pixel (x, y), None if outside."""
    h, w = mask.shape
    if not (0 <= y < h and 0 <= x < w) or not mask[y, x]:
        return None
    row = mask[y]
    gaps = np.flatnonzero(~row)
    left = gaps[gaps < x]
    right = gaps[gaps > x]
    return (int(left[-1]) + 1 if len(left) else 0, int(right[0]) - 1 if len(right) else w - 1)


def _crossings(kp: np.ndarray, segment: tuple[str, str], y: float) -> list[float]:
    """x where each side's arm `segment` (keypoint stems) crosses row y."""
    xs = []
    for side in ("left", "right"):
        a, b = kp[INDEX[f"{side}_{segment[0]}"]], kp[INDEX[f"{side}_{segment[1]}"]]
        if (a[1] - y) * (b[1] - y) <= 0 and a[1] != b[1]:
            xs.append(float(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0])))
    return xs


def row_widths(mask: np.ndarray, kp: np.ndarray, arms: bool) -> dict[str, float]:
    """Mask widths (px) of the `ROWS` through the torso centre line of keypoints `kp`.

    With `arms`, a row whose run an arm crosses (forearms everywhere, upper arms below the
    shoulder row) is nan: its width is not the torso's.
    """
    out = {}
    for name, c in _row_centres(kp).items():
        run = _run(mask, round(float(c[0])), round(float(c[1])))
        if run is None:
            out[name] = np.nan
            continue
        segments = ("fore",) if name == "shoulder" else ("fore", "upper")
        xs = [x for s in segments for x in _crossings(kp, _ARM_SEGMENTS[s], c[1])] if arms else []
        crossed = any(run[0] <= x <= run[1] for x in xs)
        out[name] = np.nan if crossed else float(run[1] - run[0] + 1)
    return out


def _row_centres(kp: np.ndarray) -> dict[str, np.ndarray]:
    """The image point (2,) where each of the `ROWS` crosses the torso centre line."""
    mid = {
        p: 0.5 * (kp[INDEX[f"left_{p}"], :2] + kp[INDEX[f"right_{p}"], :2])
        for p in ("shoulder", "hip")
    }
    return {name: mid["shoulder"] + t * (mid["hip"] - mid["shoulder"]) for name, t in ROWS.items()}


def _on_rows(xy: np.ndarray, faces: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """(F,) the faces whose projection (`xy` (V, 2)) reaches a pixel centre of a measured row,
    with a pixel to spare: the mask of those faces alone has the same rows as the whole
    mesh's (a pixel is covered by the triangles over its centre), at a fraction of the
    rasterization (the ratios read three rows)."""
    y = xy[faces, 1]
    lo, hi = y.min(axis=1) - 1.0, y.max(axis=1) + 1.0
    out = np.zeros(len(faces), dtype=bool)
    for c in _row_centres(kp).values():
        centre = round(float(c[1])) + 0.5
        out |= (lo <= centre) & (centre <= hi)
    return out


def _from_down(kp: np.ndarray, top: tuple[str, ...], bottom: tuple[str, ...]) -> float:
    """Angle (degrees) of the mean of keypoints `top` → mean of `bottom` from straight down."""
    d = kp[[INDEX[k] for k in bottom], :2].mean(0) - kp[[INDEX[k] for k in top], :2].mean(0)
    return float(np.degrees(np.arctan2(abs(d[0]), d[1])))


def _ratios(w: dict[str, float]) -> tuple[float, float]:
    return (w["shoulder"] / w["hip"], w["waist"] / w["hip"])


def _template_ratios(fit, template, gender: float, camera) -> tuple[float, float]:
    """Shoulder / hip and waist / hip of the fitted template at `gender`, in the fit's pose,
    through `camera`, measured at its own projected keypoints."""
    from exporter.maps.raster import rasterize

    body = template.shape(replace(fit.params, gender=gender))
    world = forward_kinematics(
        body.parents, posed_locals(body.rest_local, fit.rotations, fit.root_translation)
    )
    points = skin_points(body.points, body.skin, body.rest_world, world)
    kp = camera.project(template_landmarks().positions(body.points, body.skin,
                                                       body.rest_world, world))  # fmt: skip
    kp = np.concatenate([kp, np.ones((len(kp), 1))], axis=1)
    labels = body.part_labels[body.faces]
    arm = np.isin(labels, [PART_INDEX["arm_l"], PART_INDEX["arm_r"]]).all(axis=1)
    rows = _on_rows(camera.project(points), body.faces, kp)
    full = row_widths(rasterize(points, body.faces, camera, draw=rows).mask, kp, arms=False)
    torso = row_widths(rasterize(points, body.faces, camera, draw=rows & ~arm).mask, kp, arms=False)
    return _ratios({"shoulder": full["shoulder"], "waist": torso["waist"], "hip": torso["hip"]})


def _no(photo, female=(np.nan,) * 2, male=(np.nan,) * 2, reason="") -> GenderEvidence:
    return GenderEvidence(tuple(photo), tuple(female), tuple(male), "none", reason)


def gender_evidence(fit, template, keypoints: np.ndarray, mask: np.ndarray) -> GenderEvidence:
    """What the silhouette `mask` says about the gender of the fitted body (module docstring).

    `fit` is a `BodyFit` made at gender 0.5, `keypoints` (K, 3) the photo's.
    """
    nan2 = (np.nan, np.nan)
    parts = ("shoulder", "elbow", "wrist", "hip", "knee")
    needed = [f"{s}_{p}" for s in ("left", "right") for p in parts]
    if mask is None or not mask.any() or any(keypoints[INDEX[k], 2] <= 0 for k in needed):
        return _no(nan2, reason="no mask or arm / leg keypoints missing")
    ys = np.flatnonzero(mask.any(1))
    scale = min(1.0, WORK_HEIGHT / max(float(ys[-1] - ys[0] + 1), 1.0))
    h, w = mask.shape
    sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
    small = cv2.resize(mask.astype(np.uint8) * 255, (sw, sh), interpolation=cv2.INTER_AREA) >= 128
    kp = keypoints.astype(np.float64).copy()
    kp[:, :2] *= sw / w
    posture = [(("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"), MAX_LEAN_DEG)]
    posture += [((f"{s}_{a}",), (f"{s}_{b}",), limit) for s in ("left", "right")
                for a, b, limit in (("shoulder", "elbow", MAX_ARM_DEG),
                                    ("hip", "knee", MAX_THIGH_DEG))]  # fmt: skip
    for top, bottom, limit in posture:
        if _from_down(kp, top, bottom) > limit:
            return _no(nan2, reason="not a plain standing posture (arms down, legs straight)")
    photo = _ratios(row_widths(small, kp, arms=True))
    if not np.all(np.isfinite(photo)):
        return _no(photo, reason="an arm crosses the shoulder, waist or hip row")
    camera = fit.camera.cropped(0.0, 0.0, sw / w, sw, sh)
    female = _template_ratios(fit, template, 0.0, camera)
    male = _template_ratios(fit, template, 1.0, camera)
    spread = np.subtract(male, female)
    if not np.all(np.isfinite(spread)) or np.any(spread < MIN_RANGE):
        return _no(photo, female, male, "the template's female and male ratios are too close")
    t = (np.subtract(photo, female)) / spread
    if np.all(t >= DECIDE):
        return GenderEvidence(photo, female, male, "male", "both ratios near the male body's")
    if np.all(t <= 1.0 - DECIDE):
        return GenderEvidence(photo, female, male, "female", "both ratios near the female body's")
    return _no(photo, female, male, "the ratios do not clearly favour either body")
