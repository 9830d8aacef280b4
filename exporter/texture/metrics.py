"""Quality numbers of a textured mesh: UV overlap and utilisation, texel density, seam
colour difference, and the texture PSNR of the mesh rendered back through the photo camera."""

from __future__ import annotations

import numpy as np

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize
from exporter.texture.bake import sample

_CHUNK = 1 << 22


def _texel_pairs(uvs: np.ndarray, faces: np.ndarray, size: int):
    """(face, texel) pairs with the texel centre strictly inside the face's UV triangle, and
    the faces' doubled signed areas in texel rows (yields chunks)."""
    xy = np.stack([uvs[:, 0] * size, (1.0 - uvs[:, 1]) * size], 1).astype(np.float64)
    p0, p1, p2 = (xy[faces[:, k]] for k in range(3))
    e1, e2 = p1 - p0, p2 - p0
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    lo = np.floor(np.minimum(np.minimum(p0, p1), p2) - 0.5).astype(np.int64)
    hi = np.ceil(np.maximum(np.maximum(p0, p1), p2) - 0.5).astype(np.int64)
    lo, hi = np.clip(lo, 0, size - 1), np.clip(hi, 0, size - 1)
    bw, bh = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    idx = np.flatnonzero(np.abs(area2) > 1e-12)
    # Barycentrics as affine functions of the offset from the box's first texel centre.
    inv = np.where(np.abs(area2) > 1e-12, 1.0 / np.where(area2 == 0, 1.0, area2), 0.0)
    ox, oy = lo[:, 0] + 0.5 - p0[:, 0], lo[:, 1] + 0.5 - p0[:, 1]
    a1x, a1y = e2[:, 1] * inv, -e2[:, 0] * inv
    a2x, a2y = -e1[:, 1] * inv, e1[:, 0] * inv
    table = np.stack([a1x, a1y, a1x * ox + a1y * oy, a2x, a2y, a2x * ox + a2y * oy], 1).astype(
        np.float32
    )
    ends = np.cumsum(bw[idx] * bh[idx])
    start = 0
    while start < len(idx):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + _CHUNK, "right"))
        stop = max(stop, start + 1)
        sel = idx[start:stop]
        m = bw[sel] * bh[sel]
        t = np.repeat(np.arange(len(sel)), m)
        k = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
        f = sel[t]
        w = bw[f]
        dj, di = k % w, k // w
        tb = table[f]
        djf, dif = dj.astype(np.float32), di.astype(np.float32)
        b1 = tb[:, 0] * djf + tb[:, 1] * dif + tb[:, 2]
        b2 = tb[:, 3] * djf + tb[:, 4] * dif + tb[:, 5]
        inside = (b1 > 1e-6) & (b2 > 1e-6) & (1 - b1 - b2 > 1e-6)
        pix = (lo[f, 1] + di) * size + (lo[f, 0] + dj)
        yield f[inside], pix[inside], area2
        start = stop


def uv_coverage(uvs: np.ndarray, faces: np.ndarray, size: int) -> tuple[int, int, np.ndarray]:
    """(covered texels, texels inside two or more triangles, signed UV areas in texels²).

    A texel belongs to a triangle when its centre is strictly inside (a hair of tolerance
    keeps shared edges from counting as overlaps).
    """
    counts = np.zeros(size * size, np.int32)
    area2 = np.zeros(len(faces))
    for _, pix, area2 in _texel_pairs(uvs, faces, size):  # noqa: B007 (area2 kept)
        counts += np.bincount(pix, minlength=size * size).astype(np.int32)
    # v up flips the orientation in texel rows: a counter-clockwise (u, v) face has area2 < 0.
    return int((counts > 0).sum()), int((counts > 1).sum()), -0.5 * area2


def overlapping_faces(uvs: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, int, int]:
    """(faces sharing a texel centre with another face, covered texels, texels covered
    twice or more) of the UV layout rasterised at `size`."""
    fs, ps = [], []
    for f, pix, _ in _texel_pairs(uvs, faces, size):
        fs.append(f)
        ps.append(pix)
    if not fs:
        return np.zeros(0, np.int64), 0, 0
    f, pix = np.concatenate(fs), np.concatenate(ps)
    counts = np.bincount(pix, minlength=size * size)
    multi = counts[pix] > 1
    return np.unique(f[multi]), int((counts > 0).sum()), int((counts > 1).sum())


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
    r = rasterize(np.asarray(points, np.float64), faces, camera)
    m = r.mask
    tri = faces[r.tri[m]]
    uv = np.einsum("nk,nkd->nd", r.bary[m].astype(np.float64), np.asarray(uvs, np.float64)[tri])
    size_y, size_x = texture.shape[:2]
    xy = np.stack([uv[:, 0] * size_x, (1.0 - uv[:, 1]) * size_y], 1)
    out = np.zeros((camera.height, camera.width, 3), np.uint8)
    out[m] = sample(texture, xy)
    return out, m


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
