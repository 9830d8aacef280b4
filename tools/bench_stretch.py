"""Benchmark section `stretch`: the edge-stretch metric of the template character.

The default-shaped template body with the four built-in clips, written as .usda and .usdz;
`measure_stretch` (24 UsdSkel skinnings per clip) is timed on each, best and median of
`repeat` runs, wall-clock seconds, and the per-clip numbers are reported (the template's own
figure, the floor a photo character is compared with: about 4 cm, in jump).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path


def run(repeat: int = 3) -> dict:
    from exporter.motion.procedural import BUILTIN_CLIPS
    from exporter.pipeline import template_character
    from exporter.usd import write_character
    from exporter.usd.stretch import measure_stretch

    character = template_character(tuple(BUILTIN_CLIPS))
    out: dict = {"vertices": len(character.mesh.points), "clips": len(character.clips)}
    with tempfile.TemporaryDirectory(prefix="wakeup-bench-stretch-") as tmp:
        for ext in (".usda", ".usdz"):
            path = write_character(character, Path(tmp) / f"template{ext}")
            times = []
            for _ in range(repeat):
                t = time.perf_counter()
                report = measure_stretch(path)
                times.append(time.perf_counter() - t)
            out[f"measure{ext}"] = {
                "best_s": round(min(times), 4),
                "median_s": round(statistics.median(times), 4),
            }
    out["stretch"] = {
        c.clip: {"max_edge_elongation_cm": round(c.max_edge_elongation_cm, 2),
                 "edges_over_5cm": c.edges_over_5cm}
        for c in report.clips
    }  # fmt: skip
    return out
