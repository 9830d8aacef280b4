"""Front and back colour images on one image grid (the photo's pixels around the person).

Both sides of the reconstructed mesh are height fields over the photo's image plane: a front
point and the back point behind it share one image position. So both sides' textures live as
two images on the same grid (the working frame, at the photo's resolution capped at
`MAX_GRID_SIDE`), and the atlas is baked by sampling them.

* Front: the photo. Pixels the photo does not see well — the grazing band at
  the silhouette (surface normal more than ~81° from the view ray) and mesh pixels outside
  the person mask, whose colours are the background's — are filled by FSR from the well-seen
  person pixels (`fill.fill_region`).
* Hidden parts: when the surface has several part meshes (an arm rebuilt in front of the
  body by the occlusion stage), the body's front continues behind the arm where the photo
  shows the arm. Those pixels get a third image, filled by FSR from the hidden part's own
  well-seen pixels around them; the bake reads it for every texel of a part lying behind
  another part (front and back), so the arm's colours never appear on the body.
* Back, ``mirror`` (paper's default): the front colour at the same image position (the back
  seen through the person), except the head, and except where the front shows an arm in
  front of another part (hands over the chest): there the back part is filled from its own
  front pixels nearby, so no hand is mirrored onto the back. Head, both modes:
  the back of the head is filled from the head's *hair band* only: the head pixels of the
  front within a band along the person's silhouette (12 % of the head's width) in the upper
  40 % of the head (above the eyes), less any of its pixels coloured like the middle of the
  face (`hair_band`). The face lies inside what that band encloses and is never a source, so
  the back of the head shows hair (or, for a bald head or a hat, what is at its outline),
  never a mirrored face. The region filled so is every back pixel labelled head *or* lying
  behind a front head pixel (the back of the neck behind the chin would otherwise mirror the
  jaw). That fill is smoothed (`HEAD_BACK_BLUR`): it grows in from every side of the band and
  would leave lines where the fronts meet.
* Back, ``inpaint``: every body part is synthesised from the same part's front outline band
  (a quarter of the part's half-width along the silhouette), so prints, buttons and the face
  in the middle of the front do not repeat on the back.
* Seam: front and back meet at the silhouette. The back image is Poisson-blended (gradient
  domain, a sparse solve) into the front image with the silhouette ring as the boundary: the
  back keeps its gradients and takes the front's colours on the seam, the correction fading
  harmonically over a band inside the silhouette.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage as ndi

from exporter.body.parts import PART_NAMES
from exporter.character import PhotoCamera
from exporter.maps.raster import Raster, facing_camera, rasterize
from exporter.surface.working import WorkingFrame, to_working
from exporter.texture.background import grown
from exporter.texture.fill import fill_region

#: Largest grid side (pixels); the grid never samples finer than the photo.
MAX_GRID_SIDE = 1024
#: Front pixels whose surface normal is more than acos(GRAZING_COS) (81°) from the ray are
#: refilled: the photo squeezes them to a sliver (and mixes in the background at the edge).
GRAZING_COS = 0.15
HEAD = PART_NAMES.index("head") if "head" in PART_NAMES else 1
ARMS = (PART_NAMES.index("arm_l"), PART_NAMES.index("arm_r"))
BACK_MODES = ("mirror", "inpaint")
#: Width (grid pixels) of the band inside the silhouette the seam blend spreads over.
BLEND_BAND = 24
#: The grazing band (and the hidden parts) are filled at most at this resolution. The band is
#: one to three pixels wide: filled any coarser, it is resampled below a pixel and its colours
#: bleed in from the interior, which costs a small person's edge most (tools/BENCHMARKS.md).
FILL_SIDE = 512
#: The back's synthesised regions (back of the head, inpaint mode's parts) are filled at most
#: at this resolution, `BACK_RING` pixels per FSR round: they are deep, smooth regions.
BACK_SIDE = 128
BACK_RING = 8
#: The back of the head's fill is then smoothed by a Gaussian of this fraction of the head's
#: width: the fill grows inwards from every side of the hair band, and where two fronts meet
#: (down the middle of the back of the head, across it from the temples) it left hard lines.
#: Twice as wide also smooths away a patterned hat's stripes (the skier's).
HEAD_BACK_BLUR = 0.04
#: Pixels beyond the silhouette that bilinear atlas samples can reach (filled too).
SAMPLE_RING = 2
#: A hidden part region is filled from the part's visible pixels within this many grid pixels.
HIDDEN_SOURCE_PX = 48
#: Back regions behind another part smaller than this (grid pixels) keep the mirrored colour.
MIN_BEHIND_PX = 50
#: Sources for those regions stay this many grid pixels inside their part's label.
LABEL_MARGIN_PX = 4


@dataclass(frozen=True)
class SideImages:
    """Front and back colour images on the grid, and what was synthesised."""

    camera: PhotoCamera  # the grid image's camera
    scale: float  # grid pixels per working pixel
    photo: np.ndarray  # (h, w, 3) uint8 the photo resampled onto the grid
    front: np.ndarray  # (h, w, 3) uint8 front colours (grazing band refilled)
    back_raw: np.ndarray  # (h, w, 3) uint8 back colours before seam blending
    back: np.ndarray  # (h, w, 3) uint8 back colours after seam blending (`poisson_blend`)
    covered: np.ndarray  # (h, w) bool pixels the mesh covers
    front_filled: np.ndarray  # (h, w) bool front pixels synthesised
    seam: np.ndarray  # (h, w) bool the silhouette ring (seam boundary)
    timings: dict  # seconds: projection, inpainting, blending
    frame: WorkingFrame | None = None  # grid = photo cropped at (x0, y0), scaled by .scale
    # Part meshes in front of others (an arm over the body): which part is seen at each pixel
    # (-1 none), the part of each face, and the colours of the parts hidden behind (None:
    # the surface is one part, nothing is hidden).
    owner: np.ndarray | None = None  # (h, w) int32
    face_owner: np.ndarray | None = None  # (F,) int32
    hidden: np.ndarray | None = None  # (h, w, 3) uint8

    def photo_kept(self) -> tuple[np.ndarray, np.ndarray]:
        """(front, back) bool grids: where the side shows the photo itself (not synthesised,
        not changed by the seam blend), shrunk by a pixel so bilinear taps stay inside."""
        fk = self.covered & ~self.front_filled
        bk = fk & _same_colour(self.back, self.photo)
        fk = fk & _same_colour(self.front, self.photo)
        k = np.ones((3, 3), np.uint8)
        return (
            cv2.erode(fk.astype(np.uint8), k).astype(bool),
            cv2.erode(bk.astype(np.uint8), k).astype(bool),
        )


def _same_colour(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels of the RGB images `a` and `b` that are equal, channel by channel
    (an `all` over the three-channel axis is several times slower)."""
    equal = a == b
    out = equal[..., 0] & equal[..., 1]
    out &= equal[..., 2]
    return out


