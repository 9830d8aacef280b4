"""Benchmark section `maps`: the z-buffer rasterizer at 512/1024/2048 px vs a per-triangle loop.

Uses the real template body when `exporter.body.template` is importable, otherwise a
synthetic ~26k-triangle body-sized mesh (ellipsoid torso + capsule limbs) so the numbers
exist before the template lands.
"""

from __future__ import annotations

import time

import numpy as np


def _mesh() -> tuple[np.ndarray, np.ndarray, str]:
    try:
        from exporter.body.template import load_template

        body = load_template().shape()
        return np.asarray(body.points), np.asarray(body.faces), "template"
    except Exception:  # the template room may not exist yet
        import trimesh

        parts = [
            (trimesh.creation.icosphere(subdivisions=5), (0.17, 0.35, 0.11), (0.0, 1.15, 0.0)),
            (trimesh.creation.icosphere(subdivisions=3), (0.1, 0.12, 0.1), (0.0, 1.62, 0.0)),
        ]
        pts, faces, n = [], [], 0
        for m, scale, off in parts:
            pts.append(m.vertices * scale + off)
            faces.append(m.faces + n)
            n += len(m.vertices)
        for x in (-0.1, 0.1, -0.25, 0.25):
            c = trimesh.creation.capsule(height=0.7, radius=0.06, count=[24, 24])
            v = c.vertices.copy()
            v[:, [1, 2]] = v[:, [2, 1]]
            pts.append(v + np.array([x, 0.4 if abs(x) < 0.2 else 1.1, 0.0]))
            faces.append(c.faces + n)
            n += len(v)
        return np.vstack(pts), np.vstack(faces), "synthetic"


def _camera(points: np.ndarray, size: int):
    from exporter.character import PhotoCamera

    lo, hi = points.min(0), points.max(0)
    centre = (lo + hi) / 2
    dist = 4.0
    focal = 0.9 * size * dist / (hi[1] - lo[1])
    m = np.eye(4)
    m[:3, 3] = [centre[0], centre[1], dist]
    return PhotoCamera(size, size, focal, (size / 2, size / 2), m)


def _best(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def run() -> dict:
    from exporter.maps.raster import rasterize, rasterize_reference

    points, faces, source = _mesh()
    out: dict = {"mesh": source, "triangles": len(faces)}
    for size in (512, 1024, 2048):
        cam = _camera(points, size)
        r = rasterize(points, faces, cam)
        out[f"raster_{size}_s"] = round(_best(lambda cam=cam: rasterize(points, faces, cam)), 4)
        out[f"raster_back_{size}_s"] = round(
            _best(lambda cam=cam: rasterize(points, faces, cam, farthest=True)), 4
        )
        out[f"coverage_{size}"] = round(float(r.mask.mean()), 4)
    cam = _camera(points, 1024)
    xy, z = cam.project(points), cam.depth(points)
    t = _best(lambda: rasterize_reference(xy, z, faces, 1024, 1024), repeat=1)
    out["baseline_loop_1024_s"] = round(t, 4)
    out["speedup_1024"] = round(t / out["raster_1024_s"], 1)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
