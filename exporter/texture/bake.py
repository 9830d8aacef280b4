"""Baking the atlas: colour and tangent-space normal texels from the grid images and depth.

Every atlas texel covered by a UV triangle knows its face and barycentrics (the maps room's
rasterizer run on the UV layout), hence its side and grid-image position; colours are read
bilinearly from that side's grid image. Empty texels are then filled with the nearest chart
texel (edge dilation), so mip-map levels never average in a background colour.

Normal map: the working-resolution integrated depth (before decimation) holds the folds the
decimated mesh lost. Its normals are expressed in the low-poly mesh's per-vertex tangent frame
(tangent = d(position)/du, bitangent = handedness x N x T, OpenGL +Y = +v) and stored as
RGB = 0.5 n + 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from exporter.character import PhotoCamera
from exporter.geometry import vertex_tangents
from exporter.maps.raster import Raster
from exporter.sampling import sample_bilinear as sample
from exporter.texture.texels import uv_texels

#: Samples interpolated at a time (`interpolate`).
_SAMPLES = 1 << 18


@dataclass(frozen=True)
class Coverage:
    """The covered texels of a UV layout, sparse: flat texel index, face and barycentrics.

    One entry per covered texel (a texel on an edge two faces share goes to the higher face
    index, as the z-buffer rasterizer of the maps room breaks ties); barycentrics are clipped
    to [0, 1] and renormalised. Baking reads these instead of (S, S) images.
    """

    size: int
    pix: np.ndarray  # (N,) int64 flat texel index row * size + column (row 0 = top = v 1)
    tri: np.ndarray  # (N,) int32 face
    bary: np.ndarray  # (N, 3) float32

    @property
    def mask(self) -> np.ndarray:
        """(S, S) bool covered texels."""
        m = np.zeros(self.size * self.size, bool)
        m[self.pix] = True
        return m.reshape(self.size, self.size)

    def raster(self) -> Raster:
        """The same as a maps-room `Raster` (depth 0 on covered texels, +inf elsewhere)."""
        n, s = self.size * self.size, self.size
        tri = np.full(n, -1, np.int32)
        tri[self.pix] = self.tri
        bary = np.zeros((n, 3), np.float32)
        bary[self.pix] = self.bary
        depth = np.full(n, np.inf, np.float32)
        depth[self.pix] = 0.0
        return Raster(tri=tri.reshape(s, s), bary=bary.reshape(s, s, 3), depth=depth.reshape(s, s))


def texel_coverage(texels) -> Coverage:
    """The `Coverage` of a `texels.UVTexels` enumeration (one winner per texel)."""
    n = texels.size * texels.size
    # Pairs are ordered by face: of a repeated texel's pairs the last (highest face) wins.
    pix = texels.pix
    repeated = np.bincount(pix, minlength=n) > 1
    shared = np.flatnonzero(repeated[pix])  # texels on shared edges
    del repeated
    keep = np.ones(len(pix), bool)
    if len(shared):
        order = np.arange(1, len(shared) + 1)
        last = np.zeros(n, np.int64)
        np.maximum.at(last, pix[shared], order)
        keep[shared] = last[pix[shared]] == order
    # Usually a handful of texels repeat: with none dropped, the arrays are read as they are.
    win = slice(None) if keep.all() else np.flatnonzero(keep)
    b12 = texels.b12[win]
    bary = np.empty((len(b12), 3), np.float32)
    bary[:, 1:] = b12
    bary[:, 0] = 1.0 - b12[:, 0] - b12[:, 1]
    np.clip(bary, 0.0, 1.0, out=bary)
    # the three columns summed in order, as a row sum does, without its strided reduction
    total = bary[:, 0] + bary[:, 1]
    total += bary[:, 2]
    bary /= np.maximum(total, 1e-30)[:, None]
    return Coverage(texels.size, texels.pix[win], texels.face[win], bary)


def layout_coverage(uvs: np.ndarray, faces: np.ndarray, size: int) -> Coverage:
    """Texel-centre coverage of the UV layout at `size`."""
    return texel_coverage(uv_texels(uvs, faces, size))


def rasterize_uvs(uvs: np.ndarray, faces: np.ndarray, size: int) -> Raster:
    """Texel-centre raster of the UV layout (row 0 = top = v 1)."""
    return layout_coverage(uvs, faces, size).raster()


def dilated_atlas(size: int, pix: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(S, S, C) uint8 image holding `values` (N, C) at the flat texels `pix`, every other
    texel taking the value of its nearest one of those."""
    return dilated(size, pix, values, nearest_sources(size, pix))


