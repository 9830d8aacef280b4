"""`batch/`: many photos (or assets) in one run, on this machine or a Ray cluster.

`run_batch(kind, tasks, out, ...)` takes the batch folder's lock, skips items whose outputs
exist with the same content key, runs the rest on an engine (`local` worker processes, or
`ray` tasks), writes `batch.jsonl` as items finish and `batch.junit.xml` at the end, and
returns the rows. The CLI (`wakeup batch`) turns sources and options into tasks.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from exporter.batch.report import JUNIT, ROWS, BatchProgress, RowLog, read_rows, write_junit
from exporter.batch.work import (
    BuildTask,
    Result,
    ValidateTask,
    failed_row,
    read_record,
    write_record,
)
from exporter.errors import UsageError
from exporter.lock import folder_lock, lock_path

ENGINES = ("local", "ray")
#: Peak memory per worker building with the default options (2048 px atlas, all formats,
#: validation in the worker's own process), MB, measured by `tools/bench.py batch` (a local
#: worker 1084 MB, a Ray worker 1511 MB); sets how many fit and what a Ray task asks for.
BUILD_PEAK_MB = 1500
#: The same for `batch validate` (the worker and its validator process: 925 MB for 2).
VALIDATE_PEAK_MB = 460


@dataclass
class BatchResult:
    """The rows of every item (input order), the wall time, and whether Ctrl-C cut it short."""

    rows: list[dict]
    seconds: float
    interrupted: bool = False

    @property
    def exit_code(self) -> int:
        """0 all items passed, 1 some failed, 130 interrupted."""
        if self.interrupted:
            return 130
        return 0 if all(r["status"] == "ok" for r in self.rows) else 1


def default_workers(kind: str) -> int:
    """As many workers as cores, but no more than the free memory holds at a build's peak."""
    cores = len(os.sched_getaffinity(0))
    peak = BUILD_PEAK_MB if kind == "build" else VALIDATE_PEAK_MB
    free = available_mb()
    return cores if free is None else max(1, min(cores, int(free // peak)))


def available_mb() -> float | None:
    """Memory the kernel can give without swapping (MemAvailable), in MB; None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def run_batch(
    kind: str,
    tasks: list[BuildTask | ValidateTask],
    out: Path,
    *,
    early: dict[str, dict] | None = None,
    names: list[str] | None = None,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    force: bool = False,
    progress: BatchProgress | None = None,
) -> BatchResult:
    """Run a batch into `out` (see the module doc). `early` holds the rows of items that
    failed before any work (a missing photo, a bad manifest value), by name; `names` orders
    the rows of the result and the JUnit file (default: the tasks, then `early`)."""
    if engine not in ENGINES:
        raise UsageError(f"must be one of {', '.join(ENGINES)}, not {engine!r}", option="engine")
    if workers is not None and workers < 1:
        raise UsageError(f"must be at least 1, got {workers}", option="workers")
    early = early or {}
    out = Path(out)
    t0 = time.monotonic()
    with folder_lock(out):
        out.mkdir(parents=True, exist_ok=True)
        previous = {r.get("name"): r for r in read_rows(out / ROWS)}
        names = names or [t.name for t in tasks] + list(early)
        order = {name: i for i, name in enumerate(names)}
        progress = progress or BatchProgress(len(order), mode="quiet")
        log = RowLog(out / ROWS)
        rows: dict[str, dict] = {}

        def finish(row: dict, worked: bool = True) -> None:
            rows[row["name"]] = row
            log.add(row)
            progress.finish(row, worked)

        todo = []
        for t in tasks:
            cached = None if force else _up_to_date(t, out, previous.get(t.name))
            if cached is not None:
                finish(cached, worked=False)
            else:
                todo.append(t)
        for row in early.values():
            finish(row, worked=False)

        def on_done(task, result: Result, attempts: int | None) -> None:
            row = result.row
            if result.files is not None:
                _write_collected(out / task.name, result.files, row)
            row["attempts"] = attempts
            finish(row)

        def on_died(task, code: int, why: str) -> Result:
            _after_dead_writer(task)
            return Result(failed_row(task.name, task.key, _source(task), code, why, "worker"))

        def on_interrupt(task) -> Result:
            if engine == "local":  # its worker is gone (a cancelled Ray task may not be yet)
                _after_dead_writer(task)
            why = "interrupted (Ctrl-C)"
            row = failed_row(task.name, task.key, _source(task), 130, why, "worker")
            return Result({**row, "status": "interrupted"})

        stop = _CtrlC()
        try:
            n = workers or default_workers(kind)
            if engine == "local":
                from exporter.batch.local import run_local

                run_local(
                    todo,
                    kind,
                    n,
                    lambda t, pid: progress.start(t.name, pid),
                    on_done,
                    on_died,
                    on_interrupt,
                    stop.pressed,
                )
            else:
                from exporter.batch.ray_engine import run_ray

                peak = BUILD_PEAK_MB if kind == "build" else VALIDATE_PEAK_MB
                run_ray(todo, workers, peak, address, on_done, on_died, on_interrupt, stop.pressed)
            for t in todo:  # the items Ctrl-C kept from starting
                if t.name not in rows:
                    why = "not started (Ctrl-C)"
                    row = failed_row(t.name, t.key, _source(t), 130, why, None)
                    finish({**row, "status": "interrupted"}, worked=False)
        finally:
            stop.restore()
            log.close()
            progress.close()
        seconds = time.monotonic() - t0
        ordered = sorted(rows.values(), key=lambda r: order.get(r["name"], len(order)))
        write_junit(out / JUNIT, kind, ordered, seconds)
    return BatchResult(ordered, seconds, stop.pressed())


class _CtrlC:
    """The first Ctrl-C asks the engine to stop after cleaning up (it checks `pressed()`
    about once a second); a second one interrupts at once. Only in the main thread, where
    Python delivers signals."""

    def __init__(self) -> None:
        self._pressed = False
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        self._pressed = True
        signal.signal(signal.SIGINT, signal.default_int_handler)

    def pressed(self) -> bool:
        return self._pressed

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _after_dead_writer(task) -> None:
    """Remove what a killed worker left beside its item's folder: its lock, its temporaries."""
    if isinstance(task, BuildTask) and not task.collect:
        from exporter.fileio import remove_leftovers

        remove_leftovers(task.out)
        lock_path(task.out).unlink(missing_ok=True)


def _source(task) -> str:
    return str(task.photo) if isinstance(task, BuildTask) else task.path


def _up_to_date(task, out: Path, previous: dict | None) -> dict | None:
    """The row to report for an item whose result exists with the same key, else None."""
    if isinstance(task, BuildTask):
        record = read_record(out / task.name)
        if record is None or record.get("key") != task.key:
            return None
        row = record["row"]
    else:
        if previous is None or previous.get("key") != task.key:
            return None
        if previous.get("status") == "interrupted":
            return None
        row = previous
    return {**row, "skipped": True}


def _write_collected(folder: Path, files: dict[str, bytes], row: dict) -> None:
    """Write a worker's returned files as the item's folder, atomically (`--collect`)."""
    from exporter.fileio import atomic_path

    with atomic_path(folder, overwrite=True) as tmp:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        write_record(tmp, row)
