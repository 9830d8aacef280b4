"""Shaded debug renders of a mesh (preview contact sheet, debug pictures), on the maps rasterizer.

Main entry::

    shaded(points, faces, view="front", size=512, colors=None, uvs=None, texture=None,
           camera=None, background=(255, 255, 255)) -> (H, W, 3) uint8 RGB

* ``view``: ``"front"`` (looking at the character's face, from +Z towards -Z), ``"back"``
  (from -Z), ``"side"`` (from +X, i.e. the character's left side), ``"right"`` (from -X), or a
  yaw angle in degrees about +Y (0 = front, 90 = side, 180 = back). Orthographic, framed on the
  mesh's bounding box with a 5 % margin, +Y up in the image. ``fov_deg`` (e.g. 30) makes it a
  perspective view from the same direction instead, framed the same way.
* ``camera``: a `PhotoCamera` to render a perspective view through instead (e.g. the photo's
  camera, for overlays); then ``view`` and ``size`` are ignored (the image is the camera's).
* ``colors``: per-vertex RGB (V, 3) in [0, 1] float or uint8; ``uvs`` (V, 2) in [0, 1] with v
  up plus ``texture`` (H, W, 3) uint8 RGB, row 0 = top; otherwise a light grey.
* Lighting: Lambert with a key light from the upper left front of the view plus a headlight
  and ambient; two-sided (back faces are lit as front faces), smooth vertex normals, taken
  over vertices at one position (a mesh split at UV chart seams shades smoothly across them,
  as engines shade it with its own normals, instead of showing a crease line there).

Returns RGB (convert with ``[..., ::-1]`` for ``cv2.imwrite``).
"""

from __future__ import annotations

import numpy as np

from exporter.character import PhotoCamera
from exporter.geometry import bounds, vertex_normals
from exporter.maps.raster import Raster, rasterize, rasterize_screen
from exporter.sampling import sample_bilinear

_VIEWS = {"front": 0.0, "side": 90.0, "left": 90.0, "back": 180.0, "right": -90.0}


def view_rotation(view: str | float) -> np.ndarray:
    """(3, 3) rotation taking world coordinates to the view frame (x right, y up, z to viewer)."""
    if isinstance(view, str):
        if view not in _VIEWS:
            raise ValueError(f"unknown view {view!r}; use one of {sorted(_VIEWS)} or a yaw angle")
        yaw = _VIEWS[view]
    else:
        yaw = float(view)
    a = np.radians(yaw)
    c, s = np.cos(a), np.sin(a)
    # A viewer at yaw a sits at direction (sin a, 0, cos a); rotate that direction onto +Z.
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def rasterize_view(
    points: np.ndarray,
    faces: np.ndarray,
    view: str | float = "front",
    size: int | tuple = 512,
    closed: bool = False,
) -> tuple[Raster, np.ndarray]:
    """Orthographic raster of the mesh from `view`, framed on its bounds; returns (raster, R).

    ``closed=True``: the mesh is closed with outward faces, so faces turned away from the
    viewer are culled (as `exporter.maps.raster.rasterize` does).
    """
    w, h = (size, size) if np.isscalar(size) else (int(size[0]), int(size[1]))
    rot = view_rotation(view)
    q = np.asarray(points, dtype=np.float64) @ rot.T
    lo, hi = bounds(q)
    extent = max((hi[0] - lo[0]) / w, (hi[1] - lo[1]) / h, 1e-12) * 1.05
    centre = (lo + hi) / 2
    xy = np.stack(
        [(q[:, 0] - centre[0]) / extent + w / 2, (centre[1] - q[:, 1]) / extent + h / 2], 1
    )
    draw = None
    if closed:
        f = np.asarray(faces, dtype=np.int64)
        a, b, c = q[f[:, 0]], q[f[:, 1]], q[f[:, 2]]
        draw = np.cross(b - a, c - a)[:, 2] > 0  # facing the viewer at +Z
    return rasterize_screen(xy, hi[2] - q[:, 2], faces, w, h, perspective=False, draw=draw), rot


def view_camera(
    points: np.ndarray, view: str | float = "front", size: int | tuple = 512, fov_deg: float = 30.0
) -> PhotoCamera:
    """A perspective `PhotoCamera` looking at the mesh from `view`, framing its bounds."""
    w, h = (size, size) if np.isscalar(size) else (int(size[0]), int(size[1]))
    rot = view_rotation(view)
    q = np.asarray(points, dtype=np.float64) @ rot.T
    lo, hi = bounds(q)
    centre = (lo + hi) / 2
    tan_half = np.tan(np.radians(fov_deg) / 2)
    half = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 * h / w, 1e-9) * 1.05
    dist = half / tan_half + (hi[2] - lo[2]) / 2
    m = np.eye(4)
    m[:3, :3] = rot.T  # camera axes (view frame) in world
    m[:3, 3] = rot.T @ (centre + np.array([0.0, 0.0, dist]))
    return PhotoCamera(w, h, (h / 2) / tan_half, (w / 2, h / 2), m)


