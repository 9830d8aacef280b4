"""UV charts from the camera projections, packed into one atlas by xatlas.

The front and back of the reconstructed mesh are height fields over the photo's image plane,
so projecting them through the camera is already a distortion-free parametrisation (up to the
grazing band at the silhouette). Each face goes to the chart of its side (front / back); the
front chart uses the image position as (u, v) = (x, -y), the back chart the mirror (-x, -y),
so every chart keeps a positive (counter-clockwise) orientation. Each side is cut into
horizontal bands (near-rectangular pieces pack tighter), and every connected piece is one
chart. xatlas only packs these charts (`Atlas.add_uv_mesh`): no re-parametrisation, one
uniform scale for all charts (so texel density is the same on front and back), padding
between charts.

Faces that would overlap another face of their chart (folded over the silhouette, or a layer
lying over another one of the same piece) are found geometrically before packing and get
their own charts, so xatlas runs once; the packed layout is still checked texel by texel.

Vertices are split where charts meet; `PackedCharts.vmap` maps each new vertex to its
original vertex so positions, normals, skin and labels are carried over.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import xatlas
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from exporter.errors import OperatingRangeError
from exporter.texture.metrics import overlapping_faces, overlapping_triangles
from exporter.texture.texels import UVTexels, uv_texels
from exporter.topology import manifold_defects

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
    face_part: np.ndarray  # (F, ) int16 part label of each face (charts cross parts)
    face_chart: np.ndarray  # (F, ) int64 chart id of each face (a connected band piece, or own)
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
    bands: int = 11,
    points: np.ndarray | None = None,
) -> PackedCharts:
    """Split the mesh into projection charts and pack them into a `size` x `size` atlas.

    `grid_xy` (V, 2): each vertex's position in the grid image (front camera projection; a
    back vertex's position is the front pixel in front of it). Each side is cut into about
    `bands` horizontal bands of its own height (wide bands into columns too), each cut
    moved to the nearby line crossing the fewest faces, so cut edges are as clean as the
    mesh allows; each connected piece is a chart. xatlas places the charts (no rotations,
    at least `padding` texels between them, brute-force placement) at the largest uniform
    scale that fits one atlas; a packed box up to `MAX_STRETCH` off square is stretched to
    the square (see `_xatlas_pack`). Greedy placement is chaotic (a different cut moves the
    result by +-0.04), so at `TARGET_SIZE` and above a layout whose UV area covers less
    than `TARGET_UTILISATION` of the atlas is cut again with the band counts of
    `BAND_TRIES` and the best one kept (smaller atlases lose more to the fixed padding and
    take the first layout: ~0.56 at 1024, ~0.52 at 512). Atlas coverage and the vertex
    count added by the split are in tools/BENCHMARKS.md.

    With `points` (V, 3), faces seen almost edge-on (foreshortened below `SLIVER_COS` of the
    chart's scale, e.g. at the silhouette) or of (almost) no area (needles, `NEEDLE_AREA`)
    get their own chart holding the face's true shape at the charts' texel density, at least
    `SLIVER_MIN_PX` across, so every UV triangle has a positive, usable area.
    Part labels only label the faces (`face_part`); charts cross part borders.
    """
    faces = np.asarray(faces, np.int64)
    gxy0 = np.asarray(grid_xy, np.float64)
    parts = face_parts(part_labels, faces)
    face_side, moved = orient_sides(gxy0, faces, face_side, grid_width)
    slivers, flat_uv = _slivers(points, gxy0, faces, face_side, grid_width)
    # Faces packed alone: folded faces (they overlap their neighbours in either projection)
    # and slivers (their own true-shape UVs).
    alone = moved.copy()
    alone[slivers] = True
    corners = _corner_uvs(gxy0, faces, face_side, grid_width)
    free = np.flatnonzero(~alone)
    height = float(np.ptp(corners[free][..., 1])) if len(free) else 1.0

    def layout(charts):
        return _pack_layout(
            faces, charts, face_side, gxy0, grid_width, slivers, flat_uv, size, padding
        )

    best = None
    for extra in BAND_TRIES:
        own = alone.copy()
        piece = np.zeros(len(faces), np.int64)
        band_height = height / max(int(bands) + extra, 1)
        piece[free] = side_bands(corners[free], face_side[free], band_height, MAX_ASPECT)
        # One chart per connected piece; faces overlapping another face of their chart
        # (a layer over another one of the same band) are found before packing: own charts.
        charts = _charts(faces, piece, own)
        clash = free[overlapping_triangles(corners[free], charts[free], faces[free])]
        if len(clash):
            own[clash] = True
            charts = _charts(faces, piece, own)
        packed = layout(charts)
        fill = float(np.abs(_signed_area(packed[3], packed[4])).sum())  # UV area / atlas
        if best is None or fill > best[0]:
            best = (fill, piece, own, charts, packed)
        if fill >= TARGET_UTILISATION or size < TARGET_SIZE:
            break
    _fill, piece, own, charts, packed = best
    check = min(size, CHECK_MAX)
    for _attempt in range(3):
        vmap, gxy, vside, uv01, out_faces, out_vmap = packed
        texels = uv_texels(uv01, out_faces, check)
        clash, covered, overlap = overlapping_faces(uv01, out_faces, check, texels)
        # Safety net: faces the layout check still finds overlapping get their own charts.
        clash = clash[~own[clash]]
        if overlap == 0:
            break
        if len(clash) == 0:
            raise RuntimeError("xatlas packed charts over each other")  # not a user's error
        own[clash] = True
        charts = _charts(faces, piece, own)
        packed = layout(charts)
    else:
        raise RuntimeError(f"UV charts still overlap ({overlap} texels) after repacking")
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


def _pack_layout(
    faces: np.ndarray,
    charts: np.ndarray,
    face_side: np.ndarray,
    grid_xy: np.ndarray,
    grid_width: float,
    slivers: np.ndarray,
    flat_uv: np.ndarray,
    size: int,
    padding: int,
) -> tuple[np.ndarray, ...]:
    """Split the vertices by chart, lay each chart out in its projection, pack with xatlas.

    Returns (vmap, grid_xy, side of the split vertices, uv01, faces over xatlas' vertices,
    xatlas' vmap into the split vertices).
    """
    vmap, sfaces, vside = split_by_chart(faces, charts, face_side)
    gxy = grid_xy[vmap]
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
    return vmap, gxy, vside, uv01, out_faces, out_vmap


def side_bands(
    corners: np.ndarray, side: np.ndarray, band_height: float, max_aspect: float = 2.0
) -> np.ndarray:
    """Piece id of each face (F, 3, 2 chart corners): each side's extent in v is cut into
    bands of about `band_height`, and a band wider than `max_aspect` band heights into
    columns. Each cut is moved within a third of a piece to the line crossing the least
    face-box area (the faces a cut crosses make its ragged edge; the mesh's faces are mostly
    taller than wide, so columns have cleaner edges than bands)."""
    lo, hi = corners.min(1), corners.max(1)
    box = np.prod(hi - lo, 1)
    centre = corners.mean(1)
    out = np.zeros(len(corners), np.int64)
    first = 0
    for s in np.unique(side):
        idx = np.flatnonzero(side == s)
        band = _cut(lo[idx, 1], hi[idx, 1], centre[idx, 1], box[idx], band_height)
        for b in np.unique(band):
            sub = idx[band == b]
            col = _cut(lo[sub, 0], hi[sub, 0], centre[sub, 0], box[sub], max_aspect * band_height)
            out[sub] = first + col
            first += int(col.max()) + 1
    return out


def _cut(lo: np.ndarray, hi: np.ndarray, centre: np.ndarray, box: np.ndarray, step: float):
    """Index of the piece each face's `centre` falls in when [lo.min(), hi.max()] is cut into
    pieces of about `step`, each cut snapped to the least crossed box area nearby."""
    v0, v1 = float(lo.min()), float(hi.max())
    k = max(1, int(np.rint((v1 - v0) / max(step, 1e-9))))
    offsets = np.linspace(-1.0, 1.0, 21) * (v1 - v0) / k / 3
    cuts = np.empty(k - 1)
    for j in range(1, k):
        t = v0 + (v1 - v0) * j / k + offsets
        crossed = (lo[None] < t[:, None]) & (hi[None] > t[:, None])
        cuts[j - 1] = t[int(np.argmin(crossed @ box))]
    return np.searchsorted(np.sort(cuts), centre)


def _charts(faces: np.ndarray, piece: np.ndarray, own: np.ndarray) -> np.ndarray:
    """Chart id per face: the edge-connected components of each piece, and one per `own`
    face. A chart's vertex must have one fan of faces (a manifold vertex): pieces touching
    at a single vertex are separate charts, and the faces around a vertex where one chart
    still pinches get charts of their own, so splitting the vertices by chart leaves no
    bowtie vertex (NVIDIA's ManifoldChecker, `geom.manifold`) and no co-located twin with
    the same UV (its WeldChecker)."""
    key = piece.copy()
    key[own] = piece.max() + 1 + np.arange(int(own.sum()))
    while True:
        chart = _edge_components(faces, key)
        _vmap, sfaces, _side = split_by_chart(faces, chart, np.zeros(len(faces), np.int8))
        n = int(sfaces.max()) + 1
        pinched = manifold_defects(np.full(len(sfaces), 3), sfaces.ravel(), n).vertices
        if not len(pinched):
            return chart
        alone = np.flatnonzero(np.isin(sfaces, pinched).any(axis=1))
        key = chart.copy()
        key[alone] = chart.max() + 1 + np.arange(len(alone))


def _edge_components(faces: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Chart id per face: faces of one `key` joined through the edges they share."""
    _vmap, sfaces, _side = split_by_chart(faces, key, np.zeros(len(faces), np.int8))
    f = sfaces.astype(np.int64)
    n_faces, n_verts = len(f), int(f.max()) + 1
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    edge = np.minimum(a, b) * n_verts + np.maximum(a, b)
    order = np.argsort(edge, kind="stable")
    same = edge[order][1:] == edge[order][:-1]
    face_of = np.repeat(np.arange(n_faces), 3)[order]
    pairs = (face_of[:-1][same], face_of[1:][same])
    adjacency = coo_matrix((np.ones(len(pairs[0])), pairs), shape=(n_faces, n_faces))
    _n, label = connected_components(adjacency, directed=False)
    return np.unique(label, return_inverse=True)[1].astype(np.int64)


def _corner_uvs(
    grid_xy: np.ndarray, faces: np.ndarray, face_side: np.ndarray, grid_width: float
) -> np.ndarray:
    """(F, 3, 2) chart coordinates of each face's corners on the face's side."""
    g = grid_xy[faces]
    x = np.where(face_side[:, None] == 1, grid_width - g[..., 0], g[..., 0])
    return np.stack([x, -g[..., 1]], -1)


#: Faces whose projected area is below SLIVER_COS x (true area x chart scale²) get own charts.
SLIVER_COS = 0.05
#: A sliver's own chart spans at least this many grid pixels along and across its base.
SLIVER_MIN_PX = 1.0
#: Faces under this fraction of the median face area are needles (slivers too).
NEEDLE_AREA = 0.01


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
    # a needle: a face of (almost) no area, which no view shows either
    median = float(np.median(true_area)) if len(true_area) else 0.0
    tiny = true_area < NEEDLE_AREA * median
    sliver = np.flatnonzero(ok & ((proj < SLIVER_COS * scale2 * true_area) | tiny))
    s = np.sqrt(max(scale2, 1e-12))
    a, b = e1[sliver], e2[sliver]
    la = np.linalg.norm(a, axis=1)
    ua = a / np.maximum(la, 1e-12)[:, None]
    bx = np.einsum("ij,ij->i", b, ua)
    by = np.linalg.norm(b - bx[:, None] * ua, axis=1)
    uv = np.zeros((len(sliver), 3, 2))
    # at least SLIVER_MIN_PX across: a needle's true shape is a fraction of a texel wide,
    # and xatlas stacks charts of (almost) no area on one spot, where the corners of two
    # needles sharing a vertex get the same UV (twin vertices, NVIDIA's WeldChecker)
    uv[:, 1, 0] = np.maximum(la * s, SLIVER_MIN_PX)
    uv[:, 2, 0] = bx * s * uv[:, 1, 0] / np.maximum(la * s, 1e-12)
    uv[:, 2, 1] = np.maximum(by * s, SLIVER_MIN_PX)
    return sliver, uv


def _signed_area(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    e1, e2 = b - a, c - a
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


#: Bands wider than this many band heights are cut into columns too.
MAX_ASPECT = 2.0
#: Side of xatlas' pack bitmap, in units of `2 * size / padding` pack texels, and at most
#: PACK_MAX (above 2048 px the bitmap stays ~1000: gaps grow with the atlas, time does not).
PACK_BITMAP = 0.85
PACK_MAX = 1024
#: Largest aspect ratio of xatlas' packed box that is stretched to fill the square atlas.
MAX_STRETCH = 1.15
#: Layouts covering less of the atlas are cut again with these band counts (added to
#: `bands`, in order) and packed again; the best is kept (the skier's layout with the part
#: meshes' contour band reaches 0.5995 with the first four, 0.628 with the fifth).
TARGET_UTILISATION = 0.6
TARGET_SIZE = 2048
BAND_TRIES = (0, -2, 1, -3, -1)


def _xatlas_pack(
    uv: np.ndarray, faces: np.ndarray, charts: np.ndarray, size: int, padding: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pack the charts (one id per face) into one square atlas.

    Returns (uv01 (V', 2) v up, faces, vmap into the input vertices). xatlas packs on a
    bitmap of `PACK_BITMAP * 2 * size / padding` (<= `PACK_MAX`) pack texels (brute-force
    placement, tight and still fast at that size), each chart's bitmap holding every pack
    texel its triangles touch and a ring of 1 texel of padding; bitmaps do not overlap, so
    triangles of two charts are at least 2 pack texels apart, which is checked to be >=
    `padding` atlas texels (the box is ~0.75 of the bitmap side, a pack texel ~3 atlas
    texels at 2048, more above; measured gaps in tools/BENCHMARKS.md). xatlas' box is
    rarely square: when its sides differ by at most `MAX_STRETCH`, u and v are scaled
    separately to fill the atlas (texels up to that much longer one way than the other; the
    same on every chart, so front / back density keep their ratio), otherwise uniformly.
    Charts are not rotated: xatlas "rotates" by transposing, which mirrors a chart (negative
    UV area), and a proper rotation to each chart's smallest box packed worse (interlocking
    band edges no longer match).
    """
    extent = uv.max(0) - uv.min(0)
    norm = ((uv - uv.min(0)) / max(float(extent.max()), 1e-9)).astype(np.float32)
    res = max(64, min(PACK_MAX, int(PACK_BITMAP * 2 * int(size) / max(2, padding))))
    for pad in (1, 2, 3):
        po = xatlas.PackOptions()
        po.resolution = res
        po.padding = pad
        po.bruteForce = True
        po.bilinear = False  # the padding ring already keeps bilinear lookups apart
        po.rotate_charts = False
        po.rotate_charts_to_axis = False
        atlas = xatlas.Atlas()
        atlas.add_uv_mesh(norm, faces.astype(np.uint32), charts.astype(np.uint32).reshape(-1, 1))
        atlas.generate(pack_options=po)
        if atlas.atlas_count != 1:
            raise OperatingRangeError(
                "the UV charts do not fit one atlas; use a larger texture size"
            )
        w, h = atlas.width, atlas.height
        if 2 * pad * size / max(w, h) >= padding:
            break
    vmap, idx, uv01 = atlas.get_mesh(0)
    idx = np.asarray(idx, np.int64).reshape(-1, 3)
    vmap = np.asarray(vmap, np.int64)
    if not np.array_equal(vmap[idx], faces):
        raise RuntimeError("xatlas reordered faces")  # a programming error, not a user's
    out = np.asarray(uv01, np.float64)  # in [0, 1] over xatlas' box, each axis on its own
    if max(w, h) > MAX_STRETCH * min(w, h):
        out = out * [w, h] / max(w, h)
    return out, idx.astype(np.int32), vmap
