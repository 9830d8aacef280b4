"""Benchmark section `gltf`: writing and reading the template character as .glb."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from exporter.gltf import glb_bytes, read_glb
from exporter.pipeline import template_character


def _best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run() -> dict:
    c = template_character(("walk", "run"))
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:1024, 0:1024]
    tex = np.stack([xx / 4, yy / 4, (xx + yy) / 8], -1) + rng.normal(0, 6, (1024, 1024, 3))
    normal = np.full((1024, 1024, 3), (128, 128, 255), np.uint8)
    material = replace(c.material, base_color_texture=np.clip(tex, 0, 255).astype(np.uint8),
                       normal_texture=normal)  # fmt: skip
    c = replace(c, material=material)
    lo, hi = c.mesh.points.min(0), c.mesh.points.max(0)
    uvs = ((c.mesh.points[:, :2] - lo[:2]) / (hi[:2] - lo[:2])).astype(np.float32)
    c = replace(c, mesh=replace(c.mesh, uvs=uvs))
    data = glb_bytes(c)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.glb"
        path.write_bytes(data)
        read = _best(lambda: read_glb(path))
    return {
        "vertices": len(c.mesh.points),
        "joints": len(c.skeleton.names),
        "clip_frames": [k.frame_count for k in c.clips],
        "texture": "1024x1024 colour + normal",
        "glb_bytes": len(data),
        "write_s": round(_best(lambda: glb_bytes(c)), 4),
        "read_s": round(read, 4),
    }
