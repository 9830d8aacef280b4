"""UV charts from the camera projections, packed into one atlas by xatlas.

The front and back of the reconstructed mesh are height fields over the photo's image plane,
so projecting them through the camera is already a distortion-free parametrisation (up to the
grazing band at the silhouette). Each face goes to the chart of its side (front / back) and
its body part; the front chart uses the image position as (u, v) = (x, -y), the back chart
the mirror (-x, -y), so every chart keeps a positive (counter-clockwise) orientation. xatlas
only packs these charts (`Atlas.add_uv_mesh`): no re-parametrisation, uniform scale for all
charts (so texel density is the same on front and back), padding between charts.

Vertices are split where charts meet; `PackedCharts.vmap` maps each new vertex to its
original vertex so positions, normals, skin and labels are carried over.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import xatlas

from exporter.errors import OperatingRangeError
from exporter.texture.metrics import UVTexels, overlapping_faces, uv_texels

#: Largest side at which the layout's texels are enumerated (memory: 4096² counters).
CHECK_MAX = 4096


@dataclass(frozen=True)
class PackedCharts:
    """The split mesh's UV layout in one atlas."""

    vmap: np.ndarray  # (V', ) int64 original vertex of each split vertex
    faces: np.ndarray  # (F, 3) int32 faces over split vertices (same order as the input)
    uvs: np.ndarray  # (V', 2) float64 in [0, 1], v up
    grid_xy: np.ndarray  # (V', 2) float64 grid-image position each split vertex samples
    vertex_side: np.ndarray  # (V', ) int8 0 front, 1 back (the chart side of the copy)
    face_side: np.ndarray  # (F, ) int8
    face_part: np.ndarray  # (F, ) int16 chart part label of each face
    face_chart: np.ndarray  # (F, ) int64 chart id of each face (side x part x band, or own)
    size: int  # atlas side in texels
    check_size: int  # side at which coverage and overlaps were counted (<= CHECK_MAX)
    covered_texels: int  # texel centres inside some UV triangle (at check_size)
    overlap_texels: int  # texel centres inside two or more (0 for a valid layout)
    # The layout's (face, texel) pairs at check_size (baking reuses them at that size).
    texels: UVTexels | None = field(default=None, repr=False, compare=False)


