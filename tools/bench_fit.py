"""Benchmark section `fit`: `fit_body` on synthetic photos at 512, 1024 and 2048 px.

Each size renders the template in a walking stride through a known camera
(`make_synthetic`), then times the whole fit (keypoints, shape, silhouette) warm, best of
`REPEATS` runs (the machine is shared; the fit is deterministic, so every run does the same
work). Reports wall and CPU seconds, the evaluations each stage used, the keypoint error,
the silhouette IoU and the load average.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SIZES = (512, 1024, 2048)
REPEATS = 3


def run() -> dict:
    import make_synthetic as ms

    from exporter.body.fit import fit_body
    from exporter.body.macros import ShapeParams
    from exporter.body.template import load_template

    load_template()
    out: dict = {"load_average_before": [round(x, 2) for x in os.getloadavg()]}
    warm = False
    for side in SIZES:
        size = (side * 2 // 3, side)
        s = ms.synthetic("walk", ShapeParams(weight=0.6, gender=0.7), size, yaw_deg=8.0)
        subject = ms.subject_of(s)
        if not warm:  # first call pays imports and caches
            fit_body(subject)
            warm = True
        wall, cpu = [], []
        for _ in range(REPEATS):
            t, c = time.perf_counter(), time.process_time()
            fit = fit_body(subject)
            cpu.append(time.process_time() - c)
            wall.append(time.perf_counter() - t)
        r = fit.residuals
        out[f"{side}px"] = {
            "image": f"{size[0]}x{size[1]}",
            "seconds": round(min(wall), 3),  # best of REPEATS
            "median_seconds": round(sorted(wall)[len(wall) // 2], 3),
            "cpu_seconds": round(min(cpu), 3),  # all threads; near `seconds` on an idle machine
            "mean_percent_height": round(r["mean_percent_height"], 3),
            "silhouette_iou": round(r["silhouette_iou"], 3),
            "evaluations": {k: v["evaluations"] for k, v in r["stages"].items()},
        }
    out["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
