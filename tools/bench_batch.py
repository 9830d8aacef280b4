"""Benchmark section `batch`: photos per minute for 12 photos built by `wakeup batch build`
with 1 and 2 local workers and with a local Ray cluster, beside 12 separate `wakeup build`
processes (one after the other, as a shell loop runs them), in the same run; each worker's
peak memory; and `wakeup batch validate` on the validator's fixture corpus beside
`wakeup validate --jobs 2`.

The 12 photos are four shipped ones (the sample and three from tests/data), three times each
under different names. Every command runs as its own process, so the times include what a
user waits for: imports, template loading, Ray's start. `BENCH_BATCH_OPTIONS` (build
options, e.g. "--texture-size 256 --no-validate") changes the per-photo work; the default is
`wakeup build`'s own defaults.

``uv run python tools/bench_batch.py``: the JSON of the section.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PHOTOS = [
    ROOT / "samples" / "person",
    ROOT / "tests" / "data" / "photos" / "pixabay_woman_standing_render",
    ROOT / "tests" / "data" / "photos" / "coco_000000000785_skier",
    ROOT / "tests" / "data" / "photos" / "pifu_ryota",
]
REPEATS = 3  # 4 photos x 3 = 12 items
WAKEUP = [sys.executable, "-c", "import sys; from exporter.cli import main; sys.exit(main())"]


def _env() -> dict:
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def manifest(folder: Path) -> Path:
    """A JSONL manifest of the 12 items (each photo with its side files)."""
    from exporter.batch.items import expand_sources

    rows = []
    for k in range(REPEATS):
        for src in expand_sources([str(p) for p in PHOTOS]):
            rows.append({"photo": str(src.photo), "name": f"{src.name}-{k}", **src.fields})
    path = folder / "photos.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def _rows(out: Path) -> list[dict]:
    from exporter.batch.report import ROWS, read_rows

    return read_rows(out / ROWS)


def _tree_rss_mb(root: int) -> float:
    """Resident memory of `root` and all its descendants now (MB), from /proc."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            parents[int(stat.parent.name)] = int(fields[1])
        except (OSError, IndexError, ValueError):
            continue
    tree, grew = {root}, True
    while grew:
        more = {p for p, pp in parents.items() if pp in tree} - tree
        tree |= more
        grew = bool(more)
    total = 0.0
    for pid in tree:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) / 1024
        except OSError:
            continue
    return total


def timed(cmd: list[str]) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run `cmd`; (result, wall seconds, peak resident memory of its process tree in MB,
    sampled every 0.5 s)."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, _tree_rss_mb(proc.pid))
        time.sleep(0.5)
    out, err = proc.communicate()
    seconds = time.perf_counter() - t
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err), seconds, peak


def batch_run(items: Path, out: Path, options: list[str], engine: list[str]) -> dict:
    cmd = [*WAKEUP, "batch", "build", str(items), "--out", str(out), "--quiet", *engine]
    proc, seconds, tree_peak = timed([*cmd, *options])
    rows = _rows(out)
    ok = sum(r["status"] == "ok" for r in rows)
    peaks = [r["worker"]["peak_rss_mb"] for r in rows if r.get("worker")]
    return {
        "exit_code": proc.returncode,
        "built": ok,
        "seconds": round(seconds, 2),
        "photos_per_minute": round(60 * ok / seconds, 2),
        "mean_item_seconds": round(sum(r.get("seconds") or 0 for r in rows) / len(rows), 2),
        "worker_peak_rss_mb": max(peaks, default=None),
        "process_tree_peak_rss_mb": round(tree_peak, 1),
        "errors": [r["message"] for r in rows if r["status"] != "ok"][:3],
    }


def separate_processes(items: Path, out: Path, options: list[str]) -> dict:
    """Each item as its own `wakeup build` process, one after the other."""
    rows = [json.loads(line) for line in items.read_text().splitlines()]
    ok, seconds, peak = 0, 0.0, 0.0
    for r in rows:
        cmd = [*WAKEUP, "build", r["photo"], "--out", str(out / r["name"]), "--quiet"]
        for side in ("annotations", "mask"):
            if side in r:
                cmd += [f"--{side}", r[side]]
        proc, dt, tree_peak = timed([*cmd, *options])
        ok += proc.returncode == 0
        seconds += dt
        peak = max(peak, tree_peak)
    return {
        "built": ok,
        "seconds": round(seconds, 2),
        "photos_per_minute": round(60 * ok / seconds, 2),
        "process_tree_peak_rss_mb": round(peak, 1),
    }


def validate_rates(folder: Path) -> dict:
    from bench_validate import corpus

    files = corpus()
    out: dict = {"assets": len(files)}
    _, dt, peak = timed([*WAKEUP, "validate", *files, "--jobs", "2", "-f", "json", "-o",
                         str(folder / "v.json")])  # fmt: skip
    out["validate_jobs2_assets_per_second"] = round(len(files) / dt, 2)
    out["validate_jobs2_process_tree_peak_rss_mb"] = round(peak, 1)
    for workers in (1, 2):
        cmd = [*WAKEUP, "batch", "validate", *files, "--out", str(folder / f"bv{workers}")]
        _, dt, peak = timed([*cmd, "--workers", str(workers), "--quiet"])
        key = f"batch_validate_{workers}_workers"
        out[f"{key}_assets_per_second"] = round(len(files) / dt, 2)
        out[f"{key}_process_tree_peak_rss_mb"] = round(peak, 1)
        rows = _rows(folder / f"bv{workers}")
        in_worker = sum(r["seconds"] for r in rows) / max(workers, 1)
        out[f"{key}_assets_per_second_in_workers"] = round(len(files) / in_worker, 2)
    return out


def run() -> dict:
    options = shlex.split(os.environ.get("BENCH_BATCH_OPTIONS", ""))
    res: dict = {
        "photos": REPEATS * len(PHOTOS),
        "build_options": options,
        "cpus": len(os.sched_getaffinity(0)),
        "load_average_before": [round(x, 2) for x in os.getloadavg()],
    }
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as d:
        d = Path(d)
        items = manifest(d)
        res["local_1_worker"] = batch_run(items, d / "w1", options, ["--workers", "1"])
        res["local_2_workers"] = batch_run(items, d / "w2", options, ["--workers", "2"])
        res["ray_local_2_cpus"] = batch_run(
            items, d / "ray", options, ["--engine", "ray", "--workers", "2"]
        )
        res["separate_processes"] = separate_processes(items, d / "sep", options)
        sep = res["separate_processes"]["photos_per_minute"]
        for k in ("local_1_worker", "local_2_workers", "ray_local_2_cpus"):
            res[k]["speedup_vs_separate"] = round(res[k]["photos_per_minute"] / sep, 2)
        res["validate"] = validate_rates(d)
    res["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    return res


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