def grid_frame(camera: PhotoCamera, work_camera: PhotoCamera) -> WorkingFrame:
    """The grid: the working frame at the photo's resolution (capped at `MAX_GRID_SIDE`)."""
    s = work_camera.focal_px / camera.focal_px  # working pixels per photo pixel
    x0 = camera.principal[0] - work_camera.principal[0] / s
    y0 = camera.principal[1] - work_camera.principal[1] / s
    k = min(1.0 / s, MAX_GRID_SIDE / max(work_camera.width, work_camera.height))
    w = max(1, math.ceil(work_camera.width * k))
    h = max(1, math.ceil(work_camera.height * k))
    return WorkingFrame(x0, y0, s * k, w, h, camera.cropped(x0, y0, s * k, w, h))


def _vertex_normal_cos(points, faces, normals, raster: Raster, camera: PhotoCamera):
    """|cos| between the interpolated vertex normal and the view ray at covered pixels."""
    m = raster.mask
    tri = faces[raster.tri[m]]
    b = raster.bary[m]
    n, p = _corner_sum(normals, tri, b), _corner_sum(points, tri, b)
    ray = p - camera.world_from_camera[:3, 3]
    cos = np.abs(np.einsum("ij,ij->i", n, ray)) / np.maximum(
        np.linalg.norm(n, axis=1) * np.linalg.norm(ray, axis=1), 1e-12
    )
    out = np.zeros(m.shape, np.float32)
    out[m] = cos
    return out


