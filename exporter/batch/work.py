"""What a worker does with one item, the same for every engine: build a photo into its
folder or validate an asset, and return its row for `batch.jsonl`. Never raises for anything
the item can cause; the row says what failed, where, and with which exit code.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import resource
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from exporter.errors import WakeupError
from exporter.progress import Progress

#: The file in each built item's folder that records its key and row (for resuming).
RECORD = "item.json"
EXIT_INTERNAL = 70


@dataclass(frozen=True)
class BuildTask:
    """Build `photo` into `out` (the item's folder). With `collect`, build into a temporary
    folder on the worker and return the files instead (for a cluster without a shared --out)."""

    name: str
    photo: Path
    build: object  # exporter.pipeline.BuildOptions
    save: object  # exporter.output.SaveOptions
    out: Path
    key: str
    collect: bool = False


@dataclass(frozen=True)
class ValidateTask:
    """Validate one asset with the planned checks (`exporter.validate.runner`)."""

    name: str
    path: str
    checks: tuple
    options: object  # exporter.validate.runner.Options
    key: str


@dataclass
class Result:
    """A worker's answer: the row, and with `collect` the item's files (relative path -> bytes)."""

    row: dict
    files: dict[str, bytes] | None = None


def limit_threads(threads: int) -> None:
    """Let this worker's OpenCV and OpenImageIO run `threads` threads each: a pool's
    parallelism comes from its workers, and a worker that threads over every core slows its
    neighbours down. OpenBLAS keeps one thread, as in the CLI (its threads only slow this
    program's small products down; tools/BENCHMARKS.md)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import cv2
    import OpenImageIO as oiio

    cv2.setNumThreads(threads)
    oiio.attribute("threads", threads)


def warm(kind: str) -> None:
    """Load once per worker what every item needs: the template and the build modules, or
    the validator's process (with every rule loaded)."""
    if kind == "build":
        import exporter.output
        import exporter.texture  # noqa: F401
        from exporter.body.template import load_template

        load_template()
    else:
        _checker().start()


def run_task(task: BuildTask | ValidateTask) -> Result:
    """Do one item (the function every engine calls on its workers)."""
    if isinstance(task, BuildTask):
        return build_item(task)
    return validate_item(task)


def base_row(task, source: str) -> dict:
    return {"name": task.name, "source": source, "key": task.key}


def failed_row(
    name: str, key: str | None, source: str, exit_code: int, message: str, stage: str | None
) -> dict:
    """The row of an item that failed before or outside a worker (missing file, dead worker)."""
    return {
        "name": name,
        "source": source,
        "key": key,
        "status": "failed",
        "skipped": False,
        "exit_code": exit_code,
        "message": message,
        "stage": stage,
    }


@dataclass
class _Stages(Progress):
    """Silent progress that remembers the stage running, to name the one that failed."""

    mode: str = "quiet"
    current: str | None = None
    phase: str = "start"

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        self.current = name
        with super().stage(name):
            yield
        self.current = None


def build_item(task: BuildTask) -> Result:
    from exporter.fileio import remove_leftovers
    from exporter.lock import folder_lock

    t0 = time.perf_counter()
    stages = _Stages()
    row = base_row(task, str(task.photo))
    files = None
    try:
        if task.collect:
            import tempfile

            with tempfile.TemporaryDirectory(prefix="wakeup-batch-") as tmp:
                folder = Path(tmp) / task.name
                report = _build_into(task, folder, stages)
                files = {
                    str(p.relative_to(folder)): p.read_bytes()
                    for p in sorted(folder.rglob("*"))
                    if p.is_file()
                }
            row.update(_built(report, stages, t0))
        else:
            with folder_lock(task.out) as stale:
                if stale is not None:  # an earlier attempt was killed mid-item
                    remove_leftovers(task.out)
                    row["took_over_from"] = stale
                report = _build_into(task, task.out, stages)
                row.update(_built(report, stages, t0))
                write_record(task.out, row)
    except WakeupError as exc:
        row.update(_failed(exc.exit_code, str(exc), stages, t0))
    except Exception as exc:  # a bug in wakeup: the row says so, the batch goes on
        message = f"internal error: {type(exc).__name__}: {exc}"
        row.update(_failed(EXIT_INTERNAL, message, stages, t0))
    row["worker"] = worker_info()
    return Result(row, files)


def _build_into(task: BuildTask, folder: Path, stages: _Stages) -> dict:
    from exporter.output import save_build
    from exporter.pipeline import build

    stages.phase = "build"
    result = build(task.photo, task.build, stages)
    stages.phase = "save"
    return save_build(result, folder, replace(task.save, overwrite=True), stages)


def _built(report: dict, stages: _Stages, t0: float) -> dict:
    m = report["metrics"]
    stretch = m.get("stretch") or {}
    elongation = max((c["max_edge_elongation_cm"] for c in stretch.values()), default=None)
    return {
        "status": "ok",
        "skipped": False,
        "exit_code": 0,
        "message": f"{m['vertices']} vertices, silhouette IoU {m['silhouette_iou']:.3f}",
        "stage": None,
        "seconds": round(time.perf_counter() - t0, 3),
        "stages_s": dict(stages.timings),
        "metrics": {
            "silhouette_iou": m["silhouette_iou"],
            "psnr_db": (m.get("texture") or {}).get("psnr_db"),
            "max_edge_elongation_cm": elongation,
            "vertices": m["vertices"],
            "triangles": m["triangles"],
        },
        "assets": report["assets"],
        "notes": report["notes"],
    }


def _failed(code: int, message: str, stages: _Stages, t0: float) -> dict:
    return {
        "status": "failed",
        "skipped": False,
        "exit_code": code,
        "message": message.splitlines()[0] if message else "",
        "stage": stages.current or stages.phase,
        "seconds": round(time.perf_counter() - t0, 3),
        "stages_s": dict(stages.timings),
    }


def write_record(folder: Path, row: dict) -> None:
    """`item.json` in a built item's folder: its key and row (atomically: a rerun trusts it)."""
    tmp = folder / f".{RECORD}.{os.getpid()}"
    tmp.write_text(json.dumps({"key": row["key"], "row": row}, indent=1) + "\n")
    os.replace(tmp, folder / RECORD)


def read_record(folder: Path) -> dict | None:
    try:
        return json.loads((folder / RECORD).read_text())
    except (OSError, ValueError):
        return None


def worker_info() -> dict:
    """Where the item ran, and that worker's peak memory so far (MB)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"pid": os.getpid(), "host": socket.gethostname(), "peak_rss_mb": round(peak, 1)}


@functools.cache
def _checker():
    """This worker's validator process, started on first use and kept for the next assets."""
    from exporter.validate.runner import Checker

    return Checker()


def validate_item(task: ValidateTask) -> Result:
    """One asset through the validator's own worker process (with its time limit and crash
    handling), so the result is the one `wakeup validate` gives."""
    from exporter.validate.model import Severity

    t0 = time.perf_counter()
    row = base_row(task, task.path)
    asset = _checker().check(task.path, list(task.checks), task.options)
    worst = Severity.WARNING if task.options.strict else Severity.ERROR
    first = next((i for i in asset.issues if i.severity >= worst), None)
    failed = asset.failed(task.options.strict)
    row.update(
        {
            "status": "failed" if failed else "ok",
            "skipped": False,
            "exit_code": 2 if asset.io_error else int(failed),
            "message": asset.io_error or (f"{first.rule}: {first.message}" if first else "passed"),
            "stage": "read" if asset.io_error else ("validate" if failed else None),
            "seconds": round(time.perf_counter() - t0, 3),
            "profiles": dict(asset.profiles),
            "errors": sum(i.severity == Severity.ERROR for i in asset.issues),
            "warnings": sum(i.severity == Severity.WARNING for i in asset.issues),
            "asset": asset.to_dict(),
            "worker": worker_info(),
        }
    )
    return Result(row)
