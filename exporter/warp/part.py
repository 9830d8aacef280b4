"""Warp one part of the template view onto the person's silhouette (Photo Wake-Up §4.1).

A part is a mask S in the photo plus the template label set it corresponds to (``None`` =
the whole body). For it: ordered boundaries of S and of the template's part silhouette
S_SMPL, resampled at one common spacing; the DP correspondence φ (κ = 32 template boundary
pixels); the mean-value-coordinate inverse warp f(x) = Σ λ_i(x) q_φ[i] for every pixel of S;
the template surface at f(x) (triangle + barycentrics), from which the warped normals
N(x) = N_SMPL(f(x)), depth Z_SMPL(f(x)) (the surface stage takes it on ∂S) and skin weights
W(x) = W_SMPL(f(x)) follow; and the holes where f(x) leaves S_SMPL, filled smoothly
(harmonic fill) for normals, depth and skin weights.

For the back (``view.side == "back"``) the same mask S is used: the back view already lies on
the front's pixel grid (see `exporter.maps.views`), which is the paper's "render from behind,
mirror the mask" without the two mirrorings. Front and back of a part therefore share the
boundary matching and f; `warp_part` can reuse them with ``reuse=front_warp``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from exporter.character import Skin
from exporter.errors import OperatingRangeError
from exporter.maps.views import View, depth_at, locate, normals_at, part_mask, skin_at
from exporter.warp.contour import boundary_pixels, outer_boundary, perimeter, resample
from exporter.warp.holes import harmonic_fill, harmonic_values
from exporter.warp.matching import KAPPA, match_boundaries
from exporter.warp.mvc import mvc_warp_mask

#: Default cap on boundary samples per polygon (DP and MVC cost grow with it).
MAX_POINTS = 400


@dataclass(frozen=True)
class PartWarp:
    """The warp of one template part onto one person part, for one side.

    Per-pixel arrays are (H, W) over the photo's working grid; outside ``mask`` they hold
    NaN (float maps), 0 (normals), -1 (tri).
    """

    side: str  # "front" or "back"
    labels: tuple[int, ...] | None  # template part labels, None = whole body
    mask: np.ndarray  # (H, W) bool, the person part S
    template_mask: np.ndarray  # (H, W) bool, the template part silhouette S_SMPL
    boundary: np.ndarray  # (H, W) bool, ∂S: pixels of S with a 4-neighbour outside S
    f: np.ndarray  # (H, W, 2) float32 template image point (x, y) of each pixel of S
    polygon: np.ndarray  # (m, 2) resampled ∂S, pixel coordinates
    template_polygon: np.ndarray  # (n, 2) resampled ∂S_SMPL, same orientation
    phi: np.ndarray  # (m,) int64, polygon[i] ↔ template_polygon[phi[i]]
    kappa_samples: int  # κ expressed in boundary samples for this spacing
    tri: np.ndarray  # (H, W) int32 template triangle at f(x); -1 in holes / outside S
    bary: np.ndarray  # (H, W, 3) float32 perspective-correct barycentrics at f(x)
    normals: np.ndarray  # (H, W, 3) float32 N(x), front-camera frame, unit, holes filled
    depth: np.ndarray  # (H, W) float32 Z_SMPL(f(x)) (camera depth), holes filled
    holes: np.ndarray  # (H, W) bool, pixels of S with f(x) outside S_SMPL (then filled)

    @property
    def correspondences(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_i, q_φ[i]) pairs: (m, 2) person boundary points and their template points."""
        return self.polygon, self.template_polygon[self.phi]

    @property
    def boundary_depth(self) -> np.ndarray:
        """(H, W) float32 Z_∂S: warped template depth on ∂S, NaN elsewhere."""
        return np.where(self.boundary, self.depth, np.nan).astype(np.float32)


