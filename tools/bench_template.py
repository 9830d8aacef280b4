"""Benchmark section `template`: cold/warm template load, shape() and skinning times.

Cold = the first load of the shipped package data in this process (memory-mapped .npy files,
macro-target decoding, Template construction; the files may already sit in the OS page
cache); warm = later loads (best and median of 5). The `load_template` memo is bypassed.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np


def _best_and_median(fn, repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times)


def run() -> dict:
    import bench_usd

    from exporter.body import assets
    from exporter.body.macros import ShapeParams
    from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
    from exporter.body.template import Template

    t = time.perf_counter()
    template = Template(assets.load_assets())
    cold = time.perf_counter() - t
    warm_best, warm_median = _best_and_median(lambda: Template(assets.load_assets()), repeat=5)
    data_bytes = sum(p.stat().st_size for p in assets.DATA_DIR.iterdir())

    params = ShapeParams(gender=0.3, age=0.6, muscle=0.7, weight=0.4, height=0.55, proportions=0.8)
    shape_best, shape_median = _best_and_median(lambda: template.shape(params), repeat=20)
    body = template.shape(params, max_influences=4)
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_rotvec(rng.normal(scale=0.3, size=(len(body.names), 3))).as_matrix()

    def pose_and_skin():
        world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
        return skin_points(body.points, body.skin, body.rest_world, world)

    skin_best, skin_median = _best_and_median(pose_and_skin, repeat=20)
    return {
        "cold_load_s": round(cold, 4),
        "warm_load_s": {"best": round(warm_best, 4), "median": round(warm_median, 4)},
        "shape_s": {"best": round(shape_best, 5), "median": round(shape_median, 5)},
        "pose_skin_k4_s": {"best": round(skin_best, 5), "median": round(skin_median, 5)},
        "data_mb": round(data_bytes / 1e6, 1),
        "vertices": int(body.points.shape[0]),
        "faces": int(body.faces.shape[0]),
        "joints": len(body.names),
        # the template character with its built-in clips, written as .usda/.usdc/.usdz
        "export": bench_usd.run(),
    }


if __name__ == "__main__":
    import json
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    print(json.dumps(run(), indent=2))
