"""Normal integration: warped normals + boundary depth -> depth map (paper Sec. 4.1, Basri et al.).

The camera is a perspective pinhole, so we integrate the logarithm of the camera depth, for
which the perspective normal equations are exactly linear. A camera point seen at pixel
(x, y) with depth d is ``P = d * (u, v, -1)`` with ``u = (x - cx) / f`` and
``v = -(y - cy) / f`` (OpenGL camera axes). Tangency of ``dP/dx`` and ``dP/dy`` to the normal
``n = (n1, n2, n3)`` gives, with ``D = n1 u + n2 v - n3``::

    d(log d)/dx = -n1 / (f D)        d(log d)/dy = n2 / (f D)

These hold for either orientation of ``n`` (the sign cancels), so front views (normals towards
the camera) and back views rendered with the same camera (normals away) both work. ``D`` goes
to zero at grazing normals on the silhouette; it is clamped, which bounds the slope.

The depth is the least-squares solution of ``g[j] - g[i] = q_ij`` over every 4-neighbour
pixel pair of the domain (``q_ij`` from the pair's mean normal, see `edge_log_depth_steps`),
with ``g = log Z_dS`` fixed (Dirichlet) on the domain's boundary pixels: a sparse SPD (graph
Laplacian) system in the interior pixels.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from exporter.errors import OperatingRangeError

#: Smallest |D| (roughly cos of the largest angle between normal and view ray) used in the
#: slope; 0.05 is 87 degrees. Grazing normals on the silhouette are steeper than that.
GRAZING_EPS = 0.05
#: Most refinement steps of the single-precision factorisation (see `DepthSolver`).
REFINE_STEPS = 8


def _facing_sign(normals: np.ndarray, u: np.ndarray, v: np.ndarray, domain: np.ndarray) -> float:
    rr, cc = np.nonzero(domain)
    n = normals[rr, cc]
    d = n[:, 0] * u[cc] + n[:, 1] * v[rr] - n[:, 2]
    return -1.0 if np.nanmedian(d) < 0 else 1.0  # normals towards the camera: D < 0


def _slope(n: np.ndarray, u: np.ndarray, v: np.ndarray, f: float, s: float, eps: float):
    """(d log d/dx, d log d/dy) for normals n (..., 3) on view rays (u, v)."""
    d = n[..., 0] * u + n[..., 1] * v - n[..., 2]
    dc = s * np.maximum(s * d, eps)
    return -n[..., 0] / (f * dc), n[..., 1] / (f * dc)


def _rays(h: int, w: int, focal_px: float, principal: tuple[float, float]):
    u = ((np.arange(w, dtype=np.float64) + 0.5) - principal[0]) / focal_px
    v = -((np.arange(h, dtype=np.float64) + 0.5) - principal[1]) / focal_px
    return u, v


def log_depth_gradients(
    normals: np.ndarray,
    focal_px: float,
    principal: tuple[float, float],
    domain: np.ndarray | None = None,
    eps: float = GRAZING_EPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (d log d/dx, d log d/dy) in 1/pixel from camera-space normals (H, W, 3).

    The facing of the normals (towards or away from the camera) is the majority sign of D
    over `domain` (default: pixels with a non-zero normal).
    """
    h, w = normals.shape[:2]
    n = normals.astype(np.float64)
    u, v = _rays(h, w, focal_px, principal)
    if domain is None:
        domain = np.any(n != 0, axis=-1)
    s = _facing_sign(n, u, v, domain)
    return _slope(n, u[None, :], v[:, None], focal_px, s, eps)


