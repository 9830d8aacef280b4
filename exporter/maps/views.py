"""Template views: front and back rasters of the posed template, and maps derived on demand.

A `View` stores only triangle id, barycentrics and depth per pixel (plus references to the
mesh and camera); the depth Z, normal N, part-label and skin-weight maps of Photo Wake-Up
§4.1 are computed from it when asked, so no H×W×53 skin image ever exists.

Front and back (the paper renders the template "from behind" and mirrors the person mask).
Here the back view is defined on the *same pixel grid* as the front: along every ray of the
front camera it keeps the farthest surface instead of the nearest (a reversed z-test). This
is the render from a viewer behind the body, mirrored left-right so that it lines up with the
front image; for an orthographic camera it is exactly the paper's render-from-behind then
mirror, and for the perspective photo camera it keeps the silhouette identical to the front
one, pixel for pixel, which is what the warp and the front/back stitching need. So the
person mask is used as is for both sides (no mirroring to undo), and
``render(..., side="back").camera`` is the front camera.

Frames: normals are returned in the front camera's frame (x right, y up, z towards the
camera; OpenGL style like `PhotoCamera`), so front normals have n_z > 0 and back normals
n_z < 0. ``frame="view"`` instead returns what the mirrored back viewer sees, (n_x, n_y, -n_z)
for the back: the back map then looks like an ordinary front-facing normal map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.character import PhotoCamera, Skin
from exporter.geometry import face_normals, vertex_normals
from exporter.maps.raster import rasterize

SIDES = ("front", "back")


@dataclass(frozen=True)
class View:
    """A raster of a mesh through a camera: see the module docstring for front/back.

    ``tri`` (H, W) int32 (-1 empty), ``bary`` (H, W, 3) float32 perspective-correct,
    ``depth`` (H, W) float32 camera depth (+inf empty); ``points`` (V, 3) / ``faces`` (F, 3)
    are the mesh that was rendered (referenced, not copied).
    """

    tri: np.ndarray
    bary: np.ndarray
    depth: np.ndarray
    side: str
    camera: PhotoCamera
    points: np.ndarray
    faces: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool template silhouette S_SMPL."""
        return self.tri >= 0

    @property
    def shape(self) -> tuple[int, int]:
        return self.tri.shape  # type: ignore[return-value]


def render(points: np.ndarray, faces: np.ndarray, camera: PhotoCamera, side: str = "front") -> View:
    """Rasterize the posed template through `camera`; ``side="back"`` keeps the farthest surface.

    Examples
    --------
    >>> import numpy as np
    >>> from exporter.character import PhotoCamera
    >>> camera = PhotoCamera(64, 64, 32.0, (32.0, 32.0), np.eye(4))
    >>> square = np.array([[-1, -1, -2], [1, -1, -2], [1, 1, -2], [-1, 1, -2.0]])
    >>> view = render(square, np.array([[0, 1, 2], [0, 2, 3]]), camera)
    >>> int(view.mask.sum()), float(view.depth[32, 32])
    (1024, 2.0)
    """
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, not {side!r}")
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int32)
    r = rasterize(points, faces, camera, farthest=side == "back")
    return View(r.tri, r.bary, r.depth, side, camera, points, faces)


@dataclass(frozen=True)
class TemplateViews:
    """The posed template's front and back views through the photo camera (DESIGN.md flow)."""

    front: View
    back: View


def render_views(points: np.ndarray, faces: np.ndarray, camera: PhotoCamera) -> TemplateViews:
    """Front and back `View`s of the posed template (same camera, same pixel grid)."""
    return TemplateViews(
        render(points, faces, camera, "front"), render(points, faces, camera, "back")
    )


def silhouette(view: View) -> np.ndarray:
    """(H, W) bool: pixels covered by the template (identical for front and back)."""
    return view.mask


def depth_map(view: View, fill: float = np.nan) -> np.ndarray:
    """(H, W) float32 camera depth Z of the viewed surface; `fill` outside the silhouette."""
    return np.where(view.mask, view.depth, np.float32(fill)).astype(np.float32)


def _camera_rotation(view: View) -> np.ndarray:
    return np.linalg.inv(view.camera.world_from_camera)[:3, :3]


