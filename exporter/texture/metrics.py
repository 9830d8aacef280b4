"""Quality numbers of a textured mesh: UV overlap and utilisation, texel density, seam
colour difference, and the texture PSNR of the mesh rendered back through the photo camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize_box
from exporter.sampling import sample_bilinear as sample
from exporter.texture.bake import interpolate

_CHUNK = 1 << 22
#: Closed inside test (texels on a shared edge belong to both faces; the baked raster keeps one).
_EPS_CLOSED = 1e-6
#: Strict inside test for coverage and overlap counts (shared edges are not overlaps).
_EPS_STRICT = 1e-6


@dataclass(frozen=True)
class UVTexels:
    """Every (face, texel) pair of a UV layout rasterised at `size` (texel centres, row 0 = top
    = v 1): the one enumeration both the overlap check and the baking raster are read from.

    Pairs are ordered by face. `strict` marks centres strictly inside the face (coverage and
    overlap counts); the others lie on an edge within a hair (closed test, so the baked
    raster has no cracks).
    """

    size: int
    face: np.ndarray  # (N,) int32
    pix: np.ndarray  # (N,) int64 flat texel index row * size + column
    b12: np.ndarray  # (N, 2) float32 barycentrics of vertices 1 and 2 (b0 = 1 - b1 - b2)
    strict: np.ndarray  # (N,) bool
    area2: np.ndarray  # (F,) doubled signed face areas in texel rows (x right, y down)


def uv_texels(uvs: np.ndarray, faces: np.ndarray, size: int) -> UVTexels:
    """All texel centres inside (closed test) each UV triangle at `size` (see `UVTexels`).

    Enumerates, per face and texel row of its box, only the span of columns the edges bound
    (plus one texel either side for rounding), then tests those candidates exactly: about
    half the work of testing every texel of the box.
    """
    faces = np.asarray(faces, np.int64)
    xy = np.stack([uvs[:, 0] * size, (1.0 - uvs[:, 1]) * size], 1).astype(np.float64)
    p0, p1, p2 = (xy[faces[:, k]] for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    lo = np.floor(np.minimum(np.minimum(p0, p1), p2) - 0.5).astype(np.int64)
    hi = np.ceil(np.maximum(np.maximum(p0, p1), p2) - 0.5).astype(np.int64)
    lo, hi = np.clip(lo, 0, size - 1), np.clip(hi, 0, size - 1)
    bw, bh = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    idx = np.flatnonzero(np.abs(area2) > 1e-12)
    inv = np.where(np.abs(area2) > 1e-12, 1.0 / np.where(area2 == 0, 1.0, area2), 0.0)
    # Barycentrics as affine functions of the offset (dj, di) from the box's first texel centre.
    ox, oy = lo[:, 0] + 0.5 - p0[:, 0], lo[:, 1] + 0.5 - p0[:, 1]
    a1x, a1y = e2[:, 1] * inv, -e2[:, 0] * inv
    a2x, a2y = -e1[:, 1] * inv, e1[:, 0] * inv
    table = np.stack([a1x, a1y, a1x * ox + a1y * oy, a2x, a2y, a2x * ox + a2y * oy], 1).astype(
        np.float32
    )
    # Rows: one entry per (face, box row).
    f_row = np.repeat(idx, bh[idx])
    di_row = np.arange(len(f_row)) - np.repeat(np.cumsum(bh[idx]) - bh[idx], bh[idx])
    t64 = table.astype(np.float64)[f_row]
    dif = di_row.astype(np.float64)
    # b_k(dj) = ax * dj + (ay * di + c) >= 0 for k = 1, 2 and b0 = 1 - b1 - b2 >= 0.
    ax = np.stack([t64[:, 0], t64[:, 3], -(t64[:, 0] + t64[:, 3])], 1)
    cst = np.stack(
        [
            t64[:, 1] * dif + t64[:, 2],
            t64[:, 4] * dif + t64[:, 5],
            1.0 - (t64[:, 1] + t64[:, 4]) * dif - (t64[:, 2] + t64[:, 5]),
        ],
        1,
    )
    w_row = bw[f_row].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -cst / ax
    pos, neg = ax > 1e-12, ax < -1e-12
    lo_b = np.where(pos, root, -np.inf).max(1)
    hi_b = np.where(neg, root, np.inf).min(1)
    dead = ((~pos & ~neg) & (cst < -1e-3)).any(1)  # an edge parallel to the row excludes it
    j0 = np.clip(np.floor(lo_b) - 1, 0, w_row - 1)
    j1 = np.clip(np.ceil(hi_b) + 1, -1, w_row - 1)
    j1 = np.where(dead | (j1 < j0), j0 - 1, j1)
    j0, j1 = j0.astype(np.int64), j1.astype(np.int64)
    span = j1 - j0 + 1
    keep = np.flatnonzero(span > 0)
    f_row, di_row, j0, span = f_row[keep], di_row[keep], j0[keep], span[keep]
    # Per row: b_k = ax_k * dj + c_k (float32, as the exact test below evaluates them) and
    # the flat index of the row's first box texel.
    tr = table[f_row]
    dif32 = di_row.astype(np.float32)
    row_ax1, row_c1 = tr[:, 0], tr[:, 1] * dif32 + tr[:, 2]
    row_ax2, row_c2 = tr[:, 3], tr[:, 4] * dif32 + tr[:, 5]
    row_base = (lo[f_row, 1] + di_row) * size + lo[f_row, 0]
    del tr, dif32

    faces_out, pix_out, b_out, strict_out = [], [], [], []
    ends = np.cumsum(span)
    start = 0
    while start < len(span):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + _CHUNK, "right")), start + 1)
        m = span[start:stop]
        # Column offset of each candidate: its index in the chunk minus its row's first
        # candidate, plus the row's first column.
        first = np.cumsum(m) - m - j0[start:stop]
        dj = np.arange(int(m.sum())) - np.repeat(first, m)
        djf = dj.astype(np.float32)
        b1 = np.repeat(row_ax1[start:stop], m) * djf + np.repeat(row_c1[start:stop], m)
        b2 = np.repeat(row_ax2[start:stop], m) * djf + np.repeat(row_c2[start:stop], m)
        b0 = 1 - b1 - b2
        inside = (b0 >= -_EPS_CLOSED) & (b1 >= -_EPS_CLOSED) & (b2 >= -_EPS_CLOSED)
        sel = np.flatnonzero(inside)
        b0, b1, b2 = b0[sel], b1[sel], b2[sel]
        strict_out.append((b1 > _EPS_STRICT) & (b2 > _EPS_STRICT) & (b0 > _EPS_STRICT))
        rows = np.repeat(np.arange(start, stop), m)[sel]
        faces_out.append(f_row[rows].astype(np.int32))
        pix_out.append(row_base[rows] + dj[sel])
        b_out.append(np.stack([b1, b2], 1))
        start = stop

    def cat(parts, dtype, shape=(0,)):
        if len(parts) == 1:  # one chunk (up to 2048² atlases): no copy
            return parts[0]
        return np.concatenate(parts) if parts else np.zeros(shape, dtype)

    return UVTexels(
        size=int(size),
        face=cat(faces_out, np.int32),
        pix=cat(pix_out, np.int64),
        b12=cat(b_out, np.float32, (0, 2)),
        strict=cat(strict_out, bool),
        area2=area2,
    )


def uv_coverage(uvs: np.ndarray, faces: np.ndarray, size: int) -> tuple[int, int, np.ndarray]:
    """(covered texels, texels inside two or more triangles, signed UV areas in texels²).

    A texel belongs to a triangle when its centre is strictly inside (a hair of tolerance
    keeps shared edges from counting as overlaps).
    """
    t = uv_texels(uvs, faces, size)
    counts = np.bincount(t.pix[t.strict], minlength=size * size)
    # v up flips the orientation in texel rows: a counter-clockwise (u, v) face has area2 < 0.
    return int((counts > 0).sum()), int((counts > 1).sum()), -0.5 * t.area2


def overlapping_faces(
    uvs: np.ndarray, faces: np.ndarray, size: int, texels: UVTexels | None = None
) -> tuple[np.ndarray, int, int]:
    """(faces sharing a texel centre with another face, covered texels, texels covered
    twice or more) of the UV layout rasterised at `size` (or of the given `texels`)."""
    t = uv_texels(uvs, faces, size) if texels is None else texels
    f, pix = t.face[t.strict], t.pix[t.strict]
    if len(f) == 0:
        return np.zeros(0, np.int64), 0, 0
    counts = np.bincount(pix, minlength=size * size)
    multi = counts[pix] > 1
    return np.unique(f[multi]).astype(np.int64), int((counts > 0).sum()), int((counts > 1).sum())


def overlapping_triangles(
    corners: np.ndarray, key: np.ndarray, faces: np.ndarray | None = None
) -> np.ndarray:
    """Faces whose interior overlaps that of another face with the same `key`, exactly.

    `corners` (F, 3, 2): each triangle's 2D corners (any layout, e.g. chart coordinates
    before packing). Candidate pairs are the faces whose boxes overlap (found on a grid of
    the median face size); each pair is tested on the six edge normals (separating axes),
    touching along an edge or at a corner is not an overlap. With `faces` (F, 3) vertex ids,
    pairs sharing an edge are skipped: counter-clockwise triangles on either side of their
    common edge cannot overlap.
    """
    tri = np.asarray(corners, np.float64)
    a, b = _box_pairs(tri.min(1), tri.max(1), np.asarray(key, np.int64))
    if faces is not None and len(a):
        fa, fb = np.asarray(faces)[a], np.asarray(faces)[b]
        shared = (fa[:, :, None] == fb[:, None, :]).any(2).sum(1)
        a, b = a[shared < 2], b[shared < 2]
    if len(a) == 0:
        return np.zeros(0, np.int64)
    tol = 1e-7 * (float(np.abs(tri).max()) + 1.0)
    # Each face's edge normals (counter-clockwise: pointing inside) and its extent along them.
    edge = np.roll(tri, -1, axis=1) - tri
    normal = np.stack([-edge[..., 1], edge[..., 0]], -1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-300)[..., :1]
    base = (normal * tri).sum(-1)  # the edge's own line
    depth = (normal * np.roll(tri, 1, axis=1)).sum(-1) - base  # the opposite corner
    # Test the six axes one after another on the pairs not yet separated.
    pa, pb = a, b
    for j in range(6):
        f, g = (pa, pb) if j < 3 else (pb, pa)
        k = j % 3
        proj = np.einsum("nd,nvd->nv", normal[f, k], tri[g]) - base[f, k][:, None]
        lo = np.minimum(depth[f, k], 0.0)
        hi = np.maximum(depth[f, k], 0.0)
        keep = (proj.max(1) > lo + tol) & (proj.min(1) < hi - tol)
        pa, pb = pa[keep], pb[keep]
    return np.unique(np.concatenate([pa, pb]))


def _box_pairs(lo: np.ndarray, hi: np.ndarray, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a, b) of boxes with the same key that overlap, each pair once: the grid cell
    holding the larger of the two lower corners reports it."""
    n = len(lo)
    cell = max(float(np.median((hi - lo).max(1))), 1e-12)
    org = lo.min(0)
    i0 = ((lo - org) / cell).astype(np.int64)
    i1 = ((hi - org) / cell).astype(np.int64)
    nx, ny = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
    cnt = nx * ny
    f = np.repeat(np.arange(n), cnt)
    k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx, cy = i0[f, 0] + k % nx[f], i0[f, 1] + k // nx[f]
    span = int(max(cx.max(), cy.max())) + 1
    order = np.argsort((key[f] * span + cy) * span + cx, kind="stable")
    f, cx, cy = f[order], cx[order], cy[order]
    ck = (key[f] * span + cy) * span + cx
    start = np.flatnonzero(np.r_[True, ck[1:] != ck[:-1]])
    run = np.diff(np.r_[start, len(ck)])
    m = np.repeat(start + run, run) - np.arange(len(ck)) - 1  # later entries in the cell
    a = np.repeat(np.arange(len(ck)), m)
    b = a + 1 + (np.arange(len(a)) - np.repeat(np.cumsum(m) - m, m))
    # The cell holds the larger lower corner when it holds one of the two lower corners.
    ex, ey = cx == i0[f, 0], cy == i0[f, 1]
    keep = (ex[a] | ex[b]) & (ey[a] | ey[b])
    fa, fb = f[a[keep]], f[b[keep]]
    keep = (lo[fa, 0] < hi[fb, 0]) & (lo[fb, 0] < hi[fa, 0])
    keep &= (lo[fa, 1] < hi[fb, 1]) & (lo[fb, 1] < hi[fa, 1])
    return fa[keep], fb[keep]


