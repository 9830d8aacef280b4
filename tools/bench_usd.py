"""Benchmark section `usd`: writing (and reading back) the template character.

The character is the default-shaped template body (13,380 vertices, 53 joints) with the
motion room's built-in clips when they exist, else none (the number baked is reported).
Times are the best and median of a few runs, wall clock seconds.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path


def _timed(fn, repeat: int) -> dict:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return {"best_s": round(min(times), 4), "median_s": round(statistics.median(times), 4)}


def _character():
    from exporter.body.template import load_template
    from exporter.character import Character, Material

    body = load_template().shape()
    skeleton = body.skeleton()
    try:
        from exporter.motion import BUILTIN_CLIPS, builtin_clip

        clips = tuple(builtin_clip(n, skeleton) for n in BUILTIN_CLIPS)
    except ImportError:
        clips = ()
    return Character("template", body.mesh(), body.skin, skeleton, Material(), clips)


def run(repeat: int = 3) -> dict:
    from exporter.usd import ExportOptions, read_character, write_character

    character = _character()
    out: dict = {
        "vertices": len(character.mesh.points),
        "joints": len(character.skeleton.names),
        "clips": len(character.clips),
        "frames": sum(c.frame_count for c in character.clips),
    }
    with tempfile.TemporaryDirectory(prefix="wakeup-bench-usd-") as tmp:
        for ext in (".usda", ".usdc", ".usdz"):
            path = Path(tmp) / f"template{ext}"
            opts = ExportOptions(overwrite=True)
            out[f"write{ext}"] = _timed(
                lambda p=path, o=opts: write_character(character, p, o), repeat
            )
            out[f"size{ext}_bytes"] = path.stat().st_size
            out[f"read{ext}"] = _timed(lambda p=path: read_character(p), repeat)
        z = ExportOptions(up_axis="Z", meters_per_unit=0.01, split_clips=True, overwrite=True)
        path = Path(tmp) / "unreal" / "template.usdz"
        out["write.usdz_unreal_split"] = _timed(lambda: write_character(character, path, z), repeat)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
