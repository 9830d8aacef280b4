"""Occluded region construction (Photo Wake-Up §4.2): complete the body region B behind arms.

B = head ∪ torso ∪ legs of the final label map. Its outline ∂B is matched to the outline of
the template's own B_SMPL (the template rendered without its arms) with the warp room's DP
boundary matcher; each contiguous run of ∂B inside the occlusion mask O is replaced by the
matched stretch of ∂B_SMPL, carried by the similarity transform that takes the stretch's end
points onto the run's end points. The completed outline is filled; holes of B (an arm lying
wholly inside the body) are filled too, and the result is kept inside the silhouette S.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage as ndi

from exporter.warp import match_parts


def occluded_runs(inside: np.ndarray) -> list[tuple[int, int]]:
    """Maximal cyclic runs of True in `inside` (m,) as (first, last) indices (last may wrap
    below first); one run covering everything is returned as (0, m − 1)."""
    m = len(inside)
    if not inside.any():
        return []
    if inside.all():
        return [(0, m - 1)]
    start = int(np.flatnonzero(~inside)[0])  # begin scanning after an unoccluded sample
    runs, first = [], None
    for k in range(1, m + 1):
        i = (start + k) % m
        if inside[i] and first is None:
            first = i
        if not inside[i] and first is not None:
            runs.append((first, (i - 1) % m))
            first = None
    return runs


def similarity_onto(src: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`src` (k, 2) moved by the similarity taking src[0] → a and src[-1] → b."""
    z = src[:, 0] + 1j * src[:, 1]
    za, zb = complex(*a), complex(*b)
    d = z[-1] - z[0]
    s = (zb - za) / d if abs(d) > 1e-9 else 1.0
    out = s * (z - z[0]) + za
    return np.stack([out.real, out.imag], 1)


def complete_outline(
    polygon: np.ndarray,
    template_polygon: np.ndarray,
    phi: np.ndarray,
    occluded: np.ndarray,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """∂B with every occluded run replaced by its transformed ∂B_SMPL stretch.

    Returns the new closed polygon and the replacement curves (for pictures and tests).
    """
    m, n = len(polygon), len(template_polygon)
    runs = occluded_runs(occluded)
    if not runs or (len(runs) == 1 and runs[0] == (0, m - 1)):
        return polygon, []
    pieces: dict[int, np.ndarray] = {}
    skip = np.zeros(m, bool)
    curves = []
    for first, last in runs:
        i0, i1 = (first - 1) % m, (last + 1) % m  # unoccluded anchors
        j0, j1 = int(phi[i0]), int(phi[i1])
        steps = (j1 - j0) % n
        stretch = template_polygon[(j0 + np.arange(steps + 1)) % n]
        if steps < 1:
            continue  # both ends on one template point: nothing to carry over
        curve = similarity_onto(stretch, polygon[i0], polygon[i1])
        idx = (first + np.arange((last - first) % m + 1)) % m
        skip[idx] = True
        pieces[i0] = curve[1:-1]
        curves.append(curve)
    out = []
    for i in range(m):
        if not skip[i]:
            out.append(polygon[i : i + 1])
            if i in pieces:
                out.append(pieces[i])
    return np.concatenate(out), curves


def fill_polygon(polygon: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool pixels whose centres the closed polygon (pixel-centre coordinates) covers."""
    img = np.zeros(shape, np.uint8)
    shift = 4
    pts = np.round((polygon - 0.5) * (1 << shift)).astype(np.int32)
    cv2.fillPoly(img, [pts.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=shift)
    return img.astype(bool)


def components(mask: np.ndarray, min_fraction: float = 0.05) -> list[np.ndarray]:
    """8-connected components of `mask` holding at least `min_fraction` of its pixels,
    largest first."""
    lab, n = ndi.label(mask, structure=np.ones((3, 3)))
    if n == 0:
        return []
    sizes = np.bincount(lab.ravel())[1:]
    keep = np.argsort(-sizes, kind="stable")
    total = sizes.sum()
    return [lab == k + 1 for k in keep if sizes[k] >= min_fraction * total]


def complete_region(
    region: np.ndarray,
    occlusion: np.ndarray,
    template_region: np.ndarray,
    silhouette: np.ndarray,
    reach_fraction: float = 0.02,
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """The completed B: (mask, new outline polygons, replacement curves).

    `region` is B, `occlusion` O, `template_region` B_SMPL, `silhouette` S (the completion
    stays inside it, and within `reach_fraction` of the person's height of B_SMPL ∪ B).
    An arm lying right across the body can cut B in two (the paper
    assumes it does not); then every sizeable piece is completed against the whole
    template outline on its own (each recovers the body behind the arm) and the pieces are
    united.
    """
    region = np.asarray(region, bool)
    silhouette = np.asarray(silhouette, bool)
    pieces = components(region)
    if not pieces or not template_region.any():
        raise ValueError("empty body region: nothing to complete")
    h, w = region.shape
    # The hidden body lies where the template's body lies (within the fit's error): the
    # completion never reaches farther than `reach` px from B_SMPL or from the visible B.
    rows = np.flatnonzero(silhouette.any(axis=1))
    reach = max(2, round(reach_fraction * (rows[-1] - rows[0] + 1)))
    near = ndi.distance_transform_edt(~(template_region | region)) <= reach
    done = np.zeros_like(region)
    outlines, curves = [], []
    for b in pieces:
        poly, tpoly, phi, _ = match_parts(b, template_region)
        cols = np.clip(np.floor(poly[:, 0]).astype(np.int64), 0, w - 1)
        rows = np.clip(np.floor(poly[:, 1]).astype(np.int64), 0, h - 1)
        occluded = np.asarray(occlusion, bool)[rows, cols]
        outline, new = complete_outline(poly, tpoly, phi, occluded)
        outlines.append(outline)
        curves += new
        if new:
            done |= fill_polygon(outline, region.shape) & silhouette & near
        done |= b
    done = ndi.binary_fill_holes(done | region) & silhouette & near
    return done | region, outlines, curves
