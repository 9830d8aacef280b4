"""Benchmark section `build`: the whole `wakeup build` of the shipped sample at 512, 1024 and
2048 px (photo long side), per-stage times and peak memory.

Each size runs in a fresh subprocess (peak memory is the process's `ru_maxrss`, which counts
numpy's and the C++ libraries' allocations, unlike tracemalloc). The subprocess first builds
once at 512 px to pay imports and caches (template, validators), then times builds of the
resized sample with the `wakeup build` defaults (annotations and mask given, so no detector):
`build()` stage by stage and `save_build()` (export, validation, preview), `REPEATS` times,
reporting the fastest build with the median beside it. Reports wall and CPU seconds and the
load average, since the machine may be shared.

`cold` is what a user waits for: whole `wakeup build` processes on the 1024 px sample (usdz,
usda, glb, preview, report, validated) beside whole `wakeup template` processes (the same
imports and USD export, no photo work), run in turns, and the ratio build / template of their
fastest runs, which machine load mostly cancels.

``uv run python tools/bench_build.py [--profile SIZE | --cold [SIZE | WxH]]``: JSON, or a
cProfile of one build, or only the cold section (at another photo size: 4032 scales the
sample to a 4032 px long side, 2688 x 4032; 3024x4032 also mirrors it out to a 12 MP phone
photo's 3:4).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))
SAMPLE = REPO / "samples" / "person"
SIZES = (512, 1024, 2048)


def resized_sample(long_side: int, folder: Path, width: int = 0) -> tuple[Path, Path, Path]:
    """The sample photo, mask and keypoints scaled so the photo's long side is `long_side`;
    with `width` wider than that, the photo is mirrored out at the sides to `width` (e.g.
    3024 x 4032, a 12 MP phone photo's 3:4) and the mask padded with background."""
    import cv2

    img = cv2.imread(str(SAMPLE / "image.png"))
    mask = cv2.imread(str(SAMPLE / "mask.png"), cv2.IMREAD_GRAYSCALE)
    s = long_side / max(img.shape[:2])
    size = (round(img.shape[1] * s), round(img.shape[0] * s))
    img = cv2.resize(img, size, interpolation=cv2.INTER_CUBIC)
    mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    left = max(0, width - size[0]) // 2
    right = max(0, width - size[0]) - left
    img = cv2.copyMakeBorder(img, 0, 0, left, right, cv2.BORDER_REFLECT_101)
    mask = cv2.copyMakeBorder(mask, 0, 0, left, right, cv2.BORDER_CONSTANT, value=0)
    photo, mask_path, kp_path = folder / "image.png", folder / "mask.png", folder / "kp.json"
    cv2.imwrite(str(photo), img)
    cv2.imwrite(str(mask_path), mask)
    doc = json.loads((SAMPLE / "keypoints.json").read_text())
    for v in doc["joints"].values():
        v[0], v[1] = v[0] * s + left, v[1] * s
    kp_path.write_text(json.dumps(doc))
    return photo, mask_path, kp_path


def _build_once(long_side: int, folder: Path) -> dict:
    from exporter.output import SaveOptions, save_build
    from exporter.pipeline import BuildOptions, build
    from exporter.progress import Progress

    photo, mask, kp = resized_sample(long_side, folder)
    progress = Progress(mode="quiet")
    t, c = time.perf_counter(), time.process_time()
    result = build(photo, BuildOptions(annotations=kp, mask=mask), progress)
    t_build, c_build = time.perf_counter() - t, time.process_time() - c
    save_build(result, folder / "out", SaveOptions(), progress)
    return {
        "image": f"{result.subject.image.shape[1]}x{result.subject.image.shape[0]}",
        "seconds": round(time.perf_counter() - t, 3),
        "cpu_seconds": round(time.process_time() - c, 3),
        "build_seconds": round(t_build, 3),  # build() only: no export, validation, preview
        "build_cpu_seconds": round(c_build, 3),
        "stages_s": dict(progress.timings),
        "texture_steps_s": {k: v for k, v in result.metrics["texture"].items() if k.endswith("_s")},
        "silhouette_iou": result.metrics["silhouette_iou"],
        "vertices": result.metrics["vertices"],
    }


#: Timed builds per size: the fastest is reported (machine noise only ever adds time), with
#: the median and every run's build() seconds beside it.
REPEATS = 3


def one(long_side: int, repeats: int = REPEATS) -> dict:
    """Warm up, then time `repeats` builds at `long_side` (meant for a fresh process)."""
    import resource
    import statistics

    with tempfile.TemporaryDirectory() as warm:
        _build_once(512, Path(warm))
    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            runs.append(_build_once(long_side, Path(d)))
    out = min(runs, key=lambda r: r["build_seconds"])
    out["build_seconds_runs"] = [r["build_seconds"] for r in runs]
    out["build_seconds_median"] = statistics.median(out["build_seconds_runs"])
    out["seconds_median"] = statistics.median(r["seconds"] for r in runs)
    out["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return out


#: Cold processes of each command in `cold` (after one untimed run of each).
COLD_REPEATS = 3


def _wall(cmd: list[str], env: dict) -> tuple[float, float]:
    """(wall seconds, peak RSS in MB) of one process running `cmd`."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _pid, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return seconds, usage.ru_maxrss / 1024


def cold(long_side: int = 1024, repeats: int = COLD_REPEATS, width: int = 0) -> dict:
    """Wall seconds of whole `wakeup build` and `wakeup template` processes, in turns.

    One untimed run of each first, so both find the byte-code caches and the files in the OS
    page cache as an installed copy's second run does (PYTHONDONTWRITEBYTECODE is dropped).
    """
    import shutil
    import statistics

    env = _env()
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    wakeup = str(Path(sys.executable).with_name("wakeup"))
    build_s, template_s, rss = [], [], []
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        photo, mask, kp = resized_sample(long_side, folder, width)
        out, usdz = folder / "out", folder / "template.usdz"
        build = [wakeup, "build", str(photo), "--annotations", str(kp), "--mask", str(mask)]
        build += ["--out", str(out), "--overwrite", "--quiet"]
        template = [wakeup, "template", "--out", str(usdz), "--overwrite"]
        for k in range(repeats + 1):
            shutil.rmtree(out, ignore_errors=True)
            (t_build, mb), (t_template, _mb) = _wall(build, env), _wall(template, env)
            if k:
                build_s.append(round(t_build, 3))
                template_s.append(round(t_template, 3))
                rss.append(mb)
    return {
        "photo_long_side": long_side,
        "photo_width": width or None,  # None: the sample's own aspect
        "build_s": build_s,
        "template_s": template_s,
        "build_best_s": min(build_s),
        "template_best_s": min(template_s),
        "ratio_best": round(min(build_s) / min(template_s), 2),
        "ratio_median": round(statistics.median(build_s) / statistics.median(template_s), 2),
        "build_peak_rss_mb": round(max(rss), 1),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def _env() -> dict:
    return {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}


def run() -> dict:
    out: dict = {"load_average_before": [round(x, 2) for x in os.getloadavg()]}
    env = _env()
    for side in SIZES:
        proc = subprocess.run(
            [sys.executable, __file__, "--one", str(side)],
            capture_output=True,
            text=True,
            env=env,
            check=False,
        )
        if proc.returncode != 0:
            out[f"{side}px"] = {"error": proc.stderr.strip().splitlines()[-1:]}
            continue
        out[f"{side}px"] = json.loads(proc.stdout.strip().splitlines()[-1])
    out["cold"] = cold()
    out["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    out["cpus"] = len(os.sched_getaffinity(0))
    return out


def profile(long_side: int, top: int = 40) -> None:
    """cProfile of one warm build + save at `long_side`, top functions by own time."""
    import cProfile
    import pstats

    with tempfile.TemporaryDirectory() as warm:
        _build_once(512, Path(warm))
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as d:
        prof.enable()
        _build_once(long_side, Path(d))
        prof.disable()
    stats = pstats.Stats(prof, stream=sys.stdout)
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)


def _size(text: str) -> tuple[int, int]:
    """'1024' -> (1024, 0); '3024x4032' -> (4032, 3024): long side and width."""
    w, _, h = text.rpartition("x")
    try:
        return int(h), int(w or 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not SIZE or WxH") from None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--profile", type=int, metavar="SIZE", help="cProfile one build")
    mode.add_argument(
        "--cold",
        type=_size,
        nargs="?",
        const=(1024, 0),
        metavar="SIZE|WxH",
        help="only cold build vs template processes (default 1024)",
    )
    mode.add_argument("--one", type=int, help=argparse.SUPPRESS)  # one size, in a subprocess
    args = parser.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if args.one is not None:
        print(json.dumps(one(args.one)))
    elif args.profile is not None:
        profile(args.profile)
    elif args.cold is not None:
        print(json.dumps(cold(args.cold[0], width=args.cold[1]), indent=1))
    else:
        print(json.dumps(run(), indent=1))


if __name__ == "__main__":
    main()
