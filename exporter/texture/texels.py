"""The texels of a UV layout: every (face, texel centre) pair at an atlas size, enumerated
once for the baking raster, the overlap check and the coverage numbers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_CHUNK = 1 << 20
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
    area2, f_row, j0, span, row_ax1, row_c1, row_ax2, row_c2, row_base = _row_spans(
        uvs, faces, size
    )
    faces_out, pix_out, b_out, strict_out = [], [], [], []
    ends = np.cumsum(span)
    j0_32 = j0.astype(np.int32)
    start = 0
    while start < len(span):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + _CHUNK, "right")), start + 1)
        m = span[start:stop]
        # Column offset of each candidate: its index in the chunk minus its row's first
        # candidate, plus the row's first column (int32: a chunk and a box row are small).
        first = (np.cumsum(m) - m).astype(np.int32) - j0_32[start:stop]
        dj = np.arange(int(m.sum()), dtype=np.int32)
        dj -= np.repeat(first, m)
        djf = dj.astype(np.float32)
        b1 = np.repeat(row_ax1[start:stop], m)
        b1 *= djf
        b1 += np.repeat(row_c1[start:stop], m)
        b2 = np.repeat(row_ax2[start:stop], m)
        b2 *= djf
        b2 += np.repeat(row_c2[start:stop], m)
        del djf
        b0 = 1 - b1
        b0 -= b2
        inside = b0 >= -_EPS_CLOSED
        inside &= b1 >= -_EPS_CLOSED
        inside &= b2 >= -_EPS_CLOSED
        sel = np.flatnonzero(inside)
        del inside
        b0, b1, b2 = b0[sel], b1[sel], b2[sel]
        strict = b1 > _EPS_STRICT
        strict &= b2 > _EPS_STRICT
        strict &= b0 > _EPS_STRICT
        strict_out.append(strict)
        rows = np.repeat(np.arange(start, stop, dtype=np.int32), m)[sel]
        faces_out.append(f_row[rows].astype(np.int32))
        pix = row_base[rows]
        pix += dj[sel]
        pix_out.append(pix)
        b_out.append(np.stack([b1, b2], 1))
        start = stop

    return UVTexels(
        size=int(size),
        face=_joined(faces_out, np.int32),
        pix=_joined(pix_out, np.int64),
        b12=_joined(b_out, np.float32, (0, 2)),
        strict=_joined(strict_out, bool),
        area2=area2,
    )


def _joined(parts: list, dtype, shape=(0,)) -> np.ndarray:
    """The chunks' `parts` as one array, the list emptied (so each field's chunks are freed
    as soon as that field is joined, not after all four)."""
    if len(parts) == 1:  # one chunk: no copy
        return parts.pop()
    out = np.concatenate(parts) if parts else np.zeros(shape, dtype)
    parts.clear()
    return out


def _row_spans(uvs: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, ...]:
    """The box rows of the layout's faces at `size` that hold candidates: (doubled signed
    face areas, then per row: face, first candidate column, span, b1 and b2 as `ax * dj + c`
    along the row (float32) and the flat index of the row's first box texel). A function of
    its own so the per-row temporaries are freed before the candidates are enumerated."""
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
    t = table.astype(np.float64)
    dif = di_row.astype(np.float64)
    w_row = bw[f_row].astype(np.float64)
    # b_k(dj) = ax_k * dj + (ay_k * di + c_k) >= 0 for k = 1, 2 and b0 = 1 - b1 - b2 >= 0,
    # per face; bounded edge by edge (no (rows, 3) arrays: their row reductions are slow).
    lo_b = np.full(len(f_row), -np.inf)
    hi_b = np.full(len(f_row), np.inf)
    dead = np.zeros(len(f_row), bool)  # an edge parallel to the row excludes it
    for k in range(3):
        if k < 2:
            ax = t[:, 3 * k][f_row]
            cst = t[:, 3 * k + 1][f_row] * dif + t[:, 3 * k + 2][f_row]
        else:
            ax = -(t[:, 0] + t[:, 3])[f_row]
            cst = 1.0 - (t[:, 1] + t[:, 4])[f_row] * dif - (t[:, 2] + t[:, 5])[f_row]
        with np.errstate(divide="ignore", invalid="ignore"):
            root = -cst / ax
        pos, neg = ax > 1e-12, ax < -1e-12
        np.maximum(lo_b, np.where(pos, root, -np.inf), out=lo_b)
        np.minimum(hi_b, np.where(neg, root, np.inf), out=hi_b)
        dead |= ~pos & ~neg & (cst < -1e-3)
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

    return area2, f_row, j0, span, row_ax1, row_c1, row_ax2, row_c2, row_base