def uv_areas(uvs: np.ndarray, faces: np.ndarray, size: int) -> np.ndarray:
    """Signed UV area of each face in texels² (positive = counter-clockwise in (u, v))."""
    uv = np.asarray(uvs, np.float64) * size
    d1, d2 = uv[faces[:, 1]] - uv[faces[:, 0]], uv[faces[:, 2]] - uv[faces[:, 0]]
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def texel_density(
    points: np.ndarray, uvs: np.ndarray, faces: np.ndarray, size: int, select: np.ndarray
) -> float:
    """Texels per metre over the selected faces: sqrt(UV area in texels² / surface area)."""
    p = np.asarray(points, np.float64)
    f = faces[select]
    a3 = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1)
    uv = np.asarray(uvs, np.float64) * size
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    a2 = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    return float(np.sqrt(a2.sum() / max(a3.sum(), 1e-12)))


def render_unlit(
    points: np.ndarray,
    faces: np.ndarray,
    uvs: np.ndarray,
    texture: np.ndarray,
    camera: PhotoCamera,
) -> tuple[np.ndarray, np.ndarray]:
    """The textured mesh seen through `camera` without lighting: (image uint8, covered mask)."""
    render, seen, box = render_unlit_box(points, faces, uvs, texture, camera)
    out = np.zeros((camera.height, camera.width, 3), np.uint8)
    covered = np.zeros((camera.height, camera.width), bool)
    out[box] = render
    covered[box] = seen
    return out, covered


