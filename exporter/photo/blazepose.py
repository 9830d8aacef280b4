"""MediaPipe's single-image BlazePose and selfie-segmentation pipelines on LiteRT.

The three TFLite models of MediaPipe 0.10.21 (`models/`, see its NOTICE) run on
`ai-edge-litert`'s interpreter; the steps around them follow MediaPipe's CPU graphs for a
still image (`pose_landmark_cpu` with `static_image_mode`, `selfie_segmentation_cpu`), with
their settings:

- selfie segmentation: the whole frame stretched to 256x256 (values 0..1, zero border), the
  mask taken as is and resized back bilinearly;
- pose detection: the frame letterboxed into 224x224 (values -1..1, zero border), 2254 SSD
  anchors, sigmoid scores kept from 0.5, the best cluster of a weighted non-maximum
  suppression (IoU > 0.3) averaged by score;
- region of interest: centred on the detector's first keypoint (mid-hip), a square twice its
  distance to the second one, grown 1.25x, turned so that the body axis points up;
- landmarks: that rotated square warped to 256x256 (values 0..1, edge pixels replicated), 39
  landmarks x (x, y, z, visibility, presence) with sigmoid visibility, positions refined on
  the 64x64 heatmaps (9x9 window, where the peak reaches 0.5), the pose kept when the
  presence flag exceeds 0.5; the person mask is the sigmoid of the mask output, warped back.

Geometry is computed in float32 in MediaPipe's order of operations and the warps are
OpenCV's reference ones (`exporter.photo.cvwarp`), so that the model inputs equal MediaPipe's
byte for byte; MediaPipe's `atan2f` can differ from a correctly rounded one by one unit in
the last place, which moves a few crop pixels by one grey level. Landmarks then match
MediaPipe's to 0.02 px and person masks to IoU 0.998 (tests/test_photo_detect.py).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from exporter.photo.cvwarp import warp_affine_f32, warp_perspective_u8

MODELS = Path(__file__).parent / "models"
DETECT_SIZE = 224
LANDMARK_SIZE = 256
SELFIE_SIZE = 256
MIN_DETECTION_SCORE = 0.5
MIN_PRESENCE = 0.5
NMS_IOU = 0.3
ROI_SCALE = 1.25
# The 0.10.21 wheel refines on 9x9 windows (the proto default; measured: 7x7, as the graph's
# source says today, moves landmarks up to 3 px away from the wheel's).
HEATMAP_KERNEL = 9
MIN_HEATMAP_CONFIDENCE = 0.5
NUM_POSE_LANDMARKS = 33  # of the model's 39; the rest are auxiliary (ROI tracking)


F32 = np.float32


@dataclass(frozen=True)
class RotatedRect:
    """A region of the image in pixels: centre, size, rotation (radians, clockwise on screen).

    Float32, as MediaPipe keeps it.
    """

    cx: np.float32
    cy: np.float32
    width: np.float32
    height: np.float32
    rotation: np.float32


@dataclass(frozen=True)
class PoseResult:
    """One person's landmarks and mask in the pixels of the image the pose ran on."""

    landmarks: np.ndarray  # (33, 3) float64: x, y, visibility
    mask: np.ndarray  # (H, W) float32 person probability


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """Float32 logistic function as MediaPipe's calculators compute it.

    They call C's `expf`, which a float64 exponential rounded to float32 reproduces (numpy's
    float32 exponential is sometimes one unit in the last place off).
    """
    x = np.clip(np.asarray(x, F32), -80.0, 80.0)
    return F32(1.0) / (F32(1.0) + np.exp(-x.astype(np.float64)).astype(F32))


def _normalize_radians(angle: np.float32) -> np.float32:
    return F32(angle - 2 * math.pi * math.floor((angle + math.pi) / (2 * math.pi)))


@functools.cache
def _interpreter(name: str):
    from ai_edge_litert.interpreter import Interpreter

    # one thread: each model runs in 4-16 ms, and parallel builds already fill the cores
    interpreter = Interpreter(model_path=str(MODELS / f"{name}.tflite"), num_threads=1)
    interpreter.allocate_tensors()
    return interpreter