def nearest_sources(size: int, pix: np.ndarray) -> np.ndarray | None:
    """(S * S,) int32: for every texel, the index into `pix` (flat texels, each once) of the
    nearest of those texels (for `dilated`); None when `pix` is empty or holds every texel
    (nothing to dilate)."""
    n = size * size
    if len(pix) == 0 or len(pix) == n:
        return None
    src = np.full(n, 255, np.uint8)
    src[pix] = 0
    labels = cv2.distanceTransformWithLabels(
        src.reshape(size, size), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL
    )[1]  # (the distances are not kept)
    del src
    # Labels number the zero pixels of the input (the filled texels) in row-major order; a
    # filled texel's label is its own, so one gather serves every texel.
    index = np.full(n, -1, np.int32)
    index[pix] = np.arange(len(pix), dtype=np.int32)
    by_label = index[index >= 0]  # the filled texels' indices into `pix`, row-major
    del index
    labels = labels.ravel()
    labels -= 1
    return np.take(by_label, labels)


def dilated(size: int, pix: np.ndarray, values: np.ndarray, sources: np.ndarray | None):
    """`dilated_atlas` with `nearest_sources(size, pix)` given (it depends on the layout only,
    so it can be found before the values are known): one gather of `values`."""
    if sources is not None:
        return np.take(values, sources, axis=0).reshape(size, size, -1)
    tex = np.zeros((size * size, values.shape[1]), np.uint8)
    tex[pix] = values
    return tex.reshape(size, size, -1)


def interpolate(
    tri: np.ndarray, bary: np.ndarray, faces: np.ndarray, values: np.ndarray
) -> np.ndarray:
    """(N, D) float32 per-vertex `values` (V, D) interpolated at N samples (face, barycentrics).

    Per face: the first corner's value and the two edge differences (F is small), gathered
    once per sample; b1, b2 weight the edges. Samples are taken `_SAMPLES` at a time, so the
    gathered (N, 3 D) table never exists whole (tens of MB at a 2048 atlas).
    """
    v = np.asarray(values, np.float32)[np.asarray(faces, np.int64)]  # (F, 3, D)
    table = np.concatenate([v[:, 0], v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]], axis=1)
    d = v.shape[2]
    out = np.empty((len(tri), d), np.float32)
    for a in range(0, len(tri), _SAMPLES):
        b = a + _SAMPLES
        t = np.take(table, tri[a:b], axis=0)  # a row gather: faster than fancy indexing
        o = out[a:b]
        np.multiply(bary[a:b, 1:2], t[:, d : 2 * d], out=o)
        o += t[:, :d]
        o += bary[a:b, 2:3] * t[:, 2 * d :]
    return out


@dataclass(frozen=True)
class ColourTexels:
    """Where each covered texel of a layout reads its colour, found before the side images
    exist: grid position, side, the grid pixel under it, and the dilation's sources.

    Holds the coverage's texels and faces but not its barycentrics (used up in `xy`): the
    lookup is held while the side images are made, at the stage's peak memory."""

    size: int  # atlas side
    pix: np.ndarray  # (N,) the `Coverage`'s flat texel indices
    tri: np.ndarray  # (N,) its faces
    xy: np.ndarray  # (N, 2) float32 grid position
    side: np.ndarray  # (N,) int8 0 front, 1 back
    cell: np.ndarray  # (N,) int32 flat grid pixel row * w + column (clipped to the grid)
    sources: np.ndarray | None  # `nearest_sources` of the covered texels


def colour_texels(
    cov: Coverage,
    faces: np.ndarray,
    grid_xy: np.ndarray,
    face_side: np.ndarray,
    grid_shape: tuple[int, int],
) -> ColourTexels:
    """The `ColourTexels` of `cov` on a grid of `grid_shape` (h, w)."""
    tri = cov.tri
    xy = interpolate(tri, cov.bary, faces, grid_xy)
    h, w = grid_shape
    return ColourTexels(
        size=cov.size,
        pix=cov.pix,
        tri=tri,
        xy=xy,
        side=face_side[tri].astype(np.int8),
        cell=_grid_cells(xy, h, w),
        sources=nearest_sources(cov.size, cov.pix),
    )


def _grid_cells(xy: np.ndarray, h: int, w: int) -> np.ndarray:
    """(N,) int32 flat index row * w + column of the grid pixel under each of `xy` (N, 2),
    clipped to the (h, w) grid."""
    cell = np.clip(xy[:, 1].astype(np.int32), 0, h - 1)
    cell *= w
    cell += np.clip(xy[:, 0].astype(np.int32), 0, w - 1)
    return cell