def edge_log_depth_steps(
    normals: np.ndarray,
    focal_px: float,
    principal: tuple[float, float],
    domain: np.ndarray,
    eps: float = GRAZING_EPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Log-depth differences across horizontal (H, W-1) and vertical (H-1, W) pixel edges.

    Each edge uses the normalised mean of its two pixel normals on the ray through the edge
    midpoint. For a circular arc between the pixels this is exact (the chord's slope is the
    tangent of the mean angle), which matters at the silhouette where the slope of single
    pixels diverges while the mean normal of a pixel pair stays well away from grazing.
    Only edges with both pixels in `domain` are computed (the integration uses no other);
    the others are 0.
    """
    h, w = normals.shape[:2]
    n = np.asarray(normals, dtype=np.float64)
    u, v = _rays(h, w, focal_px, principal)
    s = _facing_sign(n, u, v, domain)
    domain = np.asarray(domain, bool)
    out = []
    for axis, shape in ((1, (h, w - 1)), (0, (h - 1, w))):
        both = domain[:, :-1] & domain[:, 1:] if axis == 1 else domain[:-1, :] & domain[1:, :]
        r, c = np.nonzero(both)
        r1, c1 = (r, c + 1) if axis == 1 else (r + 1, c)
        ne = n[r, c] + n[r1, c1]
        ne /= np.maximum(np.sqrt(np.einsum("ij,ij->i", ne, ne)), 1e-12)[:, None]
        ue = 0.5 * (u[c] + u[c1])
        ve = 0.5 * (v[r] + v[r1])
        q = np.zeros(shape)
        q[r, c] = _slope(ne, ue, ve, focal_px, s, eps)[1 - axis]
        out.append(q)
    return out[0], out[1]


def contour_normals(
    contour_xy: np.ndarray, outward: np.ndarray, focal_px: float, principal: tuple[float, float]
) -> np.ndarray:
    """(N, 3) unit normals of the surface on the occluding contour: perpendicular to the view
    ray through each contour point (`contour_xy`, image coordinates) and pointing along its
    outward image direction `outward` (N, 2, image x right, y down)."""
    xy = np.asarray(contour_xy, np.float64)
    ray = np.stack(
        [
            (xy[:, 0] - principal[0]) / focal_px,
            -(xy[:, 1] - principal[1]) / focal_px,
            -np.ones(len(xy)),
        ],
        1,
    )
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    out = np.stack([outward[:, 0], -outward[:, 1], np.zeros(len(xy))], 1)
    n = out - np.einsum("ij,ij->i", out, ray)[:, None] * ray
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def contour_log_depth_steps(
    normals: np.ndarray,
    domain: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    contour_xy: np.ndarray,
    outward: np.ndarray,
    focal_px: float,
    principal: tuple[float, float],
    eps: float = GRAZING_EPS,
) -> np.ndarray:
    """(N,) log-depth differences from contour points to the rim pixels (rows, cols) inside.

    A rim pixel's centre lies up to a pixel inside the silhouette's (smoothed) contour, and on
    the steep wall there the depth changes by centimetres over that distance: anchoring the
    depth at the pixel centre as if it were on the contour leaves a ledge wherever the pixel
    staircase steps. As in `edge_log_depth_steps`, the step uses the normalised mean of the
    pixel's normal (`normals` (H, W, 3), facing decided over `domain`) and the contour's
    (`contour_normals`, from the `outward` image directions) on the ray through the midpoint.
    """
    n = np.asarray(normals, np.float64)
    u_all, v_all = _rays(*n.shape[:2], focal_px, principal)
    s = _facing_sign(n, u_all, v_all, np.asarray(domain, bool))
    pixel_xy = np.stack([cols + 0.5, rows + 0.5], 1).astype(np.float64)
    contour_xy = np.asarray(contour_xy, np.float64)
    ne = n[rows, cols] + contour_normals(contour_xy, outward, focal_px, principal)
    ne /= np.maximum(np.linalg.norm(ne, axis=1, keepdims=True), 1e-12)
    mid = 0.5 * (pixel_xy + contour_xy)
    u = (mid[:, 0] - principal[0]) / focal_px
    v = -(mid[:, 1] - principal[1]) / focal_px
    gx, gy = _slope(ne, u, v, focal_px, s, eps)
    d = pixel_xy - contour_xy
    return gx * d[:, 0] + gy * d[:, 1]


class DepthSolver:
    """The integration system of one domain, factorised once, solved for several sides.

    The normal equations ``A^T A g = A^T (q - A_fixed g_fixed)`` depend only on the domain
    and its boundary, not on the normals, so the front and back of a part (same pixel grid)
    share one sparse factorisation (of the red-black Schur complement, see `__init__`).
    """

    def __init__(self, domain: np.ndarray, boundary: np.ndarray) -> None:
        domain = np.asarray(domain, bool)
        boundary = np.asarray(boundary, bool) & domain
        if not boundary.any():
            raise OperatingRangeError("the silhouette has no boundary pixels to anchor the depth")
        h, w = domain.shape
        idx = np.full((h, w), -1, dtype=np.int64)
        n_all = int(domain.sum())
        idx[domain] = np.arange(n_all)
        self.domain, self.boundary = domain, boundary
        self._hz = domain[:, :-1] & domain[:, 1:]
        self._vt = domain[:-1, :] & domain[1:, :]
        i0 = np.concatenate([idx[:, :-1][self._hz], idx[:-1, :][self._vt]])
        i1 = np.concatenate([idx[:, 1:][self._hz], idx[1:, :][self._vt]])
        n_e = len(i0)
        e = np.arange(n_e)
        # A g = q: one row per edge, +1 at its second pixel and -1 at its first.
        a = sp.csr_matrix(
            (np.r_[np.ones(n_e), -np.ones(n_e)], (np.r_[e, e], np.r_[i1, i0])),
            shape=(n_e, n_all),
        ).tocsc()
        self._fixed = boundary[domain]
        free = np.flatnonzero(~self._fixed)
        self._a_free_t = a[:, free].T.tocsr()
        self._a_fix = a[:, np.flatnonzero(self._fixed)]
        self._lu = None
        if len(free):
            lap = (self._a_free_t @ a[:, free]).tocsr()
            # Red-black split: 4-neighbours have opposite parity (row + column), so the
            # red-red block of the Laplacian is diagonal and eliminating the red pixels leaves
            # the Schur complement on the black ones: half the unknowns, a 9-point stencil,
            # about half the factorisation time. It is SPD: no pivoting (symmetric mode),
            # and factorised in single precision (again about half the time), refined in
            # double precision in `_refined_solve`.
            rr, cc = np.nonzero(domain)
            red = ((rr + cc) % 2 == 0)[free]
            self._red, self._black = np.flatnonzero(red), np.flatnonzero(~red)
            lap_red = lap[self._red]
            self._d_red = lap_red[:, self._red].diagonal()
            self._b = lap_red[:, self._black].tocsr()  # red x black coupling
            self._bt = self._b.T.tocsr()
            if len(self._black):
                couple = self._bt @ sp.diags(1.0 / self._d_red) @ self._b
                self._schur = (lap[self._black][:, self._black] - couple).tocsc()
                self._lu = spla.splu(
                    self._schur.astype(np.float32),
                    permc_spec="MMD_AT_PLUS_A",
                    diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True},
                )
        self._has_free = len(free) > 0

    def solve(self, qx: np.ndarray, qy: np.ndarray, boundary_depth: np.ndarray) -> np.ndarray:
        """Depth (H, W) (NaN outside the domain) from edge log-depth steps and boundary depth.

        `qx` (H, W-1) / `qy` (H-1, W): log-depth differences across horizontal / vertical
        pixel edges (see `edge_log_depth_steps`); `boundary_depth` (H, W) camera depth > 0 on
        the boundary pixels.
        """
        bd = np.asarray(boundary_depth, np.float64)[self.boundary]
        if not np.all(np.isfinite(bd)) or np.any(bd <= 0):
            raise ValueError("boundary_depth must be finite and positive on every boundary pixel")
        q = np.concatenate([qx[self._hz], qy[self._vt]])
        if not np.all(np.isfinite(q)):
            raise ValueError("normals must be finite inside the domain (fill holes first)")
        g = np.empty(len(self._fixed))
        g[self._fixed] = np.log(bd)
        if self._has_free:
            rhs = self._a_free_t @ (q - self._a_fix @ g[self._fixed])
            g[~self._fixed] = self._solve_free(rhs)
        out = np.full(self.domain.shape, np.nan)
        out[self.domain] = np.exp(g)
        return out

    def _solve_free(self, rhs: np.ndarray) -> np.ndarray:
        """The Laplacian system on the free pixels, through the black Schur complement."""
        f_red = rhs[self._red]
        x = np.empty_like(rhs)
        if len(self._black):
            xb = self._refined_solve(rhs[self._black] - self._bt @ (f_red / self._d_red))
            x[self._black] = xb
            f_red = f_red - self._b @ xb
        x[self._red] = f_red / self._d_red
        return x

    def _refined_solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve the double-precision Schur system with the single-precision factors:
        iterative refinement (residuals in double) until the correction is below 1e-10 of
        the solution (each step shrinks the error by ~cond * 6e-8, i.e. 1e-3 here)."""
        x = self._lu.solve(rhs.astype(np.float32)).astype(np.float64)
        for _ in range(REFINE_STEPS):
            r = rhs - self._schur @ x
            dx = self._lu.solve(r.astype(np.float32)).astype(np.float64)
            x += dx
            if np.abs(dx).max() <= 1e-10 * max(np.abs(x).max(), 1e-300):
                break
        return x


def integrate_depth(
    domain: np.ndarray,
    boundary: np.ndarray,
    normals: np.ndarray,
    boundary_depth: np.ndarray,
    focal_px: float,
    principal: tuple[float, float],
    eps: float = GRAZING_EPS,
) -> np.ndarray:
    """Camera depth (H, W) float64 over `domain` (NaN outside) from normals and boundary depth.

    `domain` (H, W) bool: the pixels to solve; `boundary` (H, W) bool, a subset of `domain`:
    pixels whose depth is fixed to `boundary_depth` (camera depth, > 0). `normals` (H, W, 3)
    are unit camera-space normals of this view (OpenGL axes).
    """
    solver = DepthSolver(domain, boundary)
    qx, qy = edge_log_depth_steps(normals, focal_px, principal, domain, eps)
    return solver.solve(qx, qy, boundary_depth)