def warp_part(
    view: View,
    person_mask: np.ndarray,
    template_labels=None,
    *,
    vertex_labels: np.ndarray | None = None,
    kappa: float = KAPPA,
    max_points: int = MAX_POINTS,
    theta: float = 0.1,
    reuse: PartWarp | None = None,
    offset: np.ndarray | None = None,
) -> PartWarp:
    """Warp the template `view` (front or back) onto `person_mask` for one part.

    ``template_labels`` selects the template part (labels of ``vertex_labels``, e.g.
    ``Template.part_labels``) as the *visible* pixels of those labels in `view`; ``None``
    uses the whole silhouette of `view`. For a part that other parts hide, render a view of
    that part alone instead (``render(points, faces_of_parts(faces, labels_v, labels), ...)``)
    and pass ``template_labels=None``. ``kappa`` is the
    paper's maximum step in template boundary *pixels*; with boundary samples ``h`` pixels
    apart it becomes ``max(1, round(kappa / h))`` samples. ``theta`` is the MVC fast path's
    far-field accuracy (0 = exact everywhere, see `mvc_warp_mask`). ``reuse``: a warp of the
    same part and mask for the other side, whose boundary matching and f are reused (they
    are identical by construction). ``offset`` (H, W, 2) is added to f before the template is
    sampled (the face alignment of `exporter.warp.fiducials`).
    Raises ValueError for empty, mismatched or many-piece masks, OperatingRangeError when
    the person's silhouette and the template do not overlap at all.
    """
    mask = np.asarray(person_mask, dtype=bool)
    if mask.shape != view.shape:
        raise ValueError(f"person mask {mask.shape} and template view {view.shape} differ")
    labels = (
        None if template_labels is None else tuple(int(v) for v in np.atleast_1d(template_labels))
    )
    if labels is None:
        tmask = view.mask
    else:
        if vertex_labels is None:
            raise ValueError("template_labels needs vertex_labels (per-vertex part labels)")
        tmask = part_mask(view, vertex_labels, labels)
    if not mask.any() or not tmask.any():
        raise ValueError("empty person part or template part: nothing to warp")
    _check_one_piece(mask)

    if reuse is not None and np.array_equal(reuse.mask, mask) and reuse.labels == labels:
        poly, tpoly, phi, ks, f = (
            reuse.polygon,
            reuse.template_polygon,
            reuse.phi,
            reuse.kappa_samples,
            reuse.f,
        )
    else:
        poly, tpoly, phi, ks = match_parts(mask, tmask, kappa=kappa, max_points=max_points)
        f = mvc_warp_mask(mask, poly, tpoly[phi], theta=theta)

    if offset is not None:
        f = (f + offset).astype(np.float32)
    rows, cols = np.nonzero(mask)
    fx = f[rows, cols].astype(np.float64)
    tri_q, bary_q = locate(view, fx)
    # A hole is where f(x) lands on a pixel outside the template part.
    hole_q = tri_q < 0
    if labels is not None:
        inside = ~hole_q
        fr = np.clip(np.floor(fx[inside, 1]).astype(np.int64), 0, view.shape[0] - 1)
        fc = np.clip(np.floor(fx[inside, 0]).astype(np.int64), 0, view.shape[1] - 1)
        hole_q[np.flatnonzero(inside)[~tmask[fr, fc]]] = True
    tri_q[hole_q] = -1
    bary_q[hole_q] = 0.0

    h, w = view.shape
    tri = np.full((h, w), -1, dtype=np.int32)
    bary = np.zeros((h, w, 3), dtype=np.float32)
    holes = np.zeros((h, w), dtype=bool)
    tri[rows, cols] = tri_q
    bary[rows, cols] = bary_q
    holes[rows, cols] = hole_q
    known = mask & ~holes
    if not known.any():
        raise OperatingRangeError(
            "the person's silhouette does not overlap the fitted template at all; check the "
            "keypoints and the mask",
            see=("annotations", "mask"),
        )

    normals = np.zeros((h, w, 3), dtype=np.float64)
    normals[rows, cols] = normals_at(view, tri_q, bary_q)
    depth = np.full((h, w), np.nan)
    depth[rows, cols] = depth_at(view, tri_q, bary_q)
    if holes.any():  # one harmonic solve for the four channels (normal xyz, depth)
        both = np.concatenate([normals, np.nan_to_num(depth)[..., None]], axis=-1)
        both = harmonic_fill(both, known, mask)
        normals, depth = both[..., :3], both[..., 3]
        nrm = np.linalg.norm(normals, axis=-1, keepdims=True)
        normals = np.where(nrm > 1e-12, normals / np.maximum(nrm, 1e-12), 0.0)
    depth = np.where(mask, depth, np.nan)

    return PartWarp(
        side=view.side,
        labels=labels,
        mask=mask,
        template_mask=tmask,
        boundary=boundary_pixels(mask),
        f=f,
        polygon=poly,
        template_polygon=tpoly,
        phi=phi,
        kappa_samples=ks,
        tri=tri,
        bary=bary,
        normals=normals.astype(np.float32),
        depth=depth.astype(np.float32),
        holes=holes,
    )