def _corner_sum(values: np.ndarray, tri: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, D) sum over the three corners of `values[tri] * b`, corner by corner (the sum a
    reduction over the corner axis makes, without its (M, 3, D) temporaries)."""
    out = values[tri[:, 0]] * b[:, 0:1]
    out += values[tri[:, 1]] * b[:, 1:2]
    out += values[tri[:, 2]] * b[:, 2:3]
    return out


def _labels(raster: Raster, face_part: np.ndarray) -> np.ndarray:
    out = np.full(raster.tri.shape, -1, np.int16)
    m = raster.mask
    out[m] = face_part[raster.tri[m]]
    return out


def _disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def hair_band(
    front_labels: np.ndarray, inside_dist: np.ndarray, image: np.ndarray | None = None
) -> np.ndarray:
    """The head's outline band in the front image (the source for the back of the head).

    Head pixels within 12 % of the head's width of the person's silhouette, in the upper
    40 % of the head (its height taken as at most 1.3 widths: the label may include the
    neck). With `image`, band pixels coloured like the middle of the face (skin at the
    temples, a forehead under short hair) are dropped, unless that leaves under a quarter of
    the band (a bald head: its back is skin too).
    """
    head = front_labels == HEAD
    if not head.any():
        return head
    rows = np.flatnonzero(head.any(1))
    width = _head_width(front_labels)
    # The head label can run down the neck; a head is at most ~1.3 widths tall.
    top, height = rows[0], min(rows[-1] - rows[0] + 1, 1.3 * width)
    yy = np.arange(head.shape[0])[:, None]
    band = head & (inside_dist <= max(2.0, 0.12 * width)) & (yy <= top + 0.4 * height)
    if image is None or not band.any():
        return band
    mid = head & (inside_dist > 0.2 * width) & (np.abs(yy - (top + 0.55 * height)) < 0.15 * height)
    if mid.sum() < 10:
        return band
    face = np.median(image[mid].astype(np.float64), axis=0)
    dist = np.linalg.norm(image.astype(np.float64) - face, axis=2)
    spread = max(np.percentile(np.linalg.norm(image[mid] - face, axis=1), 75), 12.0)
    hair = band & (dist > 2.5 * spread)
    return hair if hair.sum() >= 0.25 * band.sum() else band


def side_images(
    points: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    face_part: np.ndarray,
    image: np.ndarray,
    mask: np.ndarray,
    camera: PhotoCamera,
    work_camera: PhotoCamera,
    back: str = "mirror",
) -> SideImages:
    """Front and back colour images of the mesh on the grid (see the module docstring)."""
    t0 = time.perf_counter()
    frame = grid_frame(camera, work_camera)
    gcam = frame.camera
    photo = to_working(image, frame)
    pmask = to_working(np.asarray(mask, bool), frame)
    pts = np.asarray(points, np.float64)
    nrm = np.asarray(normals, np.float64)
    fr = rasterize(pts, faces, gcam, closed=True)
    br = rasterize(pts, faces, gcam, farthest=True, closed=True)
    covered = fr.mask | br.mask
    cos = _vertex_normal_cos(pts, faces, nrm, fr, gcam)
    good = fr.mask & pmask & (cos > GRAZING_COS)
    region = cv2.dilate(covered.astype(np.uint8), _disk(SAMPLE_RING)).astype(bool)
    hole = region & ~good
    t1 = time.perf_counter()
    # The back's fills read only well-seen photo pixels (`good`), which the front's fill does
    # not change: both run at once (OpenCV releases the GIL).
    with ThreadPoolExecutor(1) as pool:
        front_job = pool.submit(fill_region, photo, hole, known=good, max_side=FILL_SIDE)
        inside = ndi.distance_transform_edt(covered)
        flab = _labels(fr, face_part)
        back_fills = _back_fills(photo, good, inside, flab, _labels(br, face_part), br.mask, back)
        face_owner = part_meshes(faces, len(pts))
        owner, hidden_fills = None, []
        if face_owner.max() > 0:
            owner, hidden_fills = _hidden_fills(pts, faces, face_owner, gcam, fr, good, photo)
        # The seam blend's system depends on the region only: factorised during the fill.
        seam = covered & ~cv2.erode(covered.astype(np.uint8), _disk(2)).astype(bool)
        system = seam_system(covered & ~seam)
        front = front_job.result()
    back_img = front.copy()
    for target, filled in back_fills:
        back_img[target] = filled[target]
    hidden = None
    if owner is not None:
        hidden = front.copy()
        for target, filled in hidden_fills:
            hidden[target] = filled[target]

    t2 = time.perf_counter()
    # the back Poisson-blended into the front across the silhouette ring
    blended = poisson_blend(back_img, front, covered & ~seam, system=system)
    return SideImages(
        camera=gcam,
        scale=frame.scale / (work_camera.focal_px / camera.focal_px),
        photo=photo,
        front=front,
        back_raw=back_img,
        back=blended,
        covered=covered,
        front_filled=hole,
        seam=seam,
        frame=frame,
        owner=owner,
        face_owner=face_owner if owner is not None else None,
        hidden=hidden,
        timings={
            "projection_s": t1 - t0,
            "inpainting_s": t2 - t1,
            "blending_s": time.perf_counter() - t2,
        },
    )


def part_meshes(faces: np.ndarray, n_points: int) -> np.ndarray:
    """(F,) int32 connected part mesh of each face (0 for a one-piece surface)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n_points, n_points))
    _, comp = connected_components(graph, directed=False)
    _, face_comp = np.unique(comp[f[:, 0]], return_inverse=True)
    return face_comp.astype(np.int32)