def _run(name: str, tensor: np.ndarray) -> list[np.ndarray]:
    """The model's outputs (batch dimension dropped) for one input tensor."""
    interpreter = _interpreter(name)
    interpreter.set_tensor(interpreter.get_input_details()[0]["index"], tensor[None])
    interpreter.invoke()
    return [interpreter.get_tensor(d["index"])[0] for d in interpreter.get_output_details()]


def _whole(size: tuple[int, int]) -> RotatedRect:
    w, h = size
    return RotatedRect(F32(0.5) * F32(w), F32(0.5) * F32(h), F32(w), F32(h), F32(0.0))


def _pad_roi(rect: RotatedRect, size: tuple[int, int]) -> tuple[RotatedRect, np.ndarray]:
    """Grow `rect` to the tensor's aspect ratio; the letterbox padding (l, t, r, b) it adds."""
    tensor_aspect = F32(size[1]) / F32(size[0])
    roi_aspect = rect.height / rect.width
    if tensor_aspect > roi_aspect:
        pad = (F32(1.0) - roi_aspect / tensor_aspect) / F32(2.0)
        width, height, padding = rect.width, rect.width * tensor_aspect, [0, pad, 0, pad]
    else:
        pad = (F32(1.0) - tensor_aspect / roi_aspect) / F32(2.0)
        width, height, padding = rect.height / tensor_aspect, rect.height, [pad, 0, pad, 0]
    grown = RotatedRect(rect.cx, rect.cy, width, height, rect.rotation)
    return grown, np.array(padding, F32)


def _unletterbox(xy: np.ndarray, padding: np.ndarray) -> np.ndarray:
    """Normalised tensor coordinates (N, 2) back to the unpadded region's."""
    left, top, right, bottom = padding
    x = (xy[:, 0] - left) / (F32(1.0) - (left + right))
    y = (xy[:, 1] - top) / (F32(1.0) - (top + bottom))
    return np.stack([x, y], axis=1)


def _image_to_tensor(
    image: np.ndarray,
    rect: RotatedRect,
    size: tuple[int, int],
    value_range: tuple[float, float],
    replicate: bool,
) -> np.ndarray:
    """The rotated `rect` of an RGB uint8 image as a float32 (h, w, 3) tensor.

    The rectangle's corners map onto the tensor's (a perspective fit through four points, as
    MediaPipe does); pixels are sampled bilinearly in uint8, then scaled to `value_range`.
    """
    w, h = size
    degrees = float(F32(rect.rotation * F32(180.0)) / math.pi)
    corners = cv2.boxPoints(
        ((float(rect.cx), float(rect.cy)), (float(rect.width), float(rect.height)), degrees)
    )
    target = np.array([[0, h], [0, 0], [w, 0], [w, h]], np.float32)
    to_tensor = cv2.getPerspectiveTransform(corners.astype(np.float32), target)
    to_source = cv2.invert(to_tensor, flags=cv2.DECOMP_LU)[1]
    crop = warp_perspective_u8(image, to_source, size, replicate)
    lo, hi = value_range
    scale = F32(F32(hi - lo) / F32(255.0))  # one rounding of x * scale + lo, as OpenCV's
    return (crop * np.float64(scale) + np.float64(F32(lo))).astype(np.float32)


def segment_people(image: np.ndarray) -> np.ndarray:
    """Selfie-segmentation person probability (H, W) float32 of an RGB uint8 image."""
    h, w = image.shape[:2]
    size = (SELFIE_SIZE, SELFIE_SIZE)
    tensor = _image_to_tensor(image, _whole((w, h)), size, (0.0, 1.0), replicate=False)
    (mask,) = _run("selfie_segmentation", tensor)
    return cv2.resize(mask[..., 0], (w, h), interpolation=cv2.INTER_LINEAR)