def match_parts(
    mask: np.ndarray,
    template_mask: np.ndarray,
    *,
    kappa: float = KAPPA,
    max_points: int = MAX_POINTS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Boundaries of S and S_SMPL resampled at one spacing, and the DP matching φ.

    The spacing is the smallest ≥ 1 pixel that keeps both polygons within `max_points`.
    Returns ``(polygon, template_polygon, phi, kappa_samples)``.
    """
    raw = outer_boundary(mask)
    traw = outer_boundary(template_mask)
    lp, lt = perimeter(raw), perimeter(traw)
    spacing = max(1.0, max(lp, lt) / max_points)
    m = max(8, round(lp / spacing))
    n = max(8, round(lt / spacing))
    poly = resample(raw, m)
    tpoly = resample(traw, n)
    ks = max(1, round(kappa / (lt / n)))
    ks = max(ks, -(-n // m))  # the outline must be able to go around the template once
    phi, _ = match_boundaries(poly, tpoly, ks)
    return poly, tpoly, phi, ks


def warp_skin(
    warp: PartWarp,
    view: View,
    skin: Skin,
    rows: np.ndarray,
    cols: np.ndarray,
    max_influences: int = 4,
) -> Skin:
    """Skin weights W(x) = W_SMPL(f(x)) at pixels (rows, cols) of the part, top-K normalised.

    Outside holes they come from the template triangle at f(x). In holes the dense weights
    of the joints present around the hole are filled harmonically (only over the hole pixels
    and their ring, never as an H×W×J image), then cut to the top `max_influences`.
    """
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    out = skin_at(view, skin, warp.tri[rows, cols], warp.bary[rows, cols], max_influences)
    in_hole = warp.holes[rows, cols]
    if not in_hole.any():
        return out
    # Local box around the holes, with a margin so every hole touches known pixels.
    hr, hc = np.nonzero(warp.holes)
    r0, r1 = max(hr.min() - 2, 0), min(hr.max() + 3, warp.mask.shape[0])
    c0, c1 = max(hc.min() - 2, 0), min(hc.max() + 3, warp.mask.shape[1])
    region = warp.mask[r0:r1, c0:c1]
    holes = warp.holes[r0:r1, c0:c1]
    ring = region & ~holes & _dilate(holes)
    rr, rc = np.nonzero(ring)
    ring_skin = skin_at(
        view, skin, warp.tri[r0:r1, c0:c1][rr, rc], warp.bary[r0:r1, c0:c1][rr, rc], 8
    )
    joints = np.unique(ring_skin.indices[ring_skin.weights > 0])
    column = np.full(int(skin.indices.max()) + 1, -1, dtype=np.int64)
    column[joints] = np.arange(len(joints))
    dense_ring = np.zeros((len(rr), len(joints)))
    cidx = column[ring_skin.indices]  # (R, 8)
    ok = (cidx >= 0) & (ring_skin.weights > 0)
    ring_rows = np.nonzero(ok)[0]
    np.add.at(dense_ring, (ring_rows, cidx[ok]), ring_skin.weights[ok])
    ring_id = np.full(region.shape, -1, dtype=np.int64)
    ring_id[rr, rc] = np.arange(len(rr))
    ur, uc, sol = harmonic_values(
        ring, ring | holes, lambda r, c: dense_ring[ring_id[r, c]], len(joints)
    )
    hole_id = np.full(region.shape, -1, dtype=np.int64)
    hole_id[ur, uc] = np.arange(len(ur))
    q = np.flatnonzero(in_hole)
    wq = sol[hole_id[rows[q] - r0, cols[q] - c0]]  # (Q, J')
    order = np.argsort(-wq, axis=1, kind="stable")[:, :max_influences]
    top = np.take_along_axis(wq, order, 1)
    top = np.clip(top, 0, None)
    top /= np.maximum(top.sum(1, keepdims=True), 1e-12)
    idx = out.indices.copy()
    wts = out.weights.copy()
    k = min(max_influences, top.shape[1])
    idx[q] = 0
    wts[q] = 0
    idx[q, :k] = joints[order[:, :k]]
    wts[q, :k] = top[:, :k]
    return Skin(idx, wts.astype(np.float32))


def _check_one_piece(mask: np.ndarray, tolerance: float = 0.01) -> None:
    """S must be one region: MVC over its outer boundary only extrapolates into other pieces."""
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    if count <= 2:
        return
    areas = np.sort(stats[1:, cv2.CC_STAT_AREA])[::-1]
    if areas[1:].sum() > tolerance * areas.sum():
        raise ValueError(
            f"the part mask has {count - 1} separate pieces ({areas[1:].sum()} pixels outside "
            "the largest); complete or split the part before warping"
        )


def _dilate(m: np.ndarray) -> np.ndarray:
    pad = np.pad(m, 1)
    return pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:] | m