def _hidden_fills(
    points: np.ndarray,
    faces: np.ndarray,
    face_owner: np.ndarray,
    camera: PhotoCamera,
    near: Raster,
    good: np.ndarray,
    photo: np.ndarray,
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Which part mesh the front view sees at each pixel, and (target, filled image) for each
    part's front hidden behind another one (the body behind a crossing arm).

    The deepest front-facing surface at each pixel is found by a second raster; where its
    part differs from the nearest one's, that part's front is hidden, and is filled by FSR
    from the same part's well-seen pixels around it (the photo shows the arm there)."""
    far = rasterize(points, faces, camera, farthest=True, draw=facing_camera(points, faces, camera))
    owner = np.full(near.tri.shape, -1, np.int32)
    owner[near.mask] = face_owner[near.tri[near.mask]]
    deep = np.full(near.tri.shape, -1, np.int32)
    deep[far.mask] = face_owner[far.tri[far.mask]]
    hidden = far.mask & near.mask & (deep != owner)
    fills = []
    for part in np.unique(deep[hidden]):
        target = cv2.dilate((hidden & (deep == part)).astype(np.uint8), _disk(SAMPLE_RING)) > 0
        # Sources: the part's own well-seen pixels near the hidden region.
        near_target = grown(target, HIDDEN_SOURCE_PX) > 0
        src = good & (owner == part) & near_target & ~target
        if src.any():
            fills.append((target, fill_region(photo, target, known=src, max_side=FILL_SIDE)))
    return owner, fills


def _back_fills(
    photo: np.ndarray,
    good: np.ndarray,
    inside: np.ndarray,
    flab: np.ndarray,
    blab: np.ndarray,
    back_mask: np.ndarray,
    back: str,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(target, filled image) per synthesised back region: the head (both modes: from its
    hair band) and, for ``inpaint``, every other part from its own front outline band.

    Sources are well-seen photo pixels only, so regions never feed each other."""
    region = cv2.dilate(back_mask.astype(np.uint8), _disk(SAMPLE_RING)).astype(bool)
    near = ndi.distance_transform_edt(blab < 0, return_indices=True)[1]
    blab_ext = blab[near[0], near[1]]  # every pixel: the nearest back label
    parts = [HEAD] if back == "mirror" else sorted(int(p) for p in np.unique(blab[blab >= 0]))
    fills = []
    for p in parts:
        target = region & (blab_ext == p)
        if p == HEAD:  # also behind the front's head (chin, jaw): never mirror the face there
            target |= region & (flab == HEAD)
        if p == HEAD:
            src = hair_band(flab, inside, photo) & good
        else:
            fpart = (flab == p) & good
            half_width = float(inside[fpart].max()) if fpart.any() else 0.0
            src = fpart & (inside <= max(2.0, 0.25 * half_width))
        hole = target & ~src
        if hole.any() and src.any():
            filled = fill_region(photo, hole, known=src, max_side=BACK_SIDE, ring=BACK_RING)
            if p == HEAD:
                filled = _smoothed(filled, hole, HEAD_BACK_BLUR * _head_width(flab))
            fills.append((hole, filled))
    if back == "mirror":
        fills += _behind_fills(photo, good, flab, blab, blab_ext, region)
    return fills


def _head_width(front_labels: np.ndarray) -> int:
    """Width (grid pixels) of the front's head label (0: no head)."""
    cols = np.flatnonzero((front_labels == HEAD).any(0))
    return int(cols[-1] - cols[0] + 1) if len(cols) else 0


def _smoothed(image: np.ndarray, hole: np.ndarray, sigma: float) -> np.ndarray:
    """`image` with its `hole` pixels replaced by the Gaussian (`sigma` pixels) average of the
    hole's pixels (normalised over the hole: its sources and surroundings do not bleed in)."""
    if sigma < 0.5 or not hole.any():
        return image
    # Only the hole's box, widened by the kernel's reach, is read: exact, since every pixel
    # outside the hole weighs zero (and the image's own border is kept where the box meets it).
    reach = int(np.ceil(4 * sigma)) + 2
    rows, cols = np.flatnonzero(hole.any(1)), np.flatnonzero(hole.any(0))
    r0, r1 = max(rows[0] - reach, 0), min(rows[-1] + 1 + reach, hole.shape[0])
    c0, c1 = max(cols[0] - reach, 0), min(cols[-1] + 1 + reach, hole.shape[1])
    box = hole[r0:r1, c0:c1]
    area = box.astype(np.float32)
    num = cv2.GaussianBlur(image[r0:r1, c0:c1].astype(np.float32) * area[..., None], (0, 0), sigma)
    den = cv2.GaussianBlur(area, (0, 0), sigma)
    out = image.copy()
    out[r0:r1, c0:c1][box] = np.clip(np.round(num[box] / np.maximum(den[box, None], 1e-6)), 0, 255)
    return out


def _behind_fills(photo, good, flab, blab, blab_ext, region) -> list[tuple[np.ndarray, np.ndarray]]:
    """Mirror mode: where the front shows an arm and the back behind it is another part
    (hands held over the chest, a forearm across the belly), the back is that part's own
    colours, filled from its well-seen front pixels nearby, not the mirrored hand.

    Only arms: clothes cross the other label borders (a shirt over the hips is "leg" in the
    template's labels), where the mirrored front is the better guess."""
    fills = []
    arm = np.isin(flab, ARMS)
    for p in sorted(int(v) for v in np.unique(blab[blab >= 0])):
        if p == HEAD or p in ARMS:  # the head's back has its own fill
            continue
        target = region & (blab_ext == p) & arm
        # Slivers along part borders are noise of the label maps: only real regions.
        target = cv2.morphologyEx(target.astype(np.uint8), cv2.MORPH_OPEN, _disk(1)) > 0
        if target.sum() < MIN_BEHIND_PX:
            continue
        near = grown(target, HIDDEN_SOURCE_PX) > 0
        # The label map's part borders are a few pixels off the photo's: sources keep away.
        own = cv2.erode((flab == p).astype(np.uint8), _disk(LABEL_MARGIN_PX)) > 0
        src = own & good & near & ~target
        if src.any():
            fills.append((target, fill_region(photo, target, known=src, max_side=FILL_SIDE)))
    return fills


@dataclass(frozen=True)
class SeamSystem:
    """The factorised Poisson system of `poisson_blend` for one `interior`: it depends on the
    region only, so it is built while the images to blend are still being made."""

    interior: np.ndarray  # (h, w) bool
    rr: np.ndarray  # (n,) rows of the unknowns (the band)
    cc: np.ndarray  # (n,) columns
    # Per neighbour direction: (the unknowns whose neighbour is a boundary pixel, its row,
    # its column), whose boundary values go to the right-hand side.
    boundary: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    lu: object | None  # scipy SuperLU of the band's Laplacian (None: no unknowns)


def seam_system(interior: np.ndarray, band_px: int = BLEND_BAND) -> SeamSystem:
    """The Poisson system over the band of `interior` within `band_px` of its boundary."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import splu

    h, w = interior.shape
    depth = ndi.distance_transform_edt(interior)
    unk = interior & (depth <= band_px)
    rr, cc = np.nonzero(unk)
    if not len(rr):
        return SeamSystem(interior, rr, cc, (), None)
    idx = np.full((h, w), -1, np.int64)
    n = len(rr)
    idx[rr, cc] = np.arange(n)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.full(n, 4.0)]
    boundary = []
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        r2 = np.clip(rr + dr, 0, h - 1)
        c2 = np.clip(cc + dc, 0, w - 1)
        j = idx[r2, c2]
        inside = j >= 0
        rows.append(np.flatnonzero(inside))
        cols.append(j[inside])
        vals.append(np.full(int(inside.sum()), -1.0))
        boundary.append((~inside, r2[~inside], c2[~inside]))
    a = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsc()
    return SeamSystem(interior, rr, cc, tuple(boundary), splu(a))


def poisson_blend(
    src: np.ndarray,
    dst: np.ndarray,
    interior: np.ndarray,
    band_px: int = BLEND_BAND,
    system: SeamSystem | None = None,
) -> np.ndarray:
    """`src` inside `interior`, blended in the gradient domain into `dst` on its boundary.

    The Poisson problem with guidance = src's gradients over the band of `interior` within
    `band_px` of its boundary: result = src + c, where c is harmonic (Δc = 0) in the band,
    c = dst - src on the boundary and c = 0 deeper inside (src is kept as it is beyond the
    band). One sparse LU solve (the band is thin), in floating point, so where src already
    equals dst the result is src exactly. Outside `interior` the result is `dst`.
    `system`: `seam_system(interior, band_px)`, when already built.
    """
    system = system or seam_system(interior, band_px)
    out = np.where(interior[..., None], src, dst)
    if system.lu is None:
        return out
    rr, cc = system.rr, system.cc
    diff = dst.astype(np.float64) - src.astype(np.float64)
    fixed = np.where(interior[..., None], 0.0, diff)  # boundary values of c
    rhs = np.zeros((len(rr), 3))
    for at, r2, c2 in system.boundary:
        rhs[at] += fixed[r2, c2]
    c = system.lu.solve(rhs)
    blended = src[rr, cc].astype(np.float64) + c
    out[rr, cc] = np.clip(np.round(blended), 0, 255).astype(np.uint8)
    return out