@functools.cache
def ssd_anchors() -> np.ndarray:
    """(2254, 2) float32 anchor centres (x, y) of the pose detector, normalised; 1x1 anchors.

    Strides 8, 16, 32, 32, 32 on 224 px; layers of one stride share a grid; each layer puts
    two anchors (its own scale and the interpolated one) on every cell.
    """
    strides, per_layer = (8, 16, 32, 32, 32), 2
    centres = []
    for stride in sorted(set(strides)):
        n = per_layer * strides.count(stride)
        cells = math.ceil(DETECT_SIZE / stride)
        line = (np.arange(cells, dtype=F32) + F32(0.5)) / F32(cells)
        ys, xs = np.meshgrid(line, line, indexing="ij")
        grid = np.stack([xs, ys], -1).reshape(-1, 1, 2)
        centres.append(np.repeat(grid, n, axis=1).reshape(-1, 2))
    return np.concatenate(centres)


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one (xmin, ymin, xmax, ymax) box with each of `boxes`."""
    iw = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    ih = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = iw * ih
    area = (box[2] - box[0]) * (box[3] - box[1])
    union = area + (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0)


def detect_pose(image: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The best pose detection's 4 keypoints (float32, normalised in the image) and score."""
    h, w = image.shape[:2]
    rect, padding = _pad_roi(_whole((w, h)), (DETECT_SIZE, DETECT_SIZE))
    size = (DETECT_SIZE, DETECT_SIZE)
    tensor = _image_to_tensor(image, rect, size, (-1.0, 1.0), replicate=False)
    raw, logits = sorted(_run("pose_detection", tensor), key=lambda t: -t.shape[-1])
    scores = _sigmoid(logits[:, 0])
    anchors = ssd_anchors()
    scale = F32(DETECT_SIZE)
    centre, extent = raw[:, :2] / scale + anchors, raw[:, 2:4] / scale
    low = centre - extent / F32(2.0)
    boxes = np.concatenate([low, low + ((centre + extent / F32(2.0)) - low)], axis=1)
    keypoints = raw[:, 4:12].reshape(-1, 4, 2) / scale + anchors[:, None, :]
    keep = (scores >= MIN_DETECTION_SCORE) & (extent >= 0).all(axis=1)
    if not keep.any():
        return None
    boxes, keypoints, scores = boxes[keep], keypoints[keep], scores[keep]
    order = np.argsort(-scores, kind="stable")
    best = order[0]
    similar = _iou(boxes[best], boxes) > NMS_IOU
    total, points = F32(0.0), np.zeros((4, 2), F32)
    for i in order[similar[order]]:  # float32 sums in score order, as MediaPipe's loop
        total += scores[i]
        points += keypoints[i] * scores[i]
    return _unletterbox(points / total, padding), float(scores[best])


def pose_roi(points: np.ndarray, size: tuple[int, int]) -> RotatedRect:
    """The landmark model's region (pixels) from the detector's keypoints (normalised).

    Float32 throughout, through MediaPipe's normalised rectangle: centre on keypoint 0, side
    twice its distance to keypoint 1, grown `ROI_SCALE`x; turned so 0 -> 1 points up.
    """
    fw, fh = F32(size[0]), F32(size[1])
    x0, y0 = points[0, 0] * fw, points[0, 1] * fh
    x1, y1 = points[1, 0] * fw, points[1, 1] * fh
    side = F32(np.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0)) * F32(2.0))
    target = F32(math.pi * 90 / 180.0)
    angle = F32(math.atan2(-(y1 - y0), x1 - x0))  # C's atan2f, rounded once like it
    rotation = _normalize_radians(target - angle)
    long_side = max((side / fw) * fw, (side / fh) * fh)
    width = long_side / fw * F32(ROI_SCALE)
    height = long_side / fh * F32(ROI_SCALE)
    return RotatedRect((x0 / fw) * fw, (y0 / fh) * fh, width * fw, height * fh, rotation)


