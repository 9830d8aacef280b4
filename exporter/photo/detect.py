"""Person detection and 2D pose behind a small backend interface.

A backend turns an RGB image into candidate people, each with canonical keypoints and a
per-pixel person probability. The default backend runs MediaPipe's models offline on the
LiteRT interpreter (`exporter.photo.blazepose`): the selfie segmentation model finds every
person-shaped region of the frame, then the FULL BlazePose model is run on a crop around
each region for 33 landmarks and its own, sharper person mask.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from exporter.photo import keypoints as kpt
from exporter.photo.blazepose import BlazePose, PoseResult

MIN_REGION_FRACTION = 0.002  # selfie-mask regions smaller than this share of the frame are noise
MAX_PEOPLE = 6
CROP_MARGIN = 0.25  # crop around a region grows by this fraction of its size on each side


@dataclass(frozen=True)
class PersonCandidate:
    """One detected person in the analysed image's pixels."""

    keypoints: np.ndarray  # (K, 3) float32 canonical keypoints
    probability: np.ndarray  # (H, W) float32 person probability in [0, 1]
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1 of the probability > 0.5 region
    score: float  # detector confidence in [0, 1]

    @property
    def area(self) -> int:
        return int((self.probability > 0.5).sum())

    @property
    def centre(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bbox
        return (x0 + x1) / 2, (y0 + y1) / 2


class PoseBackend(Protocol):
    """What the analysis needs from a detector; BlazePose today, others later."""

    name: str

    def detect(self, image: np.ndarray) -> list[PersonCandidate]:
        """All people found in an RGB uint8 image, in no particular order."""
        ...


class PoseModels(Protocol):
    """The two models a `RegionPoseBackend` runs: people regions, then one pose per crop."""

    def segment(self, image: np.ndarray) -> np.ndarray:
        """(H, W) float32 probability of 'any person' for an RGB uint8 image."""
        ...

    def pose(self, image: np.ndarray) -> PoseResult | None:
        """Landmarks and mask of the most prominent person in an RGB uint8 image, or None."""
        ...


@contextlib.contextmanager
def quiet_native_stderr():
    """Silence the native runtimes' log lines (TFLite/absl write to fd 2 directly).

    Set WAKEUP_NATIVE_LOG=1 to see them.
    """
    if os.environ.get("WAKEUP_NATIVE_LOG"):
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return (0, 0, 0, 0)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


class RegionPoseBackend:
    """People regions from a segmentation model, then BlazePose on a square crop of each.

    `models` runs the networks (LiteRT by default; MediaPipe's own runtime in
    `exporter.photo.mediapipe_reference`); the crops, the re-crop around the landmarks found
    and the choice between overlapping finds are the same whatever runs them. `name` (the
    keypoint source in reports) names the models, not the runtime: both give the same
    landmarks (tests/test_photo_detect.py).
    """

    def __init__(
        self, models: PoseModels, name: str = "mediapipe-pose-full", min_visibility: float = 0.0
    ) -> None:
        self.models = models
        self.name = name
        self.min_visibility = min_visibility

    def _pose(self, rgb: np.ndarray, x0: int, y0: int, shape: tuple[int, int]):
        with quiet_native_stderr():
            result = self.models.pose(np.ascontiguousarray(rgb))
        if result is None:
            return None
        ch, cw = rgb.shape[:2]
        lm = result.landmarks + np.array([x0, y0, 0.0])
        raw_xy = lm[:, :2].copy()
        h, w = shape
        outside = (lm[:, 0] < 0) | (lm[:, 0] >= w) | (lm[:, 1] < 0) | (lm[:, 1] >= h)
        lm[outside, 2] = 0.0  # predicted beyond the frame: not seen
        lm[lm[:, 2] < self.min_visibility, 2] = 0.0
        keypoints = kpt.from_array(lm, "mediapipe33")
        prob = np.zeros(shape, np.float32)
        prob[y0 : y0 + ch, x0 : x0 + cw] = result.mask
        score = float(np.mean(lm[[11, 12, 23, 24], 2]))
        return keypoints, prob, score, raw_xy

    def _pose_in_box(self, image, labels, keep, box):
        """Pose in a square crop around `box`, re-cropped once around the landmarks found.

        The selfie mask often misses the lower legs, so the first crop can cut the feet off;
        BlazePose still predicts them (low visibility), and a crop around all 33 landmarks
        then shows the whole body.
        """
        h, w = image.shape[:2]
        found = None
        for _ in range(2):
            x0, y0, x1, y1 = _square(box, (h, w))
            crop = image[y0:y1, x0:x1]
            if labels is not None:
                crop = _hide_others(crop, labels[y0:y1, x0:x1], keep)
            again = self._pose(crop, x0, y0, (h, w))
            if again is None:
                break
            found = again
            xy = again[3]
            new_box = (xy[:, 0].min(), xy[:, 1].min(), xy[:, 0].max(), xy[:, 1].max())
            if _covers(box, new_box):
                break
            box = new_box
        return found

    def detect(self, image: np.ndarray) -> list[PersonCandidate]:
        h, w = image.shape[:2]
        with quiet_native_stderr():
            seg = self.models.segment(np.ascontiguousarray(image))
        regions = (seg > 0.5).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(regions, connectivity=8)
        order = sorted(range(1, n), key=lambda i: -stats[i, cv2.CC_STAT_AREA])
        order = [i for i in order if stats[i, cv2.CC_STAT_AREA] >= MIN_REGION_FRACTION * h * w]
        order = order[:MAX_PEOPLE]
        boxes = [
            (stats[i, 0], stats[i, 1], stats[i, 0] + stats[i, 2], stats[i, 1] + stats[i, 3])
            for i in order
        ]
        people: list[PersonCandidate] = []
        for keep, box in zip(order, boxes, strict=True):
            found = self._pose_in_box(image, labels if len(order) > 1 else None, keep, box)
            if found is None:
                continue
            keypoints, prob, score, _ = found
            cand = PersonCandidate(keypoints, prob, _bbox(prob > 0.5), score)
            if cand.area == 0 or any(_same_person(cand, p) for p in people):
                continue
            people.append(cand)
        if not people:  # no region held a person: try the whole frame
            found = self._pose(image, 0, 0, (h, w))
            if found is not None:
                keypoints, prob, score, _ = found
                if (prob > 0.5).any():
                    people.append(PersonCandidate(keypoints, prob, _bbox(prob > 0.5), score))
        return people


def _square(box, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """A square crop (clipped to the image) around `box` with `CROP_MARGIN` on each side."""
    h, w = shape
    x0, y0, x1, y1 = (float(v) for v in box)
    side = max(x1 - x0, y1 - y0, 16.0) * (1 + 2 * CROP_MARGIN)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return (
        max(0, int(cx - side / 2)),
        max(0, int(cy - side / 2)),
        min(w, int(np.ceil(cx + side / 2))),
        min(h, int(np.ceil(cy + side / 2))),
    )


def _covers(box, inner) -> bool:
    """Whether `inner` lies inside `box` grown by half the crop margin."""
    x0, y0, x1, y1 = box
    m = 0.5 * CROP_MARGIN * max(x1 - x0, y1 - y0)
    return inner[0] >= x0 - m and inner[1] >= y0 - m and inner[2] <= x1 + m and inner[3] <= y1 + m


def _hide_others(crop: np.ndarray, labels: np.ndarray, keep: int) -> np.ndarray:
    """The crop with other people's regions painted in the background colour.

    A crop around one person often catches part of a neighbour, which misleads the pose
    model; hiding the neighbour keeps its landmarks on the person the crop is for.
    """
    others = ((labels > 0) & (labels != keep)).astype(np.uint8)
    if not others.any():
        return crop
    pad = max(3, round(0.02 * max(crop.shape[:2])))
    others = cv2.dilate(others, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8)) > 0
    background = (labels == 0) & ~others
    fill = np.median(crop[background], axis=0) if background.any() else np.full(3, 128)
    out = crop.copy()
    out[others & (labels != keep)] = fill.astype(np.uint8)
    return out


def _same_person(a: PersonCandidate, b: PersonCandidate) -> bool:
    """Two crops that found the same body (masks overlapping by more than half)."""
    ma, mb = a.probability > 0.5, b.probability > 0.5
    inter = float((ma & mb).sum())
    return inter > 0.5 * min(ma.sum(), mb.sum())


@functools.cache
def default_backend() -> PoseBackend:
    """The detector used when the caller names none: MediaPipe's models on LiteRT."""
    return RegionPoseBackend(BlazePose())
