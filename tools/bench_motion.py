"""Motion benchmark: BVH parse time for a long file, retarget + bake time per 1,000 frames.

The long file is made here (in a temporary folder): the CMU walk (31 joints, 120 fps) tiled
to 10,000 frames. Retarget + bake covers resampling-free retargeting onto the template rig,
pelvis/root placement and baking to local transforms; foot lock is timed separately.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

MOCAP = Path(__file__).resolve().parents[1] / "tests" / "data" / "mocap"


def _best(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def run() -> dict:
    from exporter.body.template import load_template
    from exporter.motion import MotionOptions, builtin_clip, bvh_clip
    from exporter.motion.bvh import format_bvh, read_bvh

    walk = read_bvh(MOCAP / "cmu_12_01_walk.bvh")
    frames = 10_000
    reps = -(-frames // walk.frame_count)
    big = replace(walk, motion=np.tile(walk.motion, (reps, 1))[:frames])
    skeleton = load_template().shape().skeleton()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.bvh"
        path.write_text(format_bvh(big, decimals=4))
        size_mb = path.stat().st_size / 1e6
        parse = _best(lambda: read_bvh(path))
        # Retarget + bake at the source rate (no resampling, no loop search): 10,000 frames.
        opts = MotionOptions(fps=120.0, loop="off", root="root-motion")
        bake = _best(lambda: bvh_clip(path, skeleton, opts), repeat=2)
        default = _best(lambda: bvh_clip(path, skeleton, MotionOptions()), repeat=2)
        locked = _best(lambda: bvh_clip(path, skeleton, replace(opts, foot_lock=True)), repeat=1)
    builtin = _best(lambda: [builtin_clip(n, skeleton) for n in ("run", "walk", "jump", "idle")])
    return {
        "feet": foot_report(skeleton),
        "long_file": {"frames": frames, "joints": len(walk.names), "megabytes": round(size_mb, 2)},
        "parse_s": round(parse, 4),
        "retarget_bake_s_per_1000_frames": round(max(bake - parse, 0.0) / frames * 1000, 4),
        "read_retarget_bake_s_per_1000_frames": round(bake / frames * 1000, 4),
        "default_options_whole_file_s": round(default, 3),  # 120 -> 30 fps, loop search
        "foot_lock_retarget_bake_s_per_1000_frames": round(locked / frames * 1000, 4),
        "builtin_clips_all_four_s": round(builtin, 4),
    }


def foot_report(skeleton) -> dict:
    """Foot sliding (cm per contact frame, 30 fps, with root motion) and ground penetration
    (max cm) of every shipped clip and every mocap file: source, retargeted, with --foot-lock.
    """
    from exporter.motion import (
        BUILTIN_CLIPS,
        MotionOptions,
        builtin_clip,
        bvh_clip,
        clip_foot_metrics,
        source_foot_metrics,
    )
    from exporter.motion.clips import load_source

    def short(m: dict) -> dict:
        return {
            "sliding_cm": round(m["sliding_cm_per_contact_frame"], 3),
            "penetration_max_cm": round(m["penetration_cm_max"], 2),
        }

    rm = MotionOptions(root="root-motion", loop="off")
    out: dict = {}
    for name in BUILTIN_CLIPS:
        out[name] = short(clip_foot_metrics(builtin_clip(name, skeleton, options=rm), skeleton))
    for path in sorted(MOCAP.glob("*.bvh")):
        prep = load_source(path, rm)
        j = prep.jmap.joints
        soles = {s: [j[f"foot_{s}"], j[f"ball_{s}"]] for s in "lr"}
        out[path.stem] = {
            "source": short(source_foot_metrics(prep.world.world[:, :, :3, 3], soles)),
            "retargeted": short(clip_foot_metrics(bvh_clip(path, skeleton, rm), skeleton)),
            "foot_lock": short(
                clip_foot_metrics(bvh_clip(path, skeleton, replace(rm, foot_lock=True)), skeleton)
            ),
        }
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
