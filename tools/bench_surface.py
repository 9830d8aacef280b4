"""Benchmark section `surface`: integration + meshing + decimation at working resolution.

Inputs are exact front/back maps of the MakeHuman template (rendered with `exporter.maps`)
at the working resolution (person 512 px tall, `exporter.surface.working`), with skin
weights looked up on demand; and the analytic ellipsoid person of
`exporter.surface.synthetic`. Reported: best and median seconds of `build_surface` over
repeats, its per-step split, mask pixels, dense and final triangle counts, the triangles'
smallest angles; and the same without the interior 2x2 pre-merge (``premerge=False``).
"""

from __future__ import annotations

import statistics
import time

import numpy as np


def _time(fn, repeat: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times), out


def _template_sides():
    from exporter.body.template import load_template
    from exporter.maps import depth_map, normal_map, render, skin_at_pixels
    from exporter.surface import SideInput
    from exporter.surface.synthetic import look_camera
    from exporter.surface.working import working_frame

    template = load_template()
    body = template.shape()
    photo_cam = look_camera((0.0, 0.9, 4.0), (0.0, 0.9, 0.0), 1400, 2000, 3500.0)
    full = render(body.points, template.faces, photo_cam, "front")
    cam = working_frame(full.mask, photo_cam).camera
    sides = []
    for side in ("front", "back"):
        view = render(body.points, template.faces, cam, side)

        def lookup(xy, view=view):
            c = np.clip(np.floor(xy[:, 0]).astype(int), 0, view.shape[1] - 1)
            r = np.clip(np.floor(xy[:, 1]).astype(int), 0, view.shape[0] - 1)
            s = skin_at_pixels(view, body.skin, r, c)
            return s.indices, s.weights

        labels = np.full(view.shape, -1, np.int16)
        sides.append(SideInput(view.mask, normal_map(view), depth_map(view), lookup, labels, cam))
    return sides[0], sides[1], cam


def _ellipsoid_sides():
    from exporter.surface import PixelSkin, SideInput
    from exporter.surface.synthetic import look_camera, person_ellipsoids, render_ellipsoids

    cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 300, 560, 1250.0)
    h, w = cam.height, cam.width
    skin = PixelSkin(np.zeros((h, w, 4), np.int32), np.full((h, w, 4), 0.25, np.float32))
    out = []
    for side in ("front", "back"):
        v = render_ellipsoids(person_ellipsoids(), cam, side)
        out.append(SideInput(v.mask, v.normals, v.depth, skin, v.labels))
    return out[0], out[1], cam


def _min_angles_deg(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smallest corner angle of every triangle, degrees."""
    p = points[faces].astype(np.float64)  # (F, 3, 3)
    out = np.full(len(faces), 180.0)
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-30
        )
        out = np.minimum(out, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return out


def _mesh_quality(mesh) -> dict:
    ang = _min_angles_deg(mesh.points, mesh.faces)
    return {
        "triangles": len(mesh.faces),
        "vertices": len(mesh.points),
        "min_angle_mean_deg": round(float(ang.mean()), 2),
        "triangles_under_10deg": int((ang < 10).sum()),
    }


def run() -> dict:
    from exporter.surface import build_surface

    results = {}
    for name, make in (("template_512px", _template_sides), ("ellipsoids_512px", _ellipsoid_sides)):
        front, back, cam = make()
        steps: dict = {}
        build_surface(front, back, cam, timings=steps)  # warm-up (imports, caches)
        best, median, mesh = _time(lambda f=front, b=back, c=cam: build_surface(f, b, c), 3)
        steps = {}
        build_surface(front, back, cam, timings=steps)
        plain_best, _, plain = _time(
            lambda f=front, b=back, c=cam: build_surface(f, b, c, premerge=False), 3
        )
        results[name] = {
            "mask_pixels": int(front.mask.sum()),
            "image": [cam.width, cam.height],
            "dense_triangles_approx": int(4 * mesh.domain.sum()),  # 2 per cell per side
            **_mesh_quality(mesh),
            "build_surface_s_best": round(best, 4),
            "build_surface_s_median": round(median, 4),
            "steps_s": {k: round(v, 4) for k, v in steps.items()},
            # Without the 2x2 interior pre-merge before the quadric decimation.
            "no_premerge": {"build_surface_s_best": round(plain_best, 4), **_mesh_quality(plain)},
        }
    return results


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
