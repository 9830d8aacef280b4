"""A vectorised z-buffer triangle rasterizer (triangle id + perspective-correct barycentrics).

Every template map (depth, normal, part label, skin weights, silhouette) derives from the two
images this produces, so attributes are never stored per pixel (DESIGN.md: no H×W×53 images).

Sampling convention (DESIGN.md): pixel ``(row i, column j)`` is sampled at its centre
``(x, y) = (j + 0.5, i + 0.5)``; pixel coordinates have x right, y down, origin at the
top-left pixel's corner. A pixel belongs to a triangle when its centre is inside or on an
edge (closed test with a tiny tolerance, so meshes rasterize without cracks; where two
triangles share a pixel the depth test decides, ties go to one of them deterministically).

How it is fast without a compiled loop: every triangle's pixel bounding box is enumerated as
flat (triangle, pixel) candidate pairs with ``np.repeat``; barycentrics are affine functions
of the pixel centre, so the inside test and depth are a few multiply-adds per candidate; the
z-test is one ``np.minimum.at`` scatter into the depth buffer followed by one scatter of the
winning candidate index. Triangles are processed in chunks so memory stays bounded when
triangles are large.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from exporter.character import PhotoCamera

#: Triangles with a vertex closer to the camera than this (metres) are dropped (no clipping).
NEAR = 1e-4
#: Inside-test tolerance on barycentrics: closes hairline cracks along shared edges.
_EPS = 1e-6
#: Maximum (triangle, pixel) candidate pairs evaluated at once (bounds peak memory ~200 MB).
_CHUNK = 1 << 21


@dataclass(frozen=True)
class Raster:
    """Per-pixel nearest (or farthest) triangle.

    ``tri`` (H, W) int32 triangle index, -1 where no triangle covers the pixel centre;
    ``bary`` (H, W, 3) float32 barycentrics of the pixel centre w.r.t. the triangle's vertices
    ``faces[tri]`` (perspective-correct: they interpolate 3D attributes), 0 where empty;
    ``depth`` (H, W) float32 depth of the surface at the pixel (camera depth along the view
    axis for perspective, the supplied screen z for orthographic), +inf where empty.
    """

    tri: np.ndarray
    bary: np.ndarray
    depth: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool: pixels covered by some triangle."""
        return self.tri >= 0


def facing_camera(points: np.ndarray, faces: np.ndarray, camera: PhotoCamera) -> np.ndarray:
    """(F,) bool: faces whose counter-clockwise (outward) side is turned towards the camera."""
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    eye = camera.world_from_camera[:3, 3]
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), eye - a) > 0


def rasterize(
    points: np.ndarray,
    faces: np.ndarray,
    camera: PhotoCamera,
    *,
    farthest: bool = False,
    closed: bool = False,
    draw: np.ndarray | None = None,
) -> Raster:
    """Rasterize world-space ``points`` (V, 3) / ``faces`` (F, 3) through a pinhole camera.

    The image is ``camera.height × camera.width`` (use ``camera.cropped`` for another size).
    With ``farthest=True`` each pixel keeps the surface farthest from the camera along its
    ray instead of the nearest (the back view of `exporter.maps.render`).

    ``closed=True`` declares the mesh closed with outward (counter-clockwise) faces: a ray
    then enters through a face turned towards the camera and leaves through one turned
    away, so only those faces can be the nearest (farthest) hit and the others are culled
    before rasterizing (about half the work). ``draw`` (F,) bool draws only those faces
    (see `rasterize_screen`).
    """
    return rasterize_box(
        points, faces, camera, farthest=farthest, closed=closed, draw=draw, whole=True
    )[0]


def rasterize_box(
    points: np.ndarray,
    faces: np.ndarray,
    camera: PhotoCamera,
    *,
    farthest: bool = False,
    closed: bool = False,
    draw: np.ndarray | None = None,
    whole: bool = False,
) -> tuple[Raster, tuple[int, int]]:
    """`rasterize` on the box of the image the mesh projects into: (the box's raster, its
    top-left pixel (x0, y0)); `whole=True` rasterizes the whole image (box at (0, 0)).

    The box's raster is the full raster's, bit for bit (which is empty outside it): the
    projected points move by whole pixels, a shift that is exact for non-negative pixel
    coordinates, so every later step computes the same numbers. For the metrics of a big
    photo, whose full-size z-buffer and barycentric images cost seconds and ~0.5 GB.
    """
    points = np.asarray(points, dtype=np.float64)
    if closed:
        towards = facing_camera(points, faces, camera)
        culled = ~towards if farthest else towards
        draw = culled if draw is None else draw & culled
    xy = camera.project(points)
    x0, y0, x1, y1 = 0, 0, camera.width, camera.height
    used = xy[np.unique(np.asarray(faces, np.int64))] if not whole and len(faces) else xy[:0]
    used = used[np.isfinite(used).all(axis=1)]
    if len(used):
        lo, hi = np.floor(used.min(0)), np.floor(used.max(0)) + 1
        x0, y0 = int(np.clip(lo[0], 0, x1)), int(np.clip(lo[1], 0, y1))
        x1, y1 = int(np.clip(hi[0], x0, x1)), int(np.clip(hi[1], y0, y1))
    raster = rasterize_screen(
        xy - (x0, y0),
        camera.depth(points),
        faces,
        x1 - x0,
        y1 - y0,
        perspective=True,
        farthest=farthest,
        draw=draw,
    )
    return raster, (x0, y0)


