"""The local engine: a pool of worker processes on this machine.

Each worker is a fresh interpreter (spawn) that loads the template or the validator's rules
once, then takes items one at a time over a pipe. A worker that dies (killed, out of memory)
is replaced and its item tried once more; a second death fails the item with the reason.
Workers ignore Ctrl-C: the driver decides, stops them and keeps what finished.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import wait

from exporter.batch.work import Result, limit_threads, run_task, warm

#: Attempts per item when its worker dies.
ATTEMPTS = 2


def _worker_main(conn, kind: str, threads: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_threads(threads)
    warm(kind)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(run_task(task))


class _Worker:
    def __init__(self, ctx, kind: str, threads: int):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, kind, threads), daemon=False)
        self.proc.start()
        child.close()
        self.task = None

    def give(self, task) -> None:
        self.task = task
        self.conn.send(task)

    def stop(self, kill: bool = False) -> None:
        try:
            if kill:
                self.proc.kill()
            else:
                self.conn.send(None)
        except OSError:
            pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def death_reason(exitcode: int | None) -> tuple[int, str]:
    """(exit code a lone `wakeup build` would show, words) for a worker's exit code."""
    if exitcode is not None and exitcode < 0:
        name = signal.Signals(-exitcode).name
        why = " (out of memory?)" if -exitcode == signal.SIGKILL else ""
        return 128 - exitcode, f"killed by {name}{why}"
    return exitcode or 1, f"exited with code {exitcode}"


def run_local(
    tasks: list,
    kind: str,
    workers: int,
    on_start: Callable[[object, int], None],
    on_done: Callable[[object, Result, int], None],
    on_died: Callable[[object, int, str], Result],
    on_interrupt: Callable[[object], Result],
    stopped: Callable[[], bool],
) -> None:
    """Run `tasks` on `workers` processes; calls `on_start(task, pid)` when an item starts,
    `on_done(task, result, attempts)` when it ends. `on_died(task, code, why)` makes the row of
    an item whose worker died twice. Once `stopped()` (Ctrl-C), the workers are stopped and
    the items in flight end with `on_interrupt(task)`'s row; the others are not started."""
    if not tasks:
        return
    ctx = mp.get_context("spawn")
    pending = deque((t, 1) for t in tasks)
    attempts: dict[int, int] = {}
    size = max(1, min(workers, len(tasks)))
    threads = max(1, len(os.sched_getaffinity(0)) // size)
    pool = [_Worker(ctx, kind, threads) for _ in range(size)]
    try:
        while pending or any(w.task is not None for w in pool):
            if stopped():
                for w in pool:
                    if w.task is not None:
                        w.stop(kill=True)
                        on_done(w.task, on_interrupt(w.task), attempts[id(w.task)])
                        w.task = None
                return
            for w in pool:
                if w.task is None and pending:
                    task, n = pending.popleft()
                    attempts[id(task)] = n
                    w.give(task)
                    on_start(task, w.proc.pid)
            busy = [w for w in pool if w.task is not None]
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=1.0)
            for k, w in enumerate(pool):
                if w.task is None:
                    continue
                task = w.task
                if w.conn.poll():
                    try:
                        result = w.conn.recv()
                    except (EOFError, OSError):
                        result = None
                    if result is not None:
                        w.task = None
                        on_done(task, result, attempts[id(task)])
                        continue
                elif w.proc.is_alive():
                    continue
                w.proc.join(timeout=5)
                code, why = death_reason(w.proc.exitcode)
                w.stop(kill=True)
                pool[k] = _Worker(ctx, kind, threads)
                n = attempts[id(task)]
                if n < ATTEMPTS:
                    pending.appendleft((task, n + 1))
                else:
                    on_done(task, on_died(task, code, f"the worker {why}, twice"), n)
    finally:
        for w in pool:
            w.stop(kill=w.task is not None)
