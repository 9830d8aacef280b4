"""Quality numbers of a textured mesh: UV overlap and utilisation, texel density, seam
colour difference, and the texture PSNR of the mesh rendered back through the photo camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize_box
from exporter.sampling import sample_bilinear as sample
from exporter.texture.bake import interpolate
from exporter.texture.texels import UVTexels, uv_texels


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
    covered = int(np.count_nonzero(counts))
    repeated = counts > 1
    del counts
    multi = repeated[pix]
    return np.unique(f[multi]).astype(np.int64), covered, int(np.count_nonzero(repeated))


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
    view = unlit_view(points, faces, uvs, camera)
    return rendered(view, texture), view.seen, view.box


@dataclass(frozen=True)
class UnlitView:
    """What `render_unlit_box` finds without the texture: the pixels of the box that see
    the mesh and the UVs seen there (so a build finds it before the atlas exists)."""

    seen: np.ndarray  # (h, w) bool
    uv: np.ndarray  # (n, 2) float32 UV at each seen pixel, row-major
    box: tuple[slice, slice]  # (rows, columns) of the camera's image


def unlit_view(
    points: np.ndarray, faces: np.ndarray, uvs: np.ndarray, camera: PhotoCamera
) -> UnlitView:
    """The `UnlitView` of the mesh through `camera`."""
    r, (x0, y0) = rasterize_box(np.asarray(points, np.float64), faces, camera, closed=True)
    m = r.mask
    uv = interpolate(r.tri[m], r.bary[m], faces, uvs)
    return UnlitView(m, uv, (slice(y0, y0 + m.shape[0]), slice(x0, x0 + m.shape[1])))


def rendered(view: UnlitView, texture: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8: the box of `view` with `texture` sampled at its UVs (black unseen)."""
    size_y, size_x = texture.shape[:2]
    uv = view.uv
    xy = np.stack([uv[:, 0] * size_x, (1.0 - uv[:, 1]) * size_y], 1)
    out = np.zeros((*view.seen.shape, 3), np.uint8)
    out[view.seen] = sample(texture, xy)
    return out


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