def bake_colour(
    texels: ColourTexels,
    front: np.ndarray,
    back: np.ndarray,
    photo: np.ndarray | None = None,
    kept: tuple[np.ndarray, np.ndarray] | None = None,
    grid_to_photo: tuple[float, float, float] | None = None,
    hidden: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(S, S, 3) uint8 atlas: each texel's side image at its grid position, then dilated.

    With `photo`, `kept` (front, back grids of pixels that show the photo unchanged) and
    `grid_to_photo` (x0, y0, scale: grid = (photo - x0) * scale), those texels read the
    full-resolution photo directly instead of the (possibly coarser) grid. With `hidden`
    (owner (h, w): part seen at each pixel, face_owner (F,), image (h, w, 3)), texels of a
    part where another part is seen in front read `image` (that part's own colours there).
    """
    tri, xy, side, cell = texels.tri, texels.xy, texels.side, texels.cell
    col = np.empty((len(tri), 3), np.uint8)
    behind = np.zeros(len(tri), bool)
    if hidden is not None:
        owner, face_owner, image = hidden
        seen = np.take(owner, cell)
        behind = (seen >= 0) & (seen != face_owner[tri])
        if behind.any():
            col[behind] = sample(image, xy[behind])
    direct = np.zeros(len(tri), bool)
    if photo is not None and kept is not None and grid_to_photo is not None:
        x0, y0, scale = grid_to_photo
        on_side = side.astype(np.int32)
        on_side *= kept[0].size
        on_side += cell
        direct = np.take(np.stack(kept), on_side)
        direct &= ~behind
        if direct.any():
            col[direct] = sample(photo, xy[direct] / scale + [x0, y0])
    # The rest read their side's grid image (only those: most texels read the photo).
    for s, image in ((0, front), (1, back)):
        sel = (side == s) & ~direct & ~behind
        if sel.any():
            col[sel] = sample(image, xy[sel])
    return dilated(texels.size, texels.pix, col, texels.sources)


def depth_normals(depth: np.ndarray, camera: PhotoCamera, outward_away: bool):
    """World unit normals (H, W, 3) of an integrated depth map and a 0..1 trust weight."""
    h, w = depth.shape
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return np.zeros((h, w, 3)), np.zeros((h, w))
    from scipy import ndimage as ndi

    _, (ri, ci) = ndi.distance_transform_edt(~valid, return_indices=True)
    z = depth[ri, ci].astype(np.float64)
    yy, xx = np.mgrid[:h, :w]
    px = np.stack([xx.ravel() + 0.5, yy.ravel() + 0.5], 1)
    pts = camera.unproject(px, z.ravel()).reshape(h, w, 3)
    dx = np.gradient(pts, axis=1)
    dy = np.gradient(pts, axis=0)
    n = np.cross(dy, dx)  # x right, y down in the image: dy x dx faces the camera
    n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)
    to_cam = camera.world_from_camera[:3, 3] - pts
    facing = np.einsum("ijk,ijk->ij", n, to_cam)
    sign = -1.0 if outward_away else 1.0
    if np.median(facing[valid]) * sign < 0:
        n = -n
    trust = np.clip((ndi.distance_transform_edt(valid) - 1.0) / 3.0, 0.0, 1.0)
    return n, trust


def bake_normals(
    cov: Coverage,
    faces: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    uvs: np.ndarray,
    work_xy: np.ndarray,
    face_side: np.ndarray,
    side_normals: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
) -> np.ndarray:
    """(S, S, 3) uint8 tangent-space normal map (OpenGL +Y) of the depth maps' normals."""
    tri = cov.tri
    b = cov.bary
    frame = vertex_tangents(points, faces, normals, uvs)
    tv, hand = frame[:, :3], frame[:, 3]
    f = np.asarray(faces, np.int64)
    attrs = np.concatenate([np.asarray(normals, np.float32), tv, np.asarray(work_xy)], axis=1)
    at = interpolate(tri, b, f, attrs)
    nn, tt, xy = at[:, :3], at[:, 3:6], at[:, 6:8]
    nn /= np.maximum(_row_norm(nn), 1e-12)[:, None]
    tt -= nn * _row_dot(nn, tt)[:, None]
    tt /= np.maximum(_row_norm(tt), 1e-12)[:, None]
    flip = np.where(hand[f].sum(1) < 0, -1.0, 1.0)[tri]
    bb = np.cross(nn, tt) * flip[:, None]
    target = nn.copy()
    side = face_side[tri]
    for s in (0, 1):
        sel = side == s
        if not sel.any():
            continue
        n_map, trust = side_normals[s]
        at, ns = xy[sel], nn[sel]
        nd = sample(n_map.astype(np.float32), at)
        wt = sample(trust.astype(np.float32), at)[:, None]
        agree = _row_dot(nd, ns)[:, None] > 0.2  # far off: a rim artefact
        target[sel] = np.where(agree, wt * nd + (1 - wt) * ns, ns)
    target /= np.maximum(_row_norm(target), 1e-12)[:, None]
    ts = np.stack([_row_dot(target, tt), _row_dot(target, bb), _row_dot(target, nn)], 1)
    ts[:, 2] = np.maximum(ts[:, 2], 0.05)
    ts /= _row_norm(ts)[:, None]
    values = np.clip(np.round((ts * 0.5 + 0.5) * 255), 0, 255).astype(np.uint8)
    return dilated_atlas(cov.size, cov.pix, values)


def _row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) dot products of the rows of (N, 3) `a` and `b`, summed in column order (a row
    reduction over three strided columns is several times slower)."""
    out = a[:, 0] * b[:, 0]
    out += a[:, 1] * b[:, 1]
    out += a[:, 2] * b[:, 2]
    return out


def _row_norm(a: np.ndarray) -> np.ndarray:
    """(N,) Euclidean lengths of the rows of (N, 3) `a`."""
    return np.sqrt(_row_dot(a, a))