def normal_map(view: View, *, smooth: bool = True, frame: str = "camera") -> np.ndarray:
    """(H, W, 3) float32 unit outward normals N; zeros outside the silhouette.

    ``smooth`` interpolates area-weighted vertex normals with the barycentrics (else flat face
    normals). ``frame`` is ``"camera"`` (the front camera's frame for both sides) or
    ``"view"`` (for the back: z flipped, i.e. as the mirrored back viewer sees it).
    """
    h, w = view.shape
    out = np.zeros((h, w, 3), dtype=np.float32)
    m = view.mask
    out[m] = normals_at(view, view.tri[m], view.bary[m], smooth=smooth, frame=frame)
    return out


def normals_at(
    view: View, tri: np.ndarray, bary: np.ndarray, *, smooth: bool = True, frame: str = "camera"
) -> np.ndarray:
    """(N, 3) float32 unit normals at (tri, bary) queries, as in `normal_map`; 0 where tri < 0."""
    if frame not in ("camera", "view"):
        raise ValueError(f"frame must be 'camera' or 'view', not {frame!r}")
    tri = np.asarray(tri)
    out = np.zeros((len(tri), 3), dtype=np.float32)
    ok = tri >= 0
    t = tri[ok]
    if smooth:
        vn = vertex_normals(view.points, view.faces).astype(np.float64)
        n = np.einsum("nk,nkc->nc", np.asarray(bary)[ok].astype(np.float64), vn[view.faces[t]])
    else:
        n = face_normals(view.points, view.faces, unit=True)[t]
    n = n @ _camera_rotation(view).T
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    if frame == "view" and view.side == "back":
        n[:, 2] = -n[:, 2]
    out[ok] = n
    return out