def _refine_on_heatmap(xy: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """Landmarks (normalised in the crop) moved to their heatmap's local centre of mass."""
    hh, hw, _ = heatmap.shape
    out = xy.copy()
    r = (HEATMAP_KERNEL - 1) // 2
    for i, (x, y) in enumerate(xy):
        col, row = int(x * hw), int(y * hh)  # truncation toward zero, as in C++
        if not (0 <= col < hw and 0 <= row < hh):
            continue
        rows = slice(max(0, row - r), min(hh, row + r + 1))
        cols = slice(max(0, col - r), min(hw, col + r + 1))
        conf = _sigmoid(heatmap[rows, cols, i])
        total = conf.sum()
        if conf.max() >= MIN_HEATMAP_CONFIDENCE and total > 0:
            gy, gx = np.mgrid[rows, cols]
            out[i] = ((gx * conf).sum() / hw / total, (gy * conf).sum() / hh / total)
    return out


def _mask_to_image(rect: RotatedRect, image_size: tuple[int, int], mask_size: int) -> np.ndarray:
    """2x3 map from image pixels to mask pixels, as MediaPipe's inverse projection builds it.

    The crop's matrix takes normalised crop coordinates to normalised image coordinates; its
    inverse is scaled to the mask's pixels on one side and the image's on the other.
    """
    w, h = F32(image_size[0]), F32(image_size[1])
    c, s = np.cos(rect.rotation), np.sin(rect.rotation)
    a, b, half = rect.width, rect.height, F32(0.5)
    to_image = np.array(
        [
            [a * c / w, -b * s / w, (-half * a * c + half * b * s + rect.cx) / w],
            [a * s / h, b * c / h, (-half * b * c - half * a * s + rect.cy) / h],
            [0, 0, 1],
        ],
        np.float64,
    )
    back = np.linalg.inv(to_image).astype(F32)
    back = np.diag([F32(mask_size)] * 2 + [F32(1)]) @ back @ np.diag([1 / w, 1 / h, F32(1)])
    return back[:2].astype(F32)


def landmarks_in_roi(image: np.ndarray, roi: RotatedRect) -> PoseResult | None:
    """BlazePose FULL landmarks and person mask for the person in `roi`, or None."""
    h, w = image.shape[:2]
    padded, padding = _pad_roi(roi, (LANDMARK_SIZE, LANDMARK_SIZE))
    size = (LANDMARK_SIZE, LANDMARK_SIZE)
    tensor = _image_to_tensor(image, padded, size, (0.0, 1.0), replicate=True)
    by_size = {t.size: t for t in _run("pose_landmark_full", tensor)}
    if float(by_size[1].ravel()[0]) <= MIN_PRESENCE:
        return None
    raw = by_size[39 * 5].reshape(39, 5)
    heatmap, mask = by_size[64 * 64 * 39], by_size[LANDMARK_SIZE * LANDMARK_SIZE]
    xy = _refine_on_heatmap(raw[:, :2] / F32(LANDMARK_SIZE), heatmap)[:NUM_POSE_LANDMARKS]
    xy = _unletterbox(xy, padding).astype(np.float64) - 0.5
    c, s = math.cos(roi.rotation), math.sin(roi.rotation)
    px = (c * xy[:, 0] - s * xy[:, 1]) * float(roi.width) + float(roi.cx)
    py = (s * xy[:, 0] + c * xy[:, 1]) * float(roi.height) + float(roi.cy)
    visibility = _sigmoid(raw[:NUM_POSE_LANDMARKS, 3]).astype(np.float64)
    prob = _sigmoid(mask.reshape(LANDMARK_SIZE, LANDMARK_SIZE))
    warped = warp_affine_f32(prob, _mask_to_image(padded, (w, h), LANDMARK_SIZE), (w, h))
    return PoseResult(np.stack([px, py, visibility], axis=1), warped)


def estimate_pose(image: np.ndarray) -> PoseResult | None:
    """Detector, region and landmarks for the most confident person of an RGB uint8 image."""
    found = detect_pose(image)
    if found is None:
        return None
    h, w = image.shape[:2]
    return landmarks_in_roi(image, pose_roi(found[0], (w, h)))


class BlazePose:
    """The `PoseModels` of the default detector: selfie segmentation and BlazePose FULL."""

    def segment(self, image: np.ndarray) -> np.ndarray:
        return segment_people(image)

    def pose(self, image: np.ndarray) -> PoseResult | None:
        return estimate_pose(image)
