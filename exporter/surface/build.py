"""`build_surface`: warped front/back maps -> one closed, smoothed, decimated, skinned mesh.

Steps (paper Sec. 4.1): per side, integrate the warped normals to depth with the warped
template depth fixed on the silhouette rim (`integrate.py`); back-project both depth maps,
two triangles per 2x2 pixel block, glued along the rim (`grid.py`), front and back pushed
apart into a wedge where the integrated front passes behind the back (`_parted`);
Taubin-smooth the stair-cased rim (`smooth.py`); decimate to the triangle budget
(`decimate.py`) and relax the creases it leaves, the silhouette's vertices along their
camera rays (`smooth.relax_creases`); carry skin weights, part labels and sides to the
final vertices (`skin.py`). Work at the working resolution (`working.py`): mesh density
follows the person's size in pixels, not the photo's.

Frames: the *front frame* is the front view's working image. The back view is either
rendered through the same camera (farthest surface, `mirrored=False`) or through a camera
behind the person whose image is the front frame flipped left-right (`mirrored=True`, the
paper's mirrored mask): back pixel (x, y) is front pixel (W - x, y). Each side maps its own
pixels to the world with its own `PhotoCamera`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage as ndi
from scipy.spatial import cKDTree

from exporter.character import Mesh, PhotoCamera, Skin
from exporter.errors import OperatingRangeError, UsageError
from exporter.geometry import face_normals, vertex_normals
from exporter.grid import (
    GridDomain,
    StitchedGrid,
    merge_interior_blocks,
    meshable_cells,
    stitch_grid,
)
from exporter.sampling import sample_bilinear
from exporter.surface.decimate import decimate, edge_use_counts
from exporter.surface.integrate import (
    DepthSolver,
    contour_log_depth_steps,
    contour_normals,
    edge_log_depth_steps,
)
from exporter.surface.skin import SkinLookup, merged_skin
from exporter.surface.smooth import boundary_edges, relax_creases, smooth_pixels, taubin

#: Holes in the silhouette smaller than this (working pixels) are filled as mask noise.
MIN_HOLE_PX = 16
#: Thickness floor where the integrated front passes behind the back (`_parted`), in pixel
#: widths per pixel from the rim: each sheet leaves the rim at 45 degrees to the image
#: plane, so they meet there at a right angle (tools/BENCHMARKS.md).
PART_WEDGE = 2.0
#: Blur (pixels) of that floor, so the parting has no step where the crossing ends.
PART_SIGMA = 1.5


@dataclass(frozen=True)
class SideInput:
    """What the warp hands over for one side (front or back), in that side's working image.

    normals: (H, W, 3) unit normals N(x) in this side's camera frame (OpenGL axes), either
    facing the camera or away from it. template_depth: (H, W) camera depth of the warped
    template Z_template(f(x)); only its values on the silhouette rim are used when
    integrating (Z_dS), NaN elsewhere is fine then. skin: per-pixel skin lookup.
    labels: (H, W) int part label per pixel (optional). camera: this side's camera
    (None: the camera given to `build_surface`). mirrored: this side's image is the front
    image flipped left-right. prior: (H, W) weight in [0, 1] (None: 0) of the template
    depth's log-depth differences against the normals' in the integration (`_prior_steps`;
    the face, `exporter.surface.face_prior`).
    """

    mask: np.ndarray
    normals: np.ndarray
    template_depth: np.ndarray
    skin: SkinLookup
    labels: np.ndarray | None = None
    camera: PhotoCamera | None = None
    mirrored: bool = False
    prior: np.ndarray | None = None


@dataclass(frozen=True)
class SkinnedMesh:
    """The reconstructed, skinned surface in world space (bind pose = the photo's pose)."""

    points: np.ndarray  # (V, 3) float32 world
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    normals: np.ndarray  # (V, 3) float32 unit
    skin: Skin
    part_labels: np.ndarray  # (V,) int16, -1 when no labels were given
    face_side: np.ndarray  # (F,) int8, 0 front, 1 back
    vertex_side: np.ndarray  # (V,) int8, 0 front, 1 back, 2 on the silhouette (shared)
    pixel: np.ndarray  # (V, 2) float32 working-image coordinate in the vertex's side view
    front_depth: np.ndarray  # (H, W) float32 integrated camera depth, front image, NaN outside
    back_depth: np.ndarray  # (H, W) float32 integrated camera depth, back image, NaN outside
    domain: np.ndarray  # (H, W) bool meshed pixels, front frame

    def pixel_cells(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the working-image pixel each vertex lies in, clipped to `shape`."""
        h, w = shape
        px = np.asarray(self.pixel, np.float64)
        cols = np.clip(np.floor(px[:, 0]).astype(np.int64), 0, w - 1)
        rows = np.clip(np.floor(px[:, 1]).astype(np.int64), 0, h - 1)
        return rows, cols

    def mesh(self, uvs: np.ndarray | None = None) -> Mesh:
        """The geometry as an `exporter.character.Mesh` (skin travels separately)."""
        return Mesh(
            points=self.points,
            faces=self.faces,
            normals=self.normals,
            uvs=uvs,
            part_labels=self.part_labels,
        )

    def side_pixels(self, side: int, front_camera: PhotoCamera, back_camera: PhotoCamera):
        """(V, 2) coordinates of every vertex projected into the front (0) or back (1) view."""
        cam = front_camera if side == 0 else back_camera
        return cam.project(self.points.astype(np.float64)).astype(np.float32)


@dataclass(frozen=True)
class RimContour:
    """The rim pixels (front frame) and where the silhouette's edge lies from them."""

    rows: np.ndarray  # (N,) rim pixel rows
    cols: np.ndarray  # (N,) rim pixel columns
    outward: np.ndarray  # (N, 2) unit outward image direction at the pixels
    inside: np.ndarray  # (N,) pixels from the silhouette's edge to the centres, in [0, 1]
    points: np.ndarray  # (N, 3) world: the shared rim vertices, where front and back meet
    edges: np.ndarray  # (E, 2) neighbouring rim pixels along the rim loops (indices)
    distance: np.ndarray  # (H, W) float64 distance of each pixel centre to the nearest rim one
    nearest: np.ndarray  # (H, W) int64 index of that nearest rim pixel in the arrays above


def _rim_transform(dom: GridDomain, rows: np.ndarray, cols: np.ndarray):
    """``(distance, nearest)`` of `RimContour`: one distance transform of the rim, shared by
    every step that looks for the rim pixel nearest a pixel (both sides, both bands, the
    parting)."""
    dist, (ri, ci) = ndi.distance_transform_edt(~dom.rim, return_indices=True)
    rim_at = np.full(dom.rim.shape, -1, np.int64)
    rim_at[rows, cols] = np.arange(len(rows))
    return dist, rim_at[ri, ci]


def _to_front(a: np.ndarray, mirrored: bool) -> np.ndarray:
    return a[:, ::-1] if mirrored else a


def _nearest_fill(values: np.ndarray, valid: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Copy `values` into the `where` pixels lacking `valid` data from the nearest valid one."""
    need = where & ~valid
    if not need.any():
        return values
    if not valid.any():
        raise OperatingRangeError("a warped map has no valid pixel inside the silhouette")
    _, (ri, ci) = ndi.distance_transform_edt(~valid, return_indices=True)
    out = values.copy()
    out[need] = values[ri[need], ci[need]]
    return out


#: The 2x2 interior pre-merge runs when it leaves at least this many times the triangle
#: budget for the quadric decimator (otherwise it would take away detail the budget allows).
PREMERGE_HEADROOM = 3.0


def _premerged(g, dom: GridDomain, points: np.ndarray, faces: np.ndarray, triangles: int):
    """The dense mesh with its interior 2x2 blocks merged (`merge_interior_blocks`) when the
    budget leaves room and the result is closed; else the dense mesh itself. Returns
    ``(points, faces, vertex_map)``."""
    p_m, f_m, v_m = merge_interior_blocks(g, dom, points, faces)
    if len(f_m) >= PREMERGE_HEADROOM * triangles and np.all(edge_use_counts(f_m) == 2):
        return p_m, f_m, v_m
    return points, faces, np.arange(len(points))


def _parted(
    points: np.ndarray, g: StitchedGrid, dom: GridDomain, rim: RimContour, camera: PhotoCamera
) -> np.ndarray:
    """`points` (dense grid vertices) with front and back pushed apart along `camera`'s rays
    where the integrated front passes behind the back.

    Front and back are integrated apart from the same rim; in the silhouette's concave
    corners (beside the neck, at the feet, where an arm part meets the body) the warped
    normals can take the front behind the back a few pixels inside the rim. Met there in one
    sheet, the two left a knife edge along the rim that decimation keeps folded (dihedral
    above 150 degrees). Instead they meet halfway in depth and are parted again by a wedge,
    `PART_WEDGE` pixel widths thick per pixel from the rim, blurred by `PART_SIGMA` pixels so
    the parting fades out beside the crossing: half towards the camera for the front, half
    away for the back. Rim vertices stay where they are, and so does every vertex away from
    a crossing.
    """
    fid, bid = g.front_id[dom.pixels], g.back_id[dom.pixels]
    z_f, z_b = camera.depth(points[fid]), camera.depth(points[bid])
    inner = fid != bid
    cross = inner & (z_f > z_b)
    if not cross.any():
        return points
    rows, cols = np.nonzero(dom.pixels)
    dist = rim.distance[rows, cols]
    mid = 0.5 * (z_f + z_b)
    floor = np.zeros(dom.pixels.shape)
    floor[rows[cross], cols[cross]] = (PART_WEDGE * dist * mid / camera.focal_px)[cross]
    half = 0.5 * ndi.gaussian_filter(floor, PART_SIGMA)[rows, cols]
    eye = camera.world_from_camera[:3, 3]
    out = points.copy()
    for ids, z, sign in ((fid, z_f, -1.0), (bid, z_b, 1.0)):
        target = np.where(cross, mid, z) + sign * half
        out[ids[inner]] = eye + (points[ids[inner]] - eye) * (target / z)[inner, None]
    return out


def _rep_skin(
    front: SideInput,
    back: SideInput,
    rows: np.ndarray,
    cols: np.ndarray,
    bcols: np.ndarray,
    on_back: np.ndarray,
    points: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Skin influences (N, K) of vertices from the side lookups at their pixel centres (back
    vertices in the back image); vertices without weights take the nearest vertex's."""
    centre_f = np.stack([cols + 0.5, rows + 0.5], 1).astype(np.float64)
    centre_b = np.stack([bcols + 0.5, rows + 0.5], 1).astype(np.float64)
    si_f, sw_f = front.skin(centre_f[~on_back])
    si_b, sw_b = back.skin(centre_b[on_back])
    kin = max(si_f.shape[1], si_b.shape[1])
    s_idx = np.zeros((len(rows), kin), np.int64)
    s_w = np.zeros((len(rows), kin), np.float64)
    s_idx[~on_back, : si_f.shape[1]] = si_f
    s_w[~on_back, : sw_f.shape[1]] = sw_f
    s_idx[on_back, : si_b.shape[1]] = si_b
    s_w[on_back, : sw_b.shape[1]] = sw_b
    empty = ~(np.nan_to_num(s_w).sum(1) > 0)
    if empty.all():
        raise OperatingRangeError("the skin lookup gave no weights inside the silhouette")
    if empty.any():  # e.g. unfilled warp holes: take the nearest vertex that has weights
        _, nn = cKDTree(points[~empty]).query(points[empty])
        s_idx[empty] = s_idx[~empty][nn]
        s_w[empty] = s_w[~empty][nn]
    return s_idx, np.nan_to_num(s_w)


def _side_depth(
    side: SideInput,
    camera: PhotoCamera,
    dom: GridDomain,
    solver: DepthSolver | None,
    rim: RimContour,
    rim_depth: np.ndarray | None,
    normal_sigma: float = 0.0,
    contour_band: float = 0.0,
) -> np.ndarray:
    """Camera depth of one side over the domain, in that side's own image.

    The rim pixels are fixed (Dirichlet) at `rim_depth` (N,), this side's warped template
    depth there, or when None at the depth of the contour (`rim.points`) plus the step from
    the silhouette's edge inwards to each pixel centre (`contour_log_depth_steps`, refitted
    along the rim by `_wall_steps`, from normals averaged along the rim, `_along_rim`):
    without the per-pixel scatter of the grazing normals there, which integrated into
    streaks along the sides. `solver`
    is the domain's factorised system (front frame), None for the baseline (the warped
    template depth itself, rim included). A mirrored side's edge steps are flipped into the
    front frame and back. `contour_band` > 0: normals within that many pixels of the rim are
    blended towards the contour's (`_contour_blended`).
    """
    pixels = _to_front(dom.pixels, side.mirrored)
    rows, cols, outward = rim.rows, rim.cols, rim.outward
    if side.mirrored:  # this side's image is the front frame flipped left-right
        cols = pixels.shape[1] - 1 - cols
        outward = outward * [-1.0, 1.0]
    if solver is None:
        zt = np.asarray(side.template_depth, np.float64)
        zgood = np.isfinite(zt) & (zt > 0)
        return np.where(pixels, _nearest_fill(zt, zgood, pixels), np.nan)
    n = _unit_normals(side.normals, pixels, normal_sigma)
    if contour_band > 0:
        n = _contour_blended(n, dom, rim, side.mirrored, camera, contour_band)
    z_rim = np.full(pixels.shape, np.nan)
    if rim_depth is None:
        n = _along_rim(n, dom, rim, side.mirrored, ALONG_RIM_BAND, ALONG_RIM_SIGMA)
        edge = np.stack([cols + 0.5, rows + 0.5], 1) + rim.inside[:, None] * outward
        f, c = camera.focal_px, camera.principal
        q = contour_log_depth_steps(n, pixels, rows, cols, edge, outward, f, c)
        q = _wall_steps(q, rim.inside, rim.edges, WALL_ITERATIONS)
        z_rim[rows, cols] = camera.depth(rim.points) * np.exp(q)
    else:
        z_rim[rows, cols] = rim_depth
    qx, qy = edge_log_depth_steps(n, camera.focal_px, camera.principal, pixels)
    if side.prior is not None:
        qx, qy = _prior_steps(side, pixels, qx, qy)
    if side.mirrored:  # x runs the other way in the front frame
        qx, qy = -qx[:, ::-1], qy[:, ::-1]
    z = solver.solve(qx, qy, _to_front(z_rim, side.mirrored))
    return _to_front(z, side.mirrored)


#: Gaussian sigma (working pixels) of the low pass applied to the template depth's steps
#: minus the normals' in `_prior_steps` (tools/BENCHMARKS.md).
PRIOR_SIGMA = 2.0


def _prior_steps(side: SideInput, pixels: np.ndarray, qx: np.ndarray, qy: np.ndarray):
    """The edge log-depth steps `qx`, `qy` pulled towards the warped template depth's `t` by
    the side's `prior` weight `w` (the mean of an edge's two pixels).

    Least squares over ``(1 - w) (g_j - g_i - q_ij)^2 + w (g_j - g_i - q_ij - L_ij)^2`` is
    least squares over ``(g_j - g_i - (q_ij + w L_ij))^2``: the prior keeps the integration's
    system (and its factorisation) and only moves its right-hand side. ``L`` is ``t - q``
    low-passed (`PRIOR_SIGMA`): the template's shape over a few pixels comes in, the normals
    keep the finer detail (the z-buffered template depth's facets crease the closed eyelids).
    """
    zt = np.asarray(side.template_depth, np.float64)
    zgood = np.isfinite(zt) & (zt > 0)
    logz = np.log(np.where(pixels, _nearest_fill(np.where(zgood, zt, 1.0), zgood, pixels), 1.0))
    w = np.where(pixels, np.asarray(side.prior, np.float64), 0.0)
    out = []
    for axis, q in ((1, qx), (0, qy)):
        n = pixels.shape[axis] - 1
        a, b = (np.s_[:, :n], np.s_[:, 1:]) if axis == 1 else (np.s_[:n, :], np.s_[1:, :])
        valid = pixels[a] & pixels[b]
        low = _masked_blur(np.diff(logz, axis=axis) - q, valid, PRIOR_SIGMA)
        out.append(q + np.where(valid, 0.5 * (w[a] + w[b]) * low, 0.0))
    return out[0], out[1]


def _masked_blur(values: np.ndarray, where: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian normalised convolution of `values` (H, W, ...) over the `where` pixels only
    (nothing bleeds in from outside them)."""
    wgt = where.astype(np.float64)
    spread = wgt if values.ndim == 2 else wgt[..., None]
    num = cv2.GaussianBlur(np.where(spread > 0, values, 0.0) * spread, (0, 0), sigma)
    den = cv2.GaussianBlur(wgt, (0, 0), sigma)
    return num / np.maximum(den if values.ndim == 2 else den[..., None], 1e-12)


#: Rounds of neighbour averaging of the wall's profile along the rim (`_wall_steps`): about
#: a Gaussian of 4 rim pixels (tools/BENCHMARKS.md).
WALL_ITERATIONS = 30


def _wall_steps(q: np.ndarray, inside: np.ndarray, edges: np.ndarray, iterations: int):
    """The log-depth steps `q` (N,) from the contour in to the rim pixels `inside` (N,)
    pixels inside it, refitted as ``q = c sqrt(inside)`` with ``c`` averaged along the rim
    loops (`edges`, `iterations` rounds, least squares over the neighbourhood).

    Near an occluding contour a smooth surface's depth grows with the square root of the
    distance in (a circle's wall: ``sqrt(2 R s)``). The steps from the rim pixels' own
    (warped, nearly grazing) normals scatter by a centimetre from pixel to pixel, and the
    integration carried that scatter inwards as streaks along the sides of head and body.
    The wall's shape ``c`` varies slowly along the rim; each pixel's distance `inside` (the
    staircase) is exact.
    """
    s = np.maximum(inside, 0.0)
    root = np.sqrt(s)
    fit = taubin(np.stack([q * root, s], 1), edges, np.ones(len(q), bool), iterations, 0.5, 0.0)
    return fit[:, 0] / np.maximum(fit[:, 1], 1e-12) * root


#: Normals within this many pixels of the rim are smoothed along it (`_along_rim`), with a
#: Gaussian of `ALONG_RIM_SIGMA` pixels (tools/BENCHMARKS.md).
ALONG_RIM_BAND = 4.0
ALONG_RIM_SIGMA = 1.5


def _nearest_rim(dom: GridDomain, rim: RimContour, band: float, mirrored: bool):
    """The domain's pixels within `band` of a rim pixel centre: ``(rows, cols, distance,
    the nearest rim pixel's outward direction)``, columns and directions in this side's
    image (flipped left-right when `mirrored`)."""
    rr, cc = np.nonzero(dom.pixels & (rim.distance < band))
    outward = rim.outward[rim.nearest[rr, cc]]
    if mirrored:
        cc = dom.pixels.shape[1] - 1 - cc
        outward = outward * [-1.0, 1.0]
    return rr, cc, rim.distance[rr, cc], outward


def _along_rim(
    n: np.ndarray, dom: GridDomain, rim: RimContour, mirrored: bool, band: float, sigma: float
) -> np.ndarray:
    """Normals `n` (this side's image) within `band` px of the rim averaged along it: a
    Gaussian of `sigma` px along the tangent of the nearest rim pixel, over domain pixels.

    Beside the silhouette the warp hands over normals that step from row to row (several
    pixels land on one template pixel of its steep, grazing wall); integrated, each step is
    a streak across the side. Along the rim the surface changes slowly, across it fast, so
    the average runs along it only.
    """
    rr, cc, _, outward = _nearest_rim(dom, rim, band, mirrored)
    inside = _to_front(dom.pixels, mirrored).astype(np.float32)
    weighted = (n * inside[..., None]).astype(np.float32)
    tangent = np.stack([-outward[:, 1], outward[:, 0]], 1)
    xy = np.stack([cc + 0.5, rr + 0.5], 1)
    num = np.zeros((len(rr), 3))
    den = np.zeros(len(rr))
    reach = int(np.ceil(2 * sigma))
    for j in range(-reach, reach + 1):
        g = np.exp(-0.5 * (j / sigma) ** 2)
        num += g * sample_bilinear(weighted, xy + j * tangent)
        den += g * sample_bilinear(inside, xy + j * tangent)
    mean = num / np.maximum(den, 1e-12)[:, None]
    out = n.copy()
    out[rr, cc] = mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
    return out


#: Outward tilt (sine) of a normal beside the rim at and above which `_contour_blended`
#: leaves it alone; flat or inward-tilted ones are blended in full, those between in part.
OUTWARD_TILT = 0.3


def _contour_blended(
    n: np.ndarray,
    dom: GridDomain,
    rim: RimContour,
    mirrored: bool,
    camera: PhotoCamera,
    band: float,
) -> np.ndarray:
    """Normals `n` (this side's image) blended towards the occluding contour's normal within
    `band` pixels of the rim, weight falling linearly from 1 on the rim to 0 at `band` (the
    rim pixels keep theirs: `contour_log_depth_steps` already steps from the contour), and
    only for normals not already tilted outward by `OUTWARD_TILT` (blending those too makes
    the sides grazing, where the texture is filled rather than projected; tools/BENCHMARKS.md).

    The warp can hand the pixels beside the silhouette normals that tilt the wrong way (e.g.
    the inner side of a leg taking the template's outer side): integrated, the front then
    runs behind the back from the rim inwards and the two sheets fold onto each other along
    the silhouette. On the contour itself the true normal is known (perpendicular to the view
    ray, pointing outward), so near the rim the front always turns towards the camera and the
    back away from it, and the two meet in a wedge.
    """
    rr, cc, dist, outward = _nearest_rim(dom, rim, band, mirrored)
    off = dist > 0  # the rim pixels keep their normals
    rr, cc, dist, outward = rr[off], cc[off], dist[off], outward[off]
    xy = np.stack([cc + 0.5, rr + 0.5], 1).astype(np.float64)
    nc = contour_normals(xy, outward, camera.focal_px, camera.principal)
    o3 = np.stack([outward[:, 0], -outward[:, 1], np.zeros(len(outward))], 1)
    tilt = np.einsum("ij,ij->i", n[rr, cc], o3)  # > 0: already turning outward
    gate = np.clip(1.0 - tilt / OUTWARD_TILT, 0.0, 1.0)
    wgt = ((1.0 - dist / band) * gate)[:, None]
    blend = wgt * nc + (1.0 - wgt) * n[rr, cc]
    out = n.copy()
    out[rr, cc] = blend / np.maximum(np.linalg.norm(blend, axis=1, keepdims=True), 1e-12)
    return out


def _unit_normals(normals: np.ndarray, where: np.ndarray, sigma: float = 0.0) -> np.ndarray:
    """Unit normals over `where` (elsewhere they may be 0): missing ones from the nearest
    valid, then smoothed.

    `sigma` > 0 (pixels) applies a Gaussian normalised convolution inside `where` only
    (no bleeding across the silhouette): the warped maps carry pixel-scale steps where
    several pixels land on one template pixel or in filled holes, which integrate into
    row-by-row ridges beside the silhouette.
    """
    n = np.asarray(normals, np.float64)
    if sigma <= 0:  # only the pixels of `where` matter: normalise just those when all valid
        rr, cc = np.nonzero(where)
        nw = n[rr, cc]
        lw = np.sqrt(np.einsum("ij,ij->i", nw, nw))
        if np.all(np.isfinite(lw) & (lw > 0.5)):
            out = np.zeros_like(n)
            out[rr, cc] = nw / lw[:, None]
            return out
    length = np.linalg.norm(n, axis=-1)
    good = np.isfinite(length) & (length > 0.5)
    n = np.where(good[..., None], n / np.where(good, length, 1.0)[..., None], 0.0)
    n = _nearest_fill(n, good, where)
    if sigma > 0:
        sm = _masked_blur(n, where, sigma)
        sm /= np.maximum(np.linalg.norm(sm, axis=-1, keepdims=True), 1e-12)
        n = np.where(where[..., None], sm, n)
    return n


def _template_depth_at(side: SideInput, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The side's warped template depth at pixels (its own image), nearest valid if missing."""
    zt = np.asarray(side.template_depth, np.float64)
    zgood = np.isfinite(zt) & (zt > 0)
    want = np.zeros(zt.shape, bool)
    want[rows, cols] = True
    return _nearest_fill(zt, zgood, want)[rows, cols]


def _rim_depth(
    side: SideInput,
    rim_rows: np.ndarray,
    rim_cols: np.ndarray,
    rim_edges: np.ndarray,
    iterations: int,
) -> np.ndarray:
    """Z_dS (N,) of one side at its rim pixels (its own image), `iterations` of log-depth
    Laplacian smoothing along the rim loops (0: the warped values as they are)."""
    d = _template_depth_at(side, rim_rows, rim_cols)
    logd = taubin(np.log(d)[:, None], rim_edges, np.ones(len(d), bool), iterations, 0.5, 0.0)
    return np.exp(logd[:, 0])


#: Triangle budget of a build (the whole character).
DEFAULT_TRIANGLES = 20_000
#: Smallest budget a mesh is built with (the whole body, or one part of it).
MIN_TRIANGLES = 500


def check_triangles(triangles: int) -> int:
    """`triangles` when it is a budget of at least `MIN_TRIANGLES`; UsageError naming
    ``triangles`` otherwise.

    Examples
    --------
    >>> check_triangles(20_000)
    20000
    """
    if int(triangles) != triangles or triangles < MIN_TRIANGLES:
        raise UsageError(f"must be at least {MIN_TRIANGLES}, got {triangles}", option="triangles")
    return int(triangles)


def build_surface(
    front: SideInput,
    back: SideInput,
    camera: PhotoCamera,
    triangles: int = DEFAULT_TRIANGLES,
    max_influences: int = 4,
    integrate: bool = True,
    rim_iterations: int = 10,
    band_rings: int = 4,
    rim_depth_iterations: int = 0,
    normal_sigma: float = 0.0,
    timings: dict | None = None,
    rim_offset: float = 0.5,
    premerge: bool = True,
    anchor_contour: bool = False,
    contour_band: float = 0.0,
) -> SkinnedMesh:
    """The closed skinned mesh from the warped front and back maps (see module docstring).

    `camera` is the front working camera. `integrate=False` uses the warped template depth
    directly (the paper's flatter baseline, for comparison only). `triangles`: face budget
    after decimation. `rim_iterations` / `band_rings`: image-plane smoothing of the
    stair-cased silhouette. `rim_depth_iterations`: log-depth smoothing of Z_dS along the
    rim; the warp leaves row-to-row noise of about a centimetre there, which integrates into
    streaks along the sides of head and body. With the template depth as the rim's depth it
    also flattens the body (it blurs the real depth steps where limbs meet the torso), so it
    is off by default; with `anchor_contour` it smooths only where front and back meet.
    `normal_sigma` (pixels, Gaussian on N inside the silhouette, off by default) flattens the
    head. `rim_offset` (pixels): how far the shared rim vertices move out from the rim pixel
    centres, onto the mask's edge. `premerge`: contract the interior 2x2 pixel blocks
    before the quadric decimation (`merge_interior_blocks`; the decimator then keeps more
    vertices along the silhouette and leaves more thin triangles, same surface distances and
    silhouette). `anchor_contour`: fix the rim pixels' depth by the contour (the front and
    back Z_dS met halfway at the mask's edge, plus the step inwards to each pixel centre,
    `_side_depth`) instead of each side's warped template depth there. The warp takes a
    rim pixel to a template point at its own, unrelated distance inside the template's
    silhouette, and on the steep wall beside the silhouette the depth changes by centimetres
    within a pixel: the raw Z_dS leaves ledges along the sides of head and body, and front
    and back fold into knife edges. With it the steps from the contour in to the rim pixels
    are refitted along the rim (`_wall_steps`, `_along_rim`). On exact maps it costs
    accuracy, so it is off by default here and on in `exporter.surface.parts.part_mesh`.
    Figures for each option are in tools/BENCHMARKS.md. `contour_band` (pixels, 0: off):
    blend the normals beside the rim towards the contour's (`_contour_blended`), so front
    and back meet in a wedge instead of folding onto each other; off by default here, on in
    the part meshes (`CONTOUR_BAND`).
    `timings`, when given, receives seconds per step (domain,
    integrate, mesh, decimate, attributes).
    """
    clock = _Clock(timings)
    check_triangles(triangles)
    for name, sd in (("front", front), ("back", back)):
        hw = np.shape(sd.mask)
        if np.shape(sd.normals) != (*hw, 3) or np.shape(sd.template_depth) != hw:
            raise ValueError(f"{name}: mask, normals (H, W, 3) and template_depth disagree")
    if np.shape(front.mask) != np.shape(back.mask):
        raise ValueError("front and back maps must have the same size")
    cam_f = front.camera or camera
    cam_b = back.camera or camera
    mask = np.asarray(front.mask, bool) & _to_front(np.asarray(back.mask, bool), back.mirrored)
    if not mask.any():
        raise OperatingRangeError("the front and back silhouettes do not overlap")
    holes = ndi.binary_fill_holes(mask) & ~mask
    lab, n_holes = ndi.label(holes)
    if n_holes:
        small = np.bincount(lab.ravel())[1:] < MIN_HOLE_PX
        mask = mask | np.isin(lab, np.flatnonzero(small) + 1)
    dom = meshable_cells(mask)
    g = stitch_grid(dom)
    clock.lap("domain")
    n = int(dom.pixels.sum())  # ids below n: the front grid, rim included
    grid_front = g.faces[: 2 * int(dom.cells.sum())]
    side = g.vertex_side
    rim_v = side == 2
    rows, cols = g.rows, g.cols
    w = mask.shape[1]
    bcols = (w - 1 - cols) if back.mirrored else cols

    # The silhouette in the image plane: the stair-cased rim smoothed (front grid), and the
    # rim vertices moved out onto the mask's edge (rim pixel centres lie half a pixel inside
    # it; left there the silhouette would shrink by half a pixel all round, ~3 % IoU at 512 px).
    xy = np.stack([cols + 0.5, rows + 0.5], 1).astype(np.float64)
    xy[:n] = smooth_pixels(xy[:n], grid_front, rim_v[:n], rim_iterations, band_rings)
    xy[n:] = xy[g.front_id[rows[n:], cols[n:]]]
    rim_ids = np.flatnonzero(rim_v)
    rr, rc, rbc = rows[rim_ids], cols[rim_ids], bcols[rim_ids]
    outward, inside = edge_frame(dom.pixels, np.stack([rc + 0.5, rr + 0.5], 1))
    edge_xy = xy[rim_ids] + rim_offset * outward
    xy_b = xy.copy()
    if back.mirrored:
        xy_b[:, 0] = w - xy[:, 0]
    # Each side's Z_dS on the rim pixels (optionally smoothed along the rim), integrate.
    rim_index = np.full(len(side), -1, np.int64)
    rim_index[rim_ids] = np.arange(len(rim_ids))
    rim_edges = rim_index[boundary_edges(grid_front)]
    rim_f = _rim_depth(front, rr, rc, rim_edges, rim_depth_iterations)
    rim_b = _rim_depth(back, rr, rbc, rim_edges, rim_depth_iterations)
    # The contour: each side's Z_dS lifted at the mask's edge, the two met halfway.
    edge_b = xy_b[rim_ids] + rim_offset * outward * ([-1.0, 1.0] if back.mirrored else 1.0)
    meet = 0.5 * (cam_f.unproject(edge_xy, rim_f) + cam_b.unproject(edge_b, rim_b))
    rim = RimContour(
        rr, rc, outward, np.clip(inside, 0.0, 1.0), meet, rim_edges, *_rim_transform(dom, rr, rc)
    )
    own_f, own_b = (None, None) if anchor_contour else (rim_f, rim_b)
    solver = DepthSolver(dom.pixels, dom.rim) if integrate else None
    z_front = _side_depth(front, cam_f, dom, solver, rim, own_f, normal_sigma, contour_band)
    z_back = _side_depth(back, cam_b, dom, solver, rim, own_b, normal_sigma, contour_band)
    clock.lap("integrate")

    pf = cam_f.unproject(xy, z_front[rows, cols])
    pb = cam_b.unproject(xy_b, z_back[rows, bcols])
    points = np.where((side == 1)[:, None], pb, pf)
    points[rim_ids] = meet
    points = _parted(points, g, dom, rim, cam_f)

    faces = g.faces
    # Orientation: outward normals give positive volume.
    if _signed_volume(points, faces) < 0:
        faces = faces[:, ::-1]

    # Per dense-vertex attributes.
    is_back = side == 1
    labels = np.full(len(points), -1, np.int16)
    if front.labels is not None:
        labels[~is_back] = np.asarray(front.labels)[rows[~is_back], cols[~is_back]]
    if back.labels is not None:
        labels[is_back] = np.asarray(back.labels)[rows[is_back], bcols[is_back]]

    clock.lap("mesh")
    if premerge:
        p_dec, f_dec, v_dec = _premerged(g, dom, points, faces, triangles)
    else:
        p_dec, f_dec, v_dec = points, faces, np.arange(len(points))
    p_out, f_out, vmap = decimate(p_dec, f_dec, triangles)
    vmap = vmap[v_dec]
    f_out, p_out, vmap = _drop_unused(f_out, p_out, vmap)
    n_out = len(p_out)
    has_rim = np.bincount(vmap, weights=rim_v.astype(float), minlength=n_out) > 0
    p_out = relax_creases(p_out, f_out, cam_f.world_from_camera[:3, 3], on_ray=has_rim)
    clock.lap("decimate")

    # Representative input vertex per output vertex: the nearest one. Labels and skin weights
    # are those of its pixel (skin looked up there only: ~10x fewer lookups than per dense
    # vertex, and the weights are a smooth field sampled where the output vertex sits).
    dist = np.linalg.norm(points - p_out[vmap], axis=1)
    order = np.lexsort((dist, vmap))
    first = np.ones(len(order), bool)
    first[1:] = vmap[order][1:] != vmap[order][:-1]
    rep = np.empty(n_out, np.int64)
    rep[vmap[order][first]] = order[first]
    # an output vertex no input vertex collapsed onto (the decimation can leave one on a
    # thin strip) takes the input vertex nearest to it
    orphan = np.bincount(vmap, minlength=n_out) == 0
    if orphan.any():
        rep[orphan] = cKDTree(points).query(p_out[orphan])[1]
    out_labels = labels[rep]
    skin = _rep_skin(front, back, rows[rep], cols[rep], bcols[rep], is_back[rep], p_out)
    skin = merged_skin(skin[0], skin[1], np.arange(n_out), n_out, max_influences)

    back_frac = np.bincount(vmap, weights=is_back.astype(float), minlength=n_out)
    back_frac /= np.maximum(np.bincount(vmap, minlength=n_out), 1)
    v_side = np.where(has_rim, 2, np.where(back_frac > 0.5, 1, 0)).astype(np.int8)
    score = np.select([v_side == 0, v_side == 1], [-1, 1], 0)[f_out].sum(1)
    fn = face_normals(p_out, f_out)
    view = _face_centers(p_out, f_out) - cam_f.world_from_camera[:3, 3]
    faces_cam = np.einsum("ij,ij->i", fn, view) < 0
    face_side = np.where(score > 0, 1, np.where(score < 0, 0, np.where(faces_cam, 0, 1)))

    pix = cam_f.project(p_out)
    pix_b = cam_b.project(p_out)
    pix[v_side == 1] = pix_b[v_side == 1]

    normals = vertex_normals(p_out, f_out).astype(np.float32)
    clock.lap("attributes")
    return SkinnedMesh(
        points=p_out.astype(np.float32),
        faces=f_out.astype(np.int32),
        normals=normals,
        skin=skin,
        part_labels=out_labels,
        face_side=face_side.astype(np.int8),
        vertex_side=v_side,
        pixel=pix.astype(np.float32),
        front_depth=z_front.astype(np.float32),
        back_depth=z_back.astype(np.float32),
        domain=dom.pixels,
    )


class _Clock:
    """Per-step wall-clock seconds into an optional dict."""

    def __init__(self, out: dict | None) -> None:
        self.out = out
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        if self.out is not None:
            self.out[name] = self.out.get(name, 0.0) + now - self.t
        self.t = now


def edge_frame(mask: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward silhouette normals (N, 2) in image (x, y) at points `xy` (N, 2, corner
    origin) of `mask`, and how far (N,) pixels inside its edge they lie: the half level of
    the blurred mask, to first order (unbiased on a pixel staircase, unlike its corners)."""
    soft = cv2.GaussianBlur(np.asarray(mask, np.float32), (0, 0), 1.0)
    gy, gx = np.gradient(soft)
    value, dx, dy = (sample_bilinear(a, xy).astype(np.float64) for a in (soft, gx, gy))
    length = np.maximum(np.hypot(dx, dy), 1e-9)
    return -np.stack([dx, dy], 1) / length[:, None], (value - 0.5) / length


def _signed_volume(points: np.ndarray, faces: np.ndarray) -> float:
    """Volume of a closed mesh, positive for outward faces (divergence theorem with the
    field (0, 0, z): per face, mean z times the z component of its area vector)."""
    x, y, z = (np.asarray(points[:, k], np.float64) for k in range(3))
    i, j, k = faces[:, 0], faces[:, 1], faces[:, 2]
    xi, yi = x[i], y[i]
    cross_z = (x[j] - xi) * (y[k] - yi) - (y[j] - yi) * (x[k] - xi)
    return float(np.dot(z[i] + z[j] + z[k], cross_z) / 6.0)


def _face_centers(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return points[faces].mean(1)


def _drop_unused(faces: np.ndarray, points: np.ndarray, vmap: np.ndarray):
    """Drop vertices no face uses; their input vertices move to the nearest used vertex."""
    used = np.zeros(len(points), bool)
    used[faces.ravel()] = True
    if used.all():
        return faces, points, vmap
    remap = np.empty(len(points), np.int64)
    remap[used] = np.arange(int(used.sum()))
    _, nn = cKDTree(points[used]).query(points[~used])
    remap[~used] = nn
    return remap[faces].astype(np.int32), points[used], remap[vmap]
