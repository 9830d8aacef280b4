"""Analytic scenes (unions of ellipsoids) rendered exactly: ground truth for surface tests.

Each pixel ray of a `PhotoCamera` is intersected with every ellipsoid; the nearest hit gives
the front view, the farthest hit the back view seen through the same camera. Depth is camera
depth, normals are outward unit normals in camera space (OpenGL axes). Used by the tests and
`tools/bench_surface.py`; nothing in the pipeline depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.character import PhotoCamera


@dataclass(frozen=True)
class Ellipsoid:
    """An axis-aligned ellipsoid in world space with a part label."""

    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    label: int = 0
    roll_deg: float = 0.0  # rotation about the world Z axis (arms and legs apart)

    def rotation(self) -> np.ndarray:
        a = np.deg2rad(self.roll_deg)
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class AnalyticView:
    """An exact rendering: mask, camera depth, camera-space normals, part label, hit points."""

    mask: np.ndarray  # (H, W) bool
    depth: np.ndarray  # (H, W) float64, NaN outside
    normals: np.ndarray  # (H, W, 3) float64 camera space, zero outside
    labels: np.ndarray  # (H, W) int16, -1 outside
    points: np.ndarray  # (H, W, 3) world hit points, NaN outside


def look_camera(
    eye: tuple[float, float, float],
    target: tuple[float, float, float],
    width: int,
    height: int,
    focal_px: float,
) -> PhotoCamera:
    """A `PhotoCamera` at `eye` looking at `target` with +Y up and a centred principal point."""
    eye_v = np.asarray(eye, float)
    fwd = np.asarray(target, float) - eye_v
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -fwd, eye_v
    return PhotoCamera(width, height, float(focal_px), (width / 2.0, height / 2.0), m)


def render_ellipsoids(
    ellipsoids: list[Ellipsoid], camera: PhotoCamera, side: str = "front"
) -> AnalyticView:
    """Ray-cast `ellipsoids` through `camera`; side "front" = nearest hit, "back" = farthest."""
    h, w = camera.height, camera.width
    xs = np.arange(w) + 0.5
    ys = np.arange(h) + 0.5
    px = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    m = camera.world_from_camera
    origin = m[:3, 3]
    dirs = camera.unproject(px, np.ones(len(px))) - origin  # depth-1 points: view dir dot = 1
    best_t = np.full(len(px), np.inf if side == "front" else -np.inf)
    best_k = np.full(len(px), -1)
    for k, e in enumerate(ellipsoids):
        c = np.asarray(e.center, float)
        r = np.asarray(e.radii, float)
        rot = e.rotation()
        # Only the pixels inside the projected bounding box of the ellipsoid.
        corners = (
            c + (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * r) @ rot.T
        )
        if np.any(camera.depth(corners) <= 0):
            sel = np.arange(len(px))
        else:
            uv = camera.project(corners)
            x0, y0 = np.floor(uv.min(0)).astype(int) - 1
            x1, y1 = np.ceil(uv.max(0)).astype(int) + 1
            if x1 < 0 or y1 < 0 or x0 >= w or y0 >= h:
                continue
            cols = np.arange(max(x0, 0), min(x1, w))
            rows = np.arange(max(y0, 0), min(y1, h))
            sel = (rows[:, None] * w + cols[None, :]).ravel()
        o = ((origin - c) @ rot) / r  # row form of R^T (x - c)
        d = (dirs[sel] @ rot) / r
        a = np.einsum("ij,ij->i", d, d)
        b = 2.0 * (d @ o)
        cc = o @ o - 1.0
        disc = b * b - 4 * a * cc
        hit = disc > 0
        sq = np.sqrt(np.where(hit, disc, 0.0))
        t = (-b - sq) / (2 * a) if side == "front" else (-b + sq) / (2 * a)
        cur = best_t[sel]
        better = hit & (t > 0) & ((t < cur) if side == "front" else (t > cur))
        best_t[sel[better]] = t[better]
        best_k[sel[better]] = k
    mask = best_k >= 0
    depth = np.where(mask, best_t, np.nan)  # direction has unit view-axis component
    pts = origin + dirs * np.where(mask, best_t, np.nan)[:, None]
    nrm = np.zeros((len(px), 3))
    labels = np.full(len(px), -1, dtype=np.int16)
    for k, e in enumerate(ellipsoids):
        sel = best_k == k
        rot = e.rotation()
        local = (pts[sel] - np.asarray(e.center)) @ rot
        g = (local / np.asarray(e.radii, float) ** 2) @ rot.T
        nrm[sel] = g / np.linalg.norm(g, axis=1, keepdims=True)
        labels[sel] = e.label
    nrm_cam = nrm @ m[:3, :3]  # world -> camera for a rotation: R^T n, row form n @ R
    return AnalyticView(
        mask=mask.reshape(h, w),
        depth=depth.reshape(h, w),
        normals=nrm_cam.reshape(h, w, 3),
        labels=labels.reshape(h, w),
        points=pts.reshape(h, w, 3),
    )


def person_ellipsoids(height: float = 1.75) -> list[Ellipsoid]:
    """A rough person facing +Z, feet at y = 0: head, torso, pelvis, arms and legs."""
    s = height / 1.75
    parts = [
        ((0.0, 1.62, 0.0), (0.09, 0.12, 0.10), 0, 0.0),  # head
        ((0.0, 1.48, 0.0), (0.05, 0.08, 0.05), 0, 0.0),  # neck
        ((0.0, 1.22, 0.0), (0.19, 0.28, 0.12), 1, 0.0),  # torso
        ((0.0, 0.95, 0.0), (0.17, 0.13, 0.11), 1, 0.0),  # pelvis
        ((-0.28, 1.12, 0.0), (0.055, 0.33, 0.06), 2, -20.0),  # arms, hanging out 20 degrees
        ((0.28, 1.12, 0.0), (0.055, 0.33, 0.06), 3, 20.0),
        ((-0.12, 0.47, 0.0), (0.08, 0.47, 0.085), 4, -4.0),  # legs
        ((0.12, 0.47, 0.0), (0.08, 0.47, 0.085), 5, 4.0),
    ]
    return [
        Ellipsoid(tuple(np.multiply(c, s)), tuple(np.multiply(r, s)), lab, roll)
        for c, r, lab, roll in parts
    ]