def rasterize_screen(
    xy: np.ndarray,
    z: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    *,
    perspective: bool = True,
    farthest: bool = False,
    draw: np.ndarray | None = None,
) -> Raster:
    """Rasterize triangles given in screen space: pixel coordinates ``xy`` (V, 2) and depth ``z``.

    ``perspective=True`` treats ``z`` as camera depth: 1/z is interpolated linearly in the
    image and barycentrics are perspective-corrected; triangles with a vertex nearer than
    `NEAR` are dropped. ``perspective=False`` (orthographic) interpolates z linearly.
    ``draw`` (F,) bool: only these faces are drawn (back-face culling); triangle ids in the
    raster still index `faces`.
    """
    xy = np.asarray(xy, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    width, height = int(width), int(height)
    tri_img = np.full(height * width, -1, dtype=np.int32)
    bary_img = np.zeros((height * width, 3), dtype=np.float32)
    zbuf = np.full(height * width, np.inf, dtype=np.float64)
    if len(faces) == 0 or width <= 0 or height <= 0:
        return _finish(tri_img, bary_img, zbuf, width, height, farthest)

    p0, p1, p2 = xy[faces[:, 0]], xy[faces[:, 1]], xy[faces[:, 2]]
    z3 = z[faces]  # (F, 3)
    e1, e2 = p1 - p0, p2 - p0
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # twice the signed area
    ok = np.isfinite(area) & (np.abs(area) > 1e-12) & np.all(np.isfinite(z3), axis=1)
    if draw is not None:
        ok &= np.asarray(draw, dtype=bool)
    if perspective:
        ok &= np.all(z3 > NEAR, axis=1)
    # Pixel column j is a candidate when xmin <= j + 0.5 <= xmax.
    lo = np.minimum(np.minimum(p0, p1), p2)
    hi = np.maximum(np.maximum(p0, p1), p2)
    with np.errstate(invalid="ignore"):
        j0 = np.ceil(lo[:, 0] - 0.5).clip(0, width)
        j1 = np.floor(hi[:, 0] - 0.5).clip(-1, width - 1)
        i0 = np.ceil(lo[:, 1] - 0.5).clip(0, height)
        i1 = np.floor(hi[:, 1] - 0.5).clip(-1, height - 1)
    ok &= (j1 >= j0) & (i1 >= i0)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return _finish(tri_img, bary_img, zbuf, width, height, farthest)
    j0, i0 = j0[idx].astype(np.int64), i0[idx].astype(np.int64)
    bw = j1[idx].astype(np.int64) - j0 + 1
    bh = i1[idx].astype(np.int64) - i0 + 1

    # Barycentrics b1, b2 as affine functions of the pixel centre (x, y):
    #   b1 = ( e2y (x - x0) - e2x (y - y0)) / area,  b2 = (-e1y (x - x0) + e1x (y - y0)) / area
    inv = 1.0 / area[idx]
    a1x, a1y = e2[idx, 1] * inv, -e2[idx, 0] * inv
    a2x, a2y = -e1[idx, 1] * inv, e1[idx, 0] * inv
    # Evaluate relative to the bounding box's first pixel centre (small numbers, float32-safe).
    dx = j0 + 0.5 - p0[idx, 0]
    dy = i0 + 0.5 - p0[idx, 1]
    c1 = a1x * dx + a1y * dy
    c2 = a2x * dx + a2y * dy
    zz = z3[idx]
    if perspective:
        zz = 1.0 / zz  # interpolate 1/z linearly in the image
    # Per-triangle table, gathered per candidate in float32 for speed.
    table = np.stack([a1x, a1y, c1, a2x, a2y, c2, zz[:, 0], zz[:, 1], zz[:, 2]], axis=1).astype(
        np.float32
    )

    counts = bw * bh
    ends = np.cumsum(counts)
    starts = ends - counts
    # Chunk boundaries over triangles so that each chunk has at most ~_CHUNK candidates.
    cuts = [0]
    target = _CHUNK
    while cuts[-1] < len(idx):
        k = int(np.searchsorted(ends, target, side="right"))
        k = max(k, cuts[-1] + 1)
        cuts.append(min(k, len(idx)))
        target = ends[cuts[-1] - 1] + _CHUNK
    sign = -1.0 if farthest else 1.0
    for a, b in itertools.pairwise(cuts):
        n = int(ends[b - 1] - starts[a])
        local_t = np.repeat(np.arange(a, b), counts[a:b])  # index into idx
        k = np.arange(n, dtype=np.int64) - (starts[local_t] - starts[a])
        w = bw[local_t]
        dj = k % w
        di = k // w
        t = table[local_t]
        djf = dj.astype(np.float32)
        dif = di.astype(np.float32)
        b1 = t[:, 0] * djf + t[:, 1] * dif + t[:, 2]
        b2 = t[:, 3] * djf + t[:, 4] * dif + t[:, 5]
        b0 = 1.0 - b1 - b2
        inside = (b0 >= -_EPS) & (b1 >= -_EPS) & (b2 >= -_EPS)
        sel = np.flatnonzero(inside)
        if len(sel) == 0:
            continue
        b0, b1, b2, t = b0[sel], b1[sel], b2[sel], t[sel]
        lt = local_t[sel]
        pix = (i0[lt] + di[sel]) * width + (j0[lt] + dj[sel])
        q0, q1, q2 = b0 * t[:, 6], b1 * t[:, 7], b2 * t[:, 8]
        s = q0 + q1 + q2
        if perspective:
            d = 1.0 / s.astype(np.float64)
            bary = np.stack([q0, q1, q2], axis=1) / s[:, None]
        else:
            d = s.astype(np.float64)
            bary = np.stack([b0, b1, b2], axis=1)
        key = sign * d
        np.minimum.at(zbuf, pix, key)
        win = np.flatnonzero(key <= zbuf[pix])
        # One scatter of the winning candidate per pixel keeps tri and bary consistent.
        best = np.empty(height * width, dtype=np.int64)
        best[pix[win]] = win
        wp = pix[win]
        cw = best[wp]  # duplicates in wp all read the same winner
        tri_img[wp] = idx[lt[cw]]
        bary_img[wp] = np.clip(bary[cw], 0.0, 1.0)
    return _finish(tri_img, bary_img, zbuf, width, height, farthest)


def _finish(tri, bary, zbuf, width, height, farthest) -> Raster:
    """The raster images from the flat buffers: depth and renormalised barycentrics are
    computed on the covered pixels only (the others stay +inf and 0)."""
    hit = np.flatnonzero(tri >= 0)
    depth = np.full(height * width, np.inf, np.float32)
    depth[hit] = -zbuf[hit] if farthest else zbuf[hit]
    b = bary[hit]
    bsum = b.sum(axis=1, keepdims=True)
    bary[hit] = np.where(bsum > 0, b / np.maximum(bsum, 1e-30), 0.0)
    return Raster(
        tri=tri.reshape(height, width),
        bary=bary.reshape(height, width, 3),
        depth=depth.reshape(height, width),
    )


def rasterize_reference(
    xy: np.ndarray,
    z: np.ndarray,
    faces: np.ndarray,
    width: int,
    height: int,
    *,
    perspective: bool = True,
    farthest: bool = False,
) -> Raster:
    """Simple per-triangle loop rasterizer: the baseline for tests and `tools/bench_maps.py`."""
    xy = np.asarray(xy, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    tri = np.full((height, width), -1, dtype=np.int32)
    bary = np.zeros((height, width, 3), dtype=np.float32)
    zb = np.full((height, width), np.inf)
    sign = -1.0 if farthest else 1.0
    for f, (a, b, c) in enumerate(np.asarray(faces)):
        P = xy[[a, b, c]]
        zs = z[[a, b, c]]
        if perspective and np.any(zs <= NEAR):
            continue
        e1, e2 = P[1] - P[0], P[2] - P[0]
        ar = e1[0] * e2[1] - e1[1] * e2[0]
        if abs(ar) <= 1e-12:
            continue
        x0 = max(int(np.ceil(P[:, 0].min() - 0.5)), 0)
        x1 = min(int(np.floor(P[:, 0].max() - 0.5)), width - 1)
        y0 = max(int(np.ceil(P[:, 1].min() - 0.5)), 0)
        y1 = min(int(np.floor(P[:, 1].max() - 0.5)), height - 1)
        if x1 < x0 or y1 < y0:
            continue
        X, Y = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        dX, dY = X - P[0, 0], Y - P[0, 1]
        b1 = (e2[1] * dX - e2[0] * dY) / ar
        b2 = (-e1[1] * dX + e1[0] * dY) / ar
        b0 = 1 - b1 - b2
        B = np.stack([b0, b1, b2], axis=-1)
        if perspective:
            q = B / zs
            d = 1.0 / q.sum(-1)
            B = q * d[..., None]
        else:
            d = B @ zs
        inside = np.all(B >= -_EPS, axis=-1)
        sub = zb[y0 : y1 + 1, x0 : x1 + 1]
        better = inside & (sign * d < sub)
        sub[better] = sign * d[better]
        tri[y0 : y1 + 1, x0 : x1 + 1][better] = f
        bary[y0 : y1 + 1, x0 : x1 + 1][better] = B[better]
    depth = np.where(tri >= 0, sign * zb, np.inf).astype(np.float32)
    return Raster(tri=tri, bary=bary, depth=depth)