def shaded(
    points: np.ndarray,
    faces: np.ndarray,
    *,
    view: str | float = "front",
    size: int | tuple[int, int] = 512,
    colors: np.ndarray | None = None,
    uvs: np.ndarray | None = None,
    texture: np.ndarray | None = None,
    camera: PhotoCamera | None = None,
    fov_deg: float | None = None,
    background: tuple[int, int, int] = (255, 255, 255),
    closed: bool = False,
) -> np.ndarray:
    """A Lambert-shaded RGB uint8 render of the mesh (see the module docstring).

    ``closed=True`` declares the mesh closed with outward faces: back faces are culled.
    """
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if camera is None and fov_deg is not None:
        camera = view_camera(points, view, size, fov_deg)
    if camera is not None:
        raster = rasterize(points, faces, camera, closed=closed)
        rot = np.linalg.inv(camera.world_from_camera)[:3, :3]
    else:
        raster, rot = rasterize_view(points, faces, view, size, closed=closed)
    h, w = raster.tri.shape
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = np.asarray(background, dtype=np.float32) / 255.0
    m = raster.mask
    if not m.any():
        return (img * 255).round().astype(np.uint8)
    tri = faces[raster.tri[m]]  # (N, 3) vertex ids
    b = raster.bary[m][:, :, None]  # (N, 3, 1)
    n = _interpolated(_welded_normals(points, faces), tri, b) @ rot.T  # view-frame normals
    length = np.sqrt(n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1] + n[:, 2] * n[:, 2])  # norm's sums
    n /= np.maximum(length, 1e-12)[:, None]
    key = np.array([-0.4, 0.6, 0.7])
    key /= np.linalg.norm(key)
    light = 0.25 + 0.55 * np.abs(n @ key) + 0.2 * np.abs(n[:, 2])
    if uvs is not None and texture is not None:
        uv = _interpolated(np.asarray(uvs, dtype=np.float64), tri, b)
        tex = np.asarray(texture)[..., :3]
        xy = np.stack([uv[:, 0] * tex.shape[1], (1.0 - uv[:, 1]) * tex.shape[0]], 1)
        albedo = sample_bilinear(tex, xy).astype(np.float32) / 255.0
    elif colors is not None:
        c = np.asarray(colors)
        c = c.astype(np.float32) / 255.0 if c.dtype == np.uint8 else c.astype(np.float32)
        albedo = _interpolated(c[:, :3], tri, b)
    else:
        albedo = np.full((len(tri), 3), 0.8, dtype=np.float32)
    img[m] = np.clip(albedo * light[:, None], 0.0, 1.0)
    return (img * 255).round().astype(np.uint8)


def _welded_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """`vertex_normals` with vertices at the same position merged (UV seam copies)."""
    pts = np.ascontiguousarray(points, np.float64)
    inverse, first = _same_position(pts)
    return vertex_normals(pts[first], inverse[faces])[inverse]


def _same_position(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V,) group id of each row of the contiguous float64 `pts` by exact position, and
    (G,) one row of each group.

    Groups by a 64-bit hash of the coordinates' bits (a 1-D unique, 0.2 ms for 12 k points
    against 10 ms for ``unique(axis=0)``), checked exactly; a hash collision falls back to
    the rows' bytes.
    """
    bits = pts.view(np.int64)
    key = (bits[:, 0] * 0x1E3779B97F4A7C15) ^ (bits[:, 1] * 0x42B2AE3D27D4EB4F) ^ bits[:, 2]
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    if not np.array_equal(pts[first][inverse], pts):
        rows = pts.view(np.dtype((np.void, pts.itemsize * 3))).ravel()
        _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    return inverse, first


def _interpolated(values: np.ndarray, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """``(values[tri] * bary).sum(1)`` (the same sums, in the same order) as three gathers:
    numpy's reduction over a 3-long axis takes twice as long (tools/BENCHMARKS.md)."""
    return (
        values[tri[:, 0]] * bary[:, 0]
        + values[tri[:, 1]] * bary[:, 1]
        + values[tri[:, 2]] * bary[:, 2]
    )


def grid(images: list[np.ndarray | None], columns: int, background: int = 255) -> np.ndarray:
    """Tile RGB uint8 images (any sizes) into one sheet, row-major, cells sized to the largest;
    a None leaves its cell empty."""
    shown = [i for i in images if i is not None]
    if not shown:
        raise ValueError("grid needs at least one image")
    ch = max(i.shape[0] for i in shown)
    cw = max(i.shape[1] for i in shown)
    rows = -(-len(images) // columns)
    sheet = np.full((rows * ch, columns * cw, 3), background, dtype=np.uint8)
    for k, im in enumerate(images):
        if im is None:
            continue
        r, c = divmod(k, columns)
        im3 = np.repeat(im[..., None], 3, 2) if im.ndim == 2 else im[..., :3]
        sheet[r * ch : r * ch + im.shape[0], c * cw : c * cw + im.shape[1]] = im3
    return sheet