def render_unlit_box(
    points: np.ndarray,
    faces: np.ndarray,
    uvs: np.ndarray,
    texture: np.ndarray,
    camera: PhotoCamera,
) -> tuple[np.ndarray, np.ndarray, tuple[slice, slice]]:
    """`render_unlit` on the box of the image the mesh covers: (image, covered mask, the
    box as (rows, columns) slices of the camera's image); nothing is seen outside it."""
    r, (x0, y0) = rasterize_box(np.asarray(points, np.float64), faces, camera, closed=True)
    m = r.mask
    uv = interpolate(r.tri[m], r.bary[m], faces, uvs)
    size_y, size_x = texture.shape[:2]
    xy = np.stack([uv[:, 0] * size_x, (1.0 - uv[:, 1]) * size_y], 1)
    out = np.zeros((*m.shape, 3), np.uint8)
    out[m] = sample(texture, xy)
    return out, m, (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1]))


def psnr(a: np.ndarray, b: np.ndarray, where: np.ndarray) -> float:
    """Peak signal-to-noise ratio (dB, 8-bit) of `a` against `b` over `where` pixels."""
    d = a[where].astype(np.float64) - b[where].astype(np.float64)
    mse = float(np.mean(d * d)) if d.size else 0.0
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def seam_difference(colours: np.ndarray, vmap: np.ndarray, vertex_side: np.ndarray) -> float:
    """Mean colour difference (0..255) between the front and back copies of seam vertices.

    A vertex on the silhouette rim is split into a front-chart and a back-chart copy;
    `colours` (V', 3) are what each copy shows. Both copies show the same colour when the seam
    is invisible.
    """
    c = np.asarray(colours, np.float64)
    firsts = []
    for side in (0, 1):
        ids = np.flatnonzero(vertex_side == side)
        v, first = np.unique(vmap[ids], return_index=True)
        firsts.append((v, ids[first]))
    common, i0, i1 = np.intersect1d(firsts[0][0], firsts[1][0], return_indices=True)
    if len(common) == 0:
        return 0.0
    a, b = firsts[0][1][i0], firsts[1][1][i1]
    return float(np.abs(c[a] - c[b]).mean())


def atlas_colours(texture: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """Bilinear atlas colours (V', 3) at each vertex's UV."""
    size_y, size_x = texture.shape[:2]
    xy = np.stack([uvs[:, 0] * size_x, (1.0 - uvs[:, 1]) * size_y], 1)
    return sample(texture, xy)
