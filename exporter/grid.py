"""Pixel grid -> closed triangle mesh: meshable domain, front/back grids, stitching (shared:
the occlusion stage drops part pieces too thin to mesh, the surface meshes the rest).

A 2x2 block of domain pixels (a *cell*) gives two triangles. The front grid uses every pixel
of the kept cells; the back grid uses the same cells with reversed winding; the two share the
pixels on the domain's rim (pixels with fewer than four incident cells), which closes the
surface along the silhouette. For that union to be a closed 2-manifold the cell set must be:
one edge-connected component, free of "bow-tie" pixels (two cells touching only at a corner),
and with no interior edge whose two ends are both rim pixels (a strip one cell wide would be
glued front-to-back). `meshable_cells` removes the few cells that break these rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from exporter.errors import OperatingRangeError


@dataclass(frozen=True)
class GridDomain:
    """The meshable part of a silhouette: cells, their pixels and the rim pixels."""

    cells: np.ndarray  # (H-1, W-1) bool, cell (i, j) has corners (i..i+1, j..j+1)
    pixels: np.ndarray  # (H, W) bool, corners of kept cells
    rim: np.ndarray  # (H, W) bool, pixels with 1..3 incident cells


def _incident(cells: np.ndarray) -> np.ndarray:
    """(H, W, 4) incident cells of each pixel: up-left, up-right, down-left, down-right."""
    p = np.pad(cells, 1)
    return np.stack([p[:-1, :-1], p[:-1, 1:], p[1:, :-1], p[1:, 1:]], axis=-1)


def _largest_component(cells: np.ndarray) -> np.ndarray:
    lab, n = ndi.label(cells)  # 4-connectivity: cells sharing an edge
    if n <= 1:
        return cells
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    return lab == int(np.argmax(sizes))


#: Fewest grid cells a mesh is built from.
MIN_CELLS = 4


def meshable_cells(mask: np.ndarray, max_rounds: int = 50) -> GridDomain:
    """The largest closed-manifold-meshable cell set inside `mask` (H, W) bool."""
    cells = largest_meshable(mask, max_rounds)
    if cells.sum() < MIN_CELLS:
        raise OperatingRangeError(
            "the silhouette is too small or too thin to mesh at the working resolution; "
            "check the mask or raise the working resolution"
        )
    count = _incident(cells).sum(-1)
    return GridDomain(cells=cells, pixels=count > 0, rim=(count > 0) & (count < 4))


def largest_meshable(mask: np.ndarray, max_rounds: int = 50) -> np.ndarray:
    """(H-1, W-1) bool: the cells of `meshable_cells`, possibly fewer than `MIN_CELLS`.

    Found inside the mask's bounding box (a cell needs its four corners in the mask, and
    every step looks at neighbouring cells only, so the cells are the same as over the
    whole grid; a small part or piece is a small box).
    """
    m = np.asarray(mask, bool)
    cells = np.zeros((m.shape[0] - 1, m.shape[1] - 1), bool)
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if len(rows) and rows[-1] > rows[0] and cols[-1] > cols[0]:  # room for one cell
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        cells[r0 : r1 - 1, c0 : c1 - 1] = _meshable_in_box(m[r0:r1, c0:c1], max_rounds)
    return cells


def _meshable_in_box(m: np.ndarray, max_rounds: int) -> np.ndarray:
    cells = m[:-1, :-1] & m[:-1, 1:] & m[1:, :-1] & m[1:, 1:]
    for _ in range(max_rounds):
        cells = _largest_component(cells)
        if not cells.any():
            break
        inc = _incident(cells)
        ul, ur, dl, dr = (inc[..., k] for k in range(4))
        drop = np.zeros((cells.shape[0] + 1, cells.shape[1] + 1, 4), bool)
        # Bow-ties: drop the down-right (or down-left) cell of the diagonal pair.
        drop[..., 3] |= ul & dr & ~ur & ~dl
        drop[..., 2] |= ur & dl & ~ul & ~dr
        count = inc.sum(-1)
        rim = (count > 0) & (count < 4)
        # Interior horizontal edge (i, j)-(i, j+1) with both ends on the rim: cells above
        # (i-1, j) and below (i, j) both exist. Drop the one below.
        h_bad = rim[:, :-1] & rim[:, 1:] & ur[:, :-1] & dr[:, :-1]
        # Interior vertical edge (i, j)-(i+1, j): cells left (i, j-1), right (i, j).
        v_bad = rim[:-1, :] & rim[1:, :] & dl[:-1, :] & dr[:-1, :]
        drop[:, :-1, 3] |= h_bad
        drop[:-1, :, 3] |= v_bad
        # Cells with all four corners on the rim.
        all_rim = rim[:-1, :-1] & rim[:-1, 1:] & rim[1:, :-1] & rim[1:, 1:] & cells
        kill = all_rim.copy()
        kill |= drop[1:, 1:, 0] | drop[1:, :-1, 1] | drop[:-1, 1:, 2] | drop[:-1, :-1, 3]
        kill &= cells
        if not kill.any():
            break
        cells = cells & ~kill
    return cells


def grid_faces(domain: GridDomain, vid: np.ndarray) -> np.ndarray:
    """Two triangles per kept cell, vertex ids from `vid` (H, W); one winding for all.

    The diagonal of each cell is chosen so that it has at least one non-rim end (required
    for the stitched front/back union to stay manifold).
    """
    i, j = np.nonzero(domain.cells)
    tl, tr = vid[i, j], vid[i, j + 1]
    bl, br = vid[i + 1, j], vid[i + 1, j + 1]
    rim = domain.rim
    flip = rim[i, j] & rim[i + 1, j + 1]
    a = np.stack([tl, bl, br], 1)
    b = np.stack([tl, br, tr], 1)
    a[flip] = np.stack([tl, bl, tr], 1)[flip]
    b[flip] = np.stack([tr, bl, br], 1)[flip]
    return np.concatenate([a, b]).astype(np.int64)


@dataclass(frozen=True)
class StitchedGrid:
    """Topology of the closed front+back grid mesh over a `GridDomain`."""

    faces: np.ndarray  # (F, 3) int64, front faces then back faces
    face_side: np.ndarray  # (F,) int8, 0 front, 1 back
    front_id: np.ndarray  # (H, W) int64 vertex id of each pixel's front vertex, -1 outside
    back_id: np.ndarray  # (H, W) int64 vertex id of the back vertex (= front id on the rim)
    vertex_side: np.ndarray  # (V,) int8: 0 front, 1 back, 2 rim (shared)
    rows: np.ndarray  # (V,) int64 pixel row of each vertex (front frame)
    cols: np.ndarray  # (V,) int64 pixel column of each vertex (front frame)


def stitch_grid(domain: GridDomain) -> StitchedGrid:
    """Closed mesh topology: front grid + reversed back grid sharing the rim vertices."""
    h, w = domain.pixels.shape
    front_id = np.full((h, w), -1, np.int64)
    n_front = int(domain.pixels.sum())
    front_id[domain.pixels] = np.arange(n_front)
    back_only = domain.pixels & ~domain.rim
    back_id = front_id.copy()
    back_id[back_only] = n_front + np.arange(int(back_only.sum()))
    f_front = grid_faces(domain, front_id)
    f_back = grid_faces(domain, back_id)[:, ::-1]
    faces = np.concatenate([f_front, f_back])
    side = np.concatenate([np.zeros(len(f_front), np.int8), np.ones(len(f_back), np.int8)])
    fr, fc = np.nonzero(domain.pixels)
    br, bc = np.nonzero(back_only)
    vside = np.zeros(n_front + len(br), np.int8)
    vside[n_front:] = 1
    vside[front_id[domain.rim]] = 2
    return StitchedGrid(
        faces=np.ascontiguousarray(faces),
        face_side=side,
        front_id=front_id,
        back_id=back_id,
        vertex_side=vside,
        rows=np.concatenate([fr, br]),
        cols=np.concatenate([fc, bc]),
    )


def merge_interior_blocks(
    grid: StitchedGrid,
    domain: GridDomain,
    points: np.ndarray,
    faces: np.ndarray,
    margin: int = 2,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contract aligned 2x2 pixel blocks of the interior into one vertex per block and side.

    A cheap, structured first decimation step before the quadric decimator: a block whose
    four pixels are all at least `margin` + 1 pixels (Chebyshev) from the rim has its four
    front vertices, and its four back vertices, merged at their mean. Contracting aligned
    blocks of the regular grid gives the regular grid of twice the spacing there, joined to
    the full-resolution band along the silhouette without T-junctions (the cells between
    blocks become its triangles; the ones inside blocks vanish). Returns ``(points, faces,
    vertex_map)``: the merged mesh (`faces`, the grid's faces in either orientation, mapped;
    degenerate ones dropped) and the merged vertex of every input vertex.
    """
    h, w = domain.pixels.shape
    near = ndi.binary_dilation(domain.rim, structure=np.ones((3, 3), bool), iterations=margin)
    ok = domain.pixels & ~near
    h2, w2 = h // 2, w // 2
    blocks = ok[: 2 * h2, : 2 * w2].reshape(h2, 2, w2, 2).all(axis=(1, 3))
    br, bc = np.nonzero(blocks)
    n = len(points)
    target = np.arange(n)
    for ids in (grid.front_id, grid.back_id):
        quad = ids[: 2 * h2, : 2 * w2].reshape(h2, 2, w2, 2)[br, :, bc, :].reshape(-1, 4)
        target[quad[:, 1:]] = quad[:, :1]
    alive = target == np.arange(n)
    new_id = np.cumsum(alive) - 1
    vmap = new_id[target]
    merged = points[alive]
    faces = vmap[faces]
    keep = (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    return merged, faces[keep], vmap