def face_parts(part_labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """One part label per face: the most common label of its corners (ties: the lowest)."""
    lab = np.asarray(part_labels, np.int64)[faces]
    lab = np.where(lab < 0, 0, lab)
    a, b, c = lab[:, 0], lab[:, 1], lab[:, 2]
    return np.where((b == c) & (a != b), b, a).astype(np.int16)


def split_by_chart(
    faces: np.ndarray, chart: np.ndarray, face_side: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vertices so each (vertex, chart) pair is its own vertex.

    Returns (vmap (V',), faces (F, 3) over the split vertices, side (V',) of each copy).
    """
    faces = np.asarray(faces, np.int64)
    chart = np.asarray(chart, np.int64)
    n_charts = int(chart.max()) + 1
    key = faces * n_charts + chart[:, None]  # unique per (vertex, chart)
    uniq, first, inv = np.unique(key.ravel(), return_index=True, return_inverse=True)
    vmap = uniq // n_charts
    side = np.repeat(np.asarray(face_side, np.int8), 3)[first]
    return vmap, inv.reshape(-1, 3).astype(np.int32), side


def orient_sides(
    grid_xy: np.ndarray, faces: np.ndarray, face_side: np.ndarray, grid_width: float
) -> tuple[np.ndarray, np.ndarray]:
    """Face sides, and which changed, by how each face is seen: a face folded over the
    silhouette (seen from behind in the front view, e.g. after rim smoothing or decimation)
    goes to the back chart, where its projection has the right orientation, and vice versa."""
    side = np.asarray(face_side, np.int8).copy()
    uv_front = chart_uvs(grid_xy, np.zeros(len(grid_xy), np.int8), grid_width)
    area = _signed_area(uv_front, np.asarray(faces, np.int64))
    moved = ((side == 0) & (area < 0)) | ((side == 1) & (area > 0))
    side[moved] = 1 - side[moved]
    return side, moved


def chart_uvs(grid_xy: np.ndarray, side: np.ndarray, grid_width: float) -> np.ndarray:
    """Chart coordinates (texels of the grid image): front (x, -y), back (W - x, -y)."""
    x = np.where(side == 1, grid_width - grid_xy[:, 0], grid_xy[:, 0])
    return np.stack([x, -grid_xy[:, 1]], 1)


def pack_charts(
    grid_xy: np.ndarray,
    faces: np.ndarray,
    face_side: np.ndarray,
    part_labels: np.ndarray,
    grid_width: int,
    size: int,
    padding: int = 4,
    bands: int = 8,
    points: np.ndarray | None = None,
) -> PackedCharts:
    """Split the mesh into projection charts and pack them into a `size` x `size` atlas.

    `grid_xy` (V, 2): each vertex's position in the grid image (front camera projection; a
    back vertex's position is the front pixel in front of it). xatlas places the charts
    (no rotations, `padding` texels between them, brute-force placement for a tight
    atlas) at the largest uniform scale that fits one atlas. Each side x part chart is cut
    into `bands` horizontal bands of the image: near-rectangular pieces pack tighter (0.56
    utilisation instead of 0.38-0.50 on the sample photos, for ~5 % more vertices; the cuts
    are invisible since every piece samples the same continuous image).

    With `points` (V, 3), faces seen almost edge-on (foreshortened below `SLIVER_COS` of the
    chart's scale, e.g. at the silhouette) get their own chart holding the face's true shape
    at the charts' texel density, so every UV triangle has a positive, usable area.
    """
    parts = face_parts(part_labels, faces)
    face_side, moved = orient_sides(np.asarray(grid_xy, np.float64), faces, face_side, grid_width)
    # A folded face overlaps its neighbours in either projection: it becomes its own chart.
    charts = face_side.astype(np.int64) * 1024 + parts * 32 + _bands(grid_xy, faces, bands)
    charts[moved] = 2048 + np.arange(int(moved.sum()))
    slivers, flat_uv = _slivers(points, grid_xy, faces, face_side, grid_width)
    charts[slivers] = charts.max() + 1 + np.arange(len(slivers))
    check = min(size, CHECK_MAX)
    for _attempt in range(3):
        vmap, sfaces, vside = split_by_chart(faces, charts, face_side)
        gxy = np.asarray(grid_xy, np.float64)[vmap]
        cuv = chart_uvs(gxy, vside, grid_width)
        if len(slivers):  # each sliver's three split vertices are its own
            cuv[sfaces[slivers].ravel()] = flat_uv.reshape(-1, 2)
        flat = _signed_area(cuv, sfaces) <= 0
        if flat.mean() > 0.01:
            raise OperatingRangeError(
                f"{int(flat.sum())} faces are edge-on to the camera; the surface is not a "
                "height field of the photo (check the reconstruction)"
            )
        uv01, out_faces, out_vmap = _xatlas_pack(cuv, sfaces, charts, size, padding)
        texels = uv_texels(uv01, out_faces, check)
        clash, covered, overlap = overlapping_faces(uv01, out_faces, check, texels)
        # Faces whose projection overlaps another face of their chart: their own charts.
        clash = clash[charts[clash] < 2048]
        if len(clash) == 0:
            break
        charts[clash] = charts.max() + 1 + np.arange(len(clash))
    # xatlas may split vertices again (its own seams) and keeps faces in order.
    return PackedCharts(
        vmap=vmap[out_vmap],
        faces=out_faces,
        uvs=uv01,
        grid_xy=gxy[out_vmap],
        vertex_side=vside[out_vmap],
        face_side=face_side,
        face_part=parts,
        face_chart=charts,
        size=size,
        check_size=check,
        covered_texels=covered,
        overlap_texels=overlap,
        texels=texels,
    )


#: Faces whose projected area is below SLIVER_COS x (true area x chart scale²) get own charts.
SLIVER_COS = 0.05


def _slivers(
    points: np.ndarray | None,
    grid_xy: np.ndarray,
    faces: np.ndarray,
    face_side: np.ndarray,
    grid_width: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(indices of near edge-on faces, (n, 3, 2) their flattened true-shape chart UVs)."""
    if points is None:
        return np.zeros(0, np.int64), np.zeros((0, 3, 2))
    f = np.asarray(faces, np.int64)
    p = np.asarray(points, np.float64)
    e1, e2 = p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]
    true_area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    gxy = np.asarray(grid_xy, np.float64)
    front = chart_uvs(gxy, np.zeros(len(gxy), np.int8), grid_width)
    back = chart_uvs(gxy, np.ones(len(gxy), np.int8), grid_width)
    proj = np.where(face_side == 1, _signed_area(back, f), _signed_area(front, f))
    ok = true_area > 0
    scale2 = float(np.median(proj[ok] / true_area[ok])) if ok.any() else 1.0
    sliver = np.flatnonzero(ok & (proj < SLIVER_COS * scale2 * true_area))
    s = np.sqrt(max(scale2, 1e-12))
    a, b = e1[sliver], e2[sliver]
    la = np.linalg.norm(a, axis=1)
    ua = a / np.maximum(la, 1e-12)[:, None]
    bx = np.einsum("ij,ij->i", b, ua)
    by = np.linalg.norm(b - bx[:, None] * ua, axis=1)
    uv = np.zeros((len(sliver), 3, 2))
    uv[:, 1, 0] = la * s
    uv[:, 2, 0] = bx * s
    uv[:, 2, 1] = np.maximum(by, 1e-9) * s
    return sliver, uv


def _bands(grid_xy: np.ndarray, faces: np.ndarray, bands: int) -> np.ndarray:
    """Horizontal band (0..bands-1) of each face's centre over the mesh's image extent."""
    y = np.asarray(grid_xy, np.float64)[np.asarray(faces, np.int64), 1].mean(1)
    lo, hi = y.min(), y.max()
    return np.clip(((y - lo) / max(hi - lo, 1e-9) * bands).astype(np.int64), 0, bands - 1)


def _signed_area(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    e1, e2 = b - a, c - a
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _xatlas_pack(
    uv: np.ndarray, faces: np.ndarray, charts: np.ndarray, size: int, padding: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pack the charts (one id per face) into one square atlas.

    Returns (uv01 (V', 2) v up, faces, vmap into the input vertices). Packing runs on a
    coarse bitmap (1 pack texel = `padding` / 2 atlas texels, charts 2 pack texels apart)
    with xatlas' brute-force placement, which is tight and fast at that size; xatlas' chart
    bitmaps are conservative, so scaling the layout up keeps charts apart by at least
    `padding` texels. Charts are not rotated:
    xatlas "rotates" by transposing, which mirrors a chart (negative UV area), and mirroring
    it back inside its box collides with interlocked neighbours; rotation gained at most
    0.03 utilisation on the sample photos.
    """
    extent = uv.max(0) - uv.min(0)
    norm = (uv - uv.min(0)) / max(float(extent.max()), 1e-9)
    po = xatlas.PackOptions()
    po.resolution = max(64, 2 * int(size) // max(2, padding))
    po.padding = 2
    po.bruteForce = True
    po.rotate_charts = False
    po.rotate_charts_to_axis = False
    atlas = xatlas.Atlas()
    atlas.add_uv_mesh(
        norm.astype(np.float32), faces.astype(np.uint32), charts.astype(np.uint32).reshape(-1, 1)
    )
    atlas.generate(pack_options=po)
    if atlas.atlas_count != 1:
        raise OperatingRangeError("the UV charts do not fit one atlas; use a larger texture size")
    vmap, idx, uv01 = atlas.get_mesh(0)
    idx = np.asarray(idx, np.int64).reshape(-1, 3)
    vmap = np.asarray(vmap, np.int64)
    if not np.array_equal(vmap[idx], faces):
        raise RuntimeError("xatlas reordered faces")  # a programming error, not a user's
    # Fill the square: the packed box's longer side becomes the atlas side (v up is kept).
    w, h = atlas.width, atlas.height
    out = np.asarray(uv01, np.float64) * [w, h] / max(w, h)
    return out, idx.astype(np.int32), vmap
