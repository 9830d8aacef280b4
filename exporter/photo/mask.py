"""Person mask refinement and clean-up.

The paper refines Mask R-CNN's mask with a dense CRF; here the detector's soft mask seeds
GrabCut (a colour-GMM graph cut, `cv2.grabCut`): pixels deep inside the mask and on the
confident skeleton are fixed foreground, pixels far outside are fixed background, and the band
between is decided by colour and edges. The result is reduced to one person component, its
small holes are filled and its contour smoothed. Drawings on paper (which person detectors do
not see) are segmented from their strokes instead.
"""

from __future__ import annotations

import cv2
import numpy as np

from exporter.photo import keypoints as kpt

GRABCUT_ITERATIONS = 4
GRABCUT_MAX_SIDE = 640  # GrabCut runs on at most this many pixels along the person crop
SEED_BAND = 0.015  # half-width of the undecided band, as a share of the person's height
SMOOTH_SIGMA = 0.004  # contour smoothing, as a share of the person's height
SMALL_HOLE = 0.003  # holes below this share of the person's area are filled
#: A drawn line along a bone (a stick figure's limb) becomes a tube this wide, as a share of
#: the person's height (a stick limb has no width of its own: about a thin wrist's).
TUBE_WIDTH = 0.03
#: Strokes within this share of the person's height of a bone are its limb's strokes.
BONE_CORRIDOR = 0.04


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def _disk(radius: int) -> np.ndarray:
    r = max(1, int(radius))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _mask_height(mask: np.ndarray) -> float:
    rows = np.flatnonzero(mask.any(axis=1))
    return float(rows[-1] - rows[0] + 1) if len(rows) else 0.0


LIMB_EDGES = tuple(
    (a, b)
    for a, b in kpt.SKELETON_EDGES
    if a.split("_")[-1] in ("shoulder", "elbow", "hip", "knee")
    and b.split("_")[-1] in ("elbow", "wrist", "knee", "ankle")
)


def skeleton_image(
    shape: tuple[int, int],
    keypoints: np.ndarray,
    min_conf: float = 0.5,
    thickness: int = 3,
    edges=LIMB_EDGES,
) -> np.ndarray:
    """(H, W) bool: the limb bones between confident keypoints drawn as thin lines.

    Only arm and leg bones: they run inside their limb, where a line between torso points
    (neck to shoulder) can cut across background.
    """
    canvas = np.zeros(shape, np.uint8)
    for a, b in edges:
        pa, pb = keypoints[kpt.INDEX[a]], keypoints[kpt.INDEX[b]]
        if pa[2] > min_conf and pb[2] > min_conf:
            p0 = (round(float(pa[0])), round(float(pa[1])))
            p1 = (round(float(pb[0])), round(float(pb[1])))
            cv2.line(canvas, p0, p1, 1, thickness)
    return canvas > 0