def depth_at(view: View, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """(N,) float64 camera depth of the surface point at (tri, bary) queries; NaN where tri < 0."""
    z = view.camera.depth(view.points)
    d = interpolate(view, z, tri, bary)
    return np.where(np.asarray(tri) >= 0, d, np.nan)


def label_map(view: View, vertex_labels: np.ndarray) -> np.ndarray:
    """(H, W) int16 label of the nearest triangle vertex (largest barycentric); -1 empty."""
    labels = np.asarray(vertex_labels)
    out = np.full(view.shape, -1, dtype=np.int16)
    m = view.mask
    corner = np.argmax(view.bary[m], axis=1)
    out[m] = labels[view.faces[view.tri[m], corner]]
    return out


def part_mask(view: View, vertex_labels: np.ndarray, labels) -> np.ndarray:
    """(H, W) bool: template pixels whose label (see `label_map`) is in `labels`."""
    return np.isin(label_map(view, vertex_labels), np.atleast_1d(np.asarray(labels)))


def faces_of_parts(faces: np.ndarray, vertex_labels: np.ndarray, labels) -> np.ndarray:
    """The faces whose vertices' labels are mostly (≥ 2 of 3) in `labels`.

    Render only these for a per-part view (the paper projects the template part by part for
    occluded parts, so a part hidden behind another still has complete maps).
    """
    faces = np.asarray(faces)
    inside = np.isin(np.asarray(vertex_labels)[faces], np.atleast_1d(np.asarray(labels)))
    return faces[inside.sum(1) >= 2]


def locate(view: View, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle and perspective-correct barycentrics at continuous image points `xy` (N, 2).

    The triangle is the one covering the pixel that contains the point; the barycentrics are
    those of the exact point in that triangle (clamped to it), so attributes vary smoothly
    below pixel size. Points over empty pixels (or outside the image) get tri -1, bary 0.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    h, w = view.shape
    col = np.floor(xy[:, 0]).astype(np.int64)
    row = np.floor(xy[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    tri = np.full(len(xy), -1, dtype=np.int32)
    tri[inside] = view.tri[row[inside], col[inside]]
    bary = np.zeros((len(xy), 3), dtype=np.float32)
    ok = tri >= 0
    if not ok.any():
        return tri, bary
    v = view.faces[tri[ok]]  # (N, 3)
    used = np.unique(v)  # project each needed vertex once
    slot = np.zeros(len(view.points), dtype=np.int64)
    slot[used] = np.arange(len(used))
    pix = view.camera.project(view.points[used])[slot[v]]  # (N, 3, 2)
    z = view.camera.depth(view.points[used])[slot[v]]  # (N, 3)
    e1, e2 = pix[:, 1] - pix[:, 0], pix[:, 2] - pix[:, 0]
    d = xy[ok] - pix[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    area = np.where(np.abs(area) > 1e-12, area, 1e-12)
    b1 = (e2[:, 1] * d[:, 0] - e2[:, 0] * d[:, 1]) / area
    b2 = (-e1[:, 1] * d[:, 0] + e1[:, 0] * d[:, 1]) / area
    b = np.clip(np.stack([1 - b1 - b2, b1, b2], 1), 0.0, None)
    b /= np.maximum(b.sum(1, keepdims=True), 1e-12)
    q = b / z  # perspective correction
    bary[ok] = q / q.sum(1, keepdims=True)
    return tri, bary


def interpolate(view: View, attribute: np.ndarray, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Per-vertex `attribute` (V, ...) interpolated at (tri, bary) queries; zeros where tri < 0."""
    attribute = np.asarray(attribute)
    out = np.zeros((len(tri), *attribute.shape[1:]), dtype=np.float64)
    ok = tri >= 0
    a = attribute[view.faces[tri[ok]]]  # (N, 3, ...)
    b = bary[ok].reshape(bary[ok].shape + (1,) * (a.ndim - 2))
    out[ok] = (a * b).sum(1)
    return out


def skin_at(
    view: View, skin: Skin, tri: np.ndarray, bary: np.ndarray, max_influences: int = 4
) -> Skin:
    """Skin weights at (tri, bary) queries from the triangle's three vertices' influences.

    The blended weights of the three vertices (bary-weighted, duplicates summed) are cut to
    the top `max_influences`, sorted descending and renormalised to sum 1 (float32). Queries
    with tri < 0 get all-zero weights. Returns a `Skin` with one row per query.
    """
    tri = np.asarray(tri)
    n = len(tri)
    k = max_influences
    idx_out = np.zeros((n, k), dtype=np.int32)
    w_out = np.zeros((n, k), dtype=np.float32)
    ok = np.flatnonzero(tri >= 0)
    if len(ok) == 0:
        return Skin(idx_out, w_out)
    joint_count = int(skin.indices.max()) + 1
    kk = min(k, joint_count)
    bary = np.asarray(bary, dtype=np.float32)
    # Bounded chunks of a dense (queries × joints) table: never a per-pixel image of all joints.
    step = max(1, (1 << 22) // joint_count)
    for a in range(0, len(ok), step):
        q = ok[a : a + step]
        verts = view.faces[tri[q]]  # (c, 3)
        joints = skin.indices[verts].reshape(len(q), -1)  # (c, 3K')
        weights = (skin.weights[verts] * bary[q][:, :, None]).reshape(len(q), -1)
        # Duplicates summed in input order, like np.add.at, but much faster.
        flat = (np.arange(len(q))[:, None] * joint_count + joints).reshape(-1)
        dense = np.bincount(
            flat, weights=weights.reshape(-1).astype(np.float64), minlength=len(q) * joint_count
        ).reshape(len(q), joint_count)
        order = np.argsort(-dense, axis=1, kind="stable")[:, :kk]  # ties: lower joint first
        top = np.take_along_axis(dense, order, 1)
        idx_out[q, :kk] = order
        w_out[q, :kk] = top
    total = w_out.sum(1, keepdims=True)
    w_out = np.where(total > 0, w_out / np.maximum(total, 1e-30), 0.0).astype(np.float32)
    idx_out[w_out == 0] = 0
    return Skin(idx_out, w_out)


def skin_at_pixels(
    view: View, skin: Skin, rows: np.ndarray, cols: np.ndarray, max_influences: int = 4
) -> Skin:
    """`skin_at` for pixel centres given by integer ``rows``/``cols`` of the view."""
    return skin_at(view, skin, view.tri[rows, cols], view.bary[rows, cols], max_influences)


def normal_image(normals: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB picture of a normal map (n * 0.5 + 0.5), black where n = 0."""
    valid = np.any(normals != 0, axis=-1, keepdims=True)
    img = np.where(valid, normals * 0.5 + 0.5, 0.0)
    return (np.clip(img, 0, 1) * 255).round().astype(np.uint8)
