"""Benchmark section `texture`: projection, inpainting, packing and baking times.

Scene: the analytic ellipsoid person of `exporter.surface.synthetic`, meshed by the surface
room at the working resolution (20k triangles), photographed at 1024 and 2048 px tall with a
procedural albedo (noise + stripes), textured into a 2048 px atlas (mirror back). One untimed
run on a 256 px atlas first pays the first-call costs (lazy imports, library set-up), as the
build benchmark does; then `REPEATS` timed runs per size. The load average is reported since
the machine may be shared.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


#: Timed runs per photo size: the fastest is reported (with the median and every run), since
#: machine noise only ever adds time.
REPEATS = 3


def _scene(photo_px: int):
    from exporter.surface import PixelSkin, SideInput, build_surface
    from exporter.surface.synthetic import look_camera, person_ellipsoids, render_ellipsoids

    ells = person_ellipsoids()
    work = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 300, 560, 1240.0)
    fv = render_ellipsoids(ells, work, "front")
    bv = render_ellipsoids(ells, work, "back")
    h, w = work.height, work.width
    skin = PixelSkin(np.zeros((h, w, 1), np.int32), np.ones((h, w, 1), np.float32))
    surface = build_surface(
        SideInput(fv.mask, fv.normals, fv.depth, skin, fv.labels),
        SideInput(bv.mask, bv.normals, bv.depth, skin, bv.labels),
        work,
        triangles=20_000,
    )
    k = photo_px / work.height
    cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), round(w * k), photo_px, 1240.0 * k)
    pv = render_ellipsoids(ells, cam, "front")
    rng = np.random.default_rng(0)
    noise = cv2.GaussianBlur(rng.integers(0, 255, (cam.height, cam.width, 3), np.uint8), (0, 0), 3)
    yy = np.arange(cam.height)[:, None, None]
    stripes = (np.sin(yy * 0.2) > 0) * 80
    img = np.clip(noise.astype(int) + stripes, 0, 255).astype(np.uint8)
    img[~pv.mask] = (90, 160, 90)
    return surface, img, pv.mask, cam, work


def run() -> dict:
    from exporter.texture import texture_mesh

    out: dict = {}
    scenes = {px: _scene(px) for px in (1024, 2048)}
    texture_mesh(*scenes[1024], size=256)  # warm-up, untimed
    for px, (surface, image, mask, cam, work) in scenes.items():
        runs = []
        for _ in range(REPEATS):
            t = time.perf_counter()
            tx = texture_mesh(surface, image, mask, cam, work, size=2048)
            runs.append((time.perf_counter() - t, tx.metrics))
        total, m = min(runs, key=lambda r: r[0])
        out[f"photo_{px}"] = {
            "triangles": len(tx.mesh.faces),
            "projection_s": m["projection_s"],
            "inpainting_s": m["inpainting_s"],
            "blending_s": m["blending_s"],
            "packing_s": m["packing_s"],
            "baking_s": round(m["bake_colour_s"] + m["bake_normals_s"], 4),
            "background_s": m["background_s"],
            "texture_s": round(total, 3),
            "texture_s_runs": [round(r[0], 3) for r in runs],
            "texture_s_median": round(statistics.median(r[0] for r in runs), 3),
            "utilisation": m["utilisation"],
            "psnr_db": m["psnr_db"],
        }
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