def grabcut_refine(
    image: np.ndarray,
    probability: np.ndarray,
    keypoints: np.ndarray | None = None,
    labels: np.ndarray | None = None,
) -> np.ndarray:
    """Refine a soft person mask on `image` (RGB uint8) with seeded GrabCut; (H, W) bool.

    `labels` (cv2.GC_* per pixel) replaces the seeds derived from `probability`.
    """
    fg = probability > 0.5
    if not fg.any():
        return fg
    h, w = fg.shape
    height = _mask_height(fg)
    band = max(2, round(SEED_BAND * height))
    near = cv2.dilate(fg.astype(np.uint8), _disk(2 * band)) > 0
    if labels is None:
        sure_fg = cv2.erode(fg.astype(np.uint8), _disk(band)) > 0
        sure_fg |= probability > 0.98
        sure_fg &= cv2.erode(fg.astype(np.uint8), _disk(max(1, band // 3))) > 0
        if keypoints is not None:
            sure_fg |= skeleton_image(fg.shape, keypoints)
        labels = np.full(fg.shape, cv2.GC_PR_BGD, np.uint8)
        labels[fg] = cv2.GC_PR_FGD
        labels[~near] = cv2.GC_BGD
        labels[sure_fg] = cv2.GC_FGD
    else:
        near = labels != cv2.GC_BGD
    # work on the region around the person only (speed), with a margin of fixed background
    x0, y0, x1, y1 = _bbox(near, pad=2 * band, shape=(h, w))
    roi = np.ascontiguousarray(cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_RGB2BGR))
    lab = np.ascontiguousarray(labels[y0:y1, x0:x1])
    if not (lab == cv2.GC_BGD).any() or not (lab == cv2.GC_FGD).any():
        return fg
    factor = min(1.0, GRABCUT_MAX_SIDE / max(roi.shape[:2]))
    if factor < 1.0:  # graph cut cost grows with pixels: cut a smaller copy, upsample softly
        size = (max(1, round(roi.shape[1] * factor)), max(1, round(roi.shape[0] * factor)))
        small = cv2.resize(roi, size, interpolation=cv2.INTER_AREA)
        small_lab = cv2.resize(lab, size, interpolation=cv2.INTER_NEAREST)
    else:
        small, small_lab = roi, lab
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(0)  # GrabCut's GMM initialisation uses k-means: keep it deterministic
    cv2.grabCut(small, small_lab, None, bgd, fgd, GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK)
    cut = ((small_lab == cv2.GC_FGD) | (small_lab == cv2.GC_PR_FGD)).astype(np.float32)
    if factor < 1.0:
        cut = cv2.resize(cut, (roi.shape[1], roi.shape[0]), interpolation=cv2.INTER_LINEAR)
    out = np.zeros_like(fg)
    out[y0:y1, x0:x1] = (cut >= 0.5) | (lab == cv2.GC_FGD)
    out[y0:y1, x0:x1] &= lab != cv2.GC_BGD
    return out


def grabcut_from_skeleton(image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
    """Person mask from keypoints alone (no detector mask): GrabCut seeded by the skeleton.

    The bones are fixed foreground, a wide tube around them probable foreground, the rest of
    the keypoints' box (grown by a fifth of the person's height) probable background and
    everything beyond it fixed background.
    """
    h, w = image.shape[:2]
    height = max(kpt.person_height(keypoints), 20.0)
    edges = tuple((a, b) for a, b in kpt.SKELETON_EDGES if "head_top" not in (a, b))
    bones = skeleton_image((h, w), keypoints, 0.0, max(2, round(0.015 * height)), edges)
    tube = cv2.dilate(bones.astype(np.uint8), _disk(round(0.07 * height))) > 0
    pts = keypoints[keypoints[:, 2] > 0, :2]
    pad = 0.2 * height
    x0, y0 = np.maximum(np.floor(pts.min(axis=0) - pad), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(pts.max(axis=0) + pad), (w, h)).astype(int)
    labels = np.full((h, w), cv2.GC_BGD, np.uint8)
    labels[y0:y1, x0:x1] = cv2.GC_PR_BGD
    labels[tube & (labels == cv2.GC_PR_BGD)] = cv2.GC_PR_FGD
    labels[bones] = cv2.GC_FGD
    prob = np.zeros((h, w), np.float32)
    prob[labels == cv2.GC_PR_FGD] = 0.6
    prob[bones] = 1.0
    return grabcut_refine(image, prob, keypoints, labels=labels)


def _bbox(mask: np.ndarray, pad: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    h, w = shape
    return (
        max(0, xs.min() - pad),
        max(0, ys.min() - pad),
        min(w, xs.max() + 1 + pad),
        min(h, ys.max() + 1 + pad),
    )


def person_component(mask: np.ndarray, keypoints: np.ndarray | None = None) -> np.ndarray:
    """The one connected component that is the person.

    The component holding the most confident keypoints wins; ties (or no keypoints) go to the
    largest component.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return labels == 1 if n == 2 else np.zeros_like(mask, bool)
    votes = np.zeros(n)
    if keypoints is not None:
        h, w = mask.shape
        for x, y, c in keypoints:
            if c > 0.3 and 0 <= x < w and 0 <= y < h:
                votes[labels[int(y), int(x)]] += c
    votes[0] = -1
    areas = stats[:, cv2.CC_STAT_AREA].astype(np.float64)
    areas[0] = -1
    best = int(np.lexsort((areas, votes))[-1])
    return labels == best


def fill_small_holes(
    mask: np.ndarray, probability: np.ndarray | None = None, max_fraction: float = SMALL_HOLE
) -> np.ndarray:
    """Fill the mask's holes that are small or that the detector thought were person.

    Large holes the detector calls background (the gap between a hand on the hip and the
    waist) are real background and are kept.
    """
    inv = (~mask).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n <= 1:
        return mask
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    limit = max_fraction * mask.sum()
    out = mask.copy()
    for i in range(1, n):
        if i in border:
            continue
        hole = labels == i
        small = stats[i, cv2.CC_STAT_AREA] <= limit
        if small or (probability is not None and float(probability[hole].mean()) > 0.5):
            out |= hole
    return out


def smooth_contour(mask: np.ndarray, sigma: float) -> np.ndarray:
    """Soft (H, W) float32 version of `mask` with a Gaussian-smoothed contour."""
    m = mask.astype(np.float32)
    if sigma <= 0.3:
        return m
    return cv2.GaussianBlur(m, (0, 0), sigma)


def clean(
    mask: np.ndarray, keypoints: np.ndarray | None = None, probability: np.ndarray | None = None
) -> np.ndarray:
    """One person component, small holes filled; (H, W) bool."""
    out = person_component(mask, keypoints)
    return fill_small_holes(out, probability)


def upsample(mask: np.ndarray, size: tuple[int, int], smooth: bool = True) -> np.ndarray:
    """A mask at analysis resolution brought to full `size` (w, h) with a smoothed contour."""
    sigma = SMOOTH_SIGMA * _mask_height(mask) if smooth else 0.0
    soft = smooth_contour(mask, sigma)
    if (soft.shape[1], soft.shape[0]) != tuple(size):
        soft = cv2.resize(soft, size, interpolation=cv2.INTER_LINEAR)
    return soft >= 0.5


def looks_like_paper(image: np.ndarray) -> bool:
    """Whether the frame's border is plain paper: bright, unsaturated and nearly flat.

    Decides, when no detector saw the annotated person, between reading the picture as a
    drawing (strokes enclose the figure) and as a photo (GrabCut from the skeleton).
    """
    h, w = image.shape[:2]
    b = max(2, round(0.03 * min(h, w)))
    band = np.zeros((h, w), bool)
    band[:b] = band[-b:] = True
    band[:, :b] = band[:, -b:] = True
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    grad = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    return bool(
        np.median(hsv[..., 1][band]) < 50
        and np.median(hsv[..., 2][band]) > 120
        and (grad[band] > 60).mean() < 0.1
    )


def segment_drawing(image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
    """Mask of a figure drawn on paper: the region its strokes enclose; (H, W) bool.

    Strokes are pixels darker or more saturated than the local paper (adaptive threshold),
    closed so that outlines are continuous; everything the paper around the border cannot
    reach through the strokes is the figure. The skeleton bones are added as strokes so stick
    limbs stay connected; lines along the bones too thin to be outlines of a limb (a stick
    figure's arms and legs) are kept as tubes `TUBE_WIDTH` of the person's height wide.
    """
    h, w = image.shape[:2]
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    sat = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)[..., 1]
    block = max(15, (min(h, w) // 16) | 1)
    dark = (
        cv2.adaptiveThreshold(
            gray, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, 8
        )
        > 0
    )
    paper_sat = float(np.median(sat))
    coloured = sat.astype(np.float32) > paper_sat + 40
    strokes = (dark | coloured).astype(np.uint8)
    strokes = cv2.morphologyEx(strokes, cv2.MORPH_OPEN, _disk(1))  # paper grain
    k = max(2, round(0.008 * max(h, w)))
    strokes = cv2.morphologyEx(strokes, cv2.MORPH_CLOSE, _disk(k))
    strokes = cv2.dilate(strokes, _disk(max(1, k // 2)))
    strokes |= skeleton_image((h, w), keypoints, min_conf=0.0, thickness=max(3, k)).astype(np.uint8)
    # flood the paper from a one-pixel frame around the image
    padded = np.pad(strokes, 1)
    flood = padded.copy()
    ff = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(flood, ff, (0, 0), 2)
    filled = (flood[1:-1, 1:-1] != 2).astype(np.uint8)
    figure = cv2.morphologyEx(filled, cv2.MORPH_OPEN, _disk(k))
    # lines thinner than the opening along a bone are limbs drawn as single strokes (a stick
    # figure): they come back as tubes of a thin limb's width
    height = max(kpt.person_height(keypoints), _mask_height(filled))
    corridor = skeleton_image(
        (h, w),
        keypoints,
        min_conf=0.0,
        thickness=max(3, round(2 * BONE_CORRIDOR * height)),
        edges=kpt.SKELETON_EDGES,
    )
    lines = ((filled > 0) & (figure == 0) & corridor).astype(np.uint8) * 255
    centre = cv2.ximgproc.thinning(lines)  # the pencil line's middle, one pixel wide
    tube = cv2.dilate((centre > 0).astype(np.uint8), _disk(round(TUBE_WIDTH * height / 2)))
    figure |= tube
    # the outline's soft, anti-aliased outer edge belongs to the figure too
    figure = cv2.dilate(figure, _disk(max(1, k // 3))) > 0
    return clean(figure, keypoints)
