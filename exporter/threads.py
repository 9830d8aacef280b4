"""Independent pieces of one stage run side by side in threads (shared: the warp of the
occlusion stage's label pieces and its template renders, the surface's part warps and
meshes, the back view beside the occlusion stage).

The build runs on one core for most of its length; numpy, scipy and OpenCV release the GIL
inside their kernels, so two pieces of work that share no state can overlap on the second
core of an otherwise idle machine (tools/BENCHMARKS.md: on a shared one they do not gain).
Results come back in the order of the inputs, each computed exactly as it would be alone,
so the outputs are byte-identical to a serial run's whatever the scheduling.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")

#: Threads of a `thread_map`: the machine the time budgets are set on has 2 cores
#: (tools/BENCHMARKS.md, `exporter/threads.py`).
WORKERS = 2


def thread_map(fn: Callable[..., T], *items: Iterable, workers: int = WORKERS) -> list[T]:
    """``[fn(*args) for args in zip(*items)]``, computed by up to `workers` threads.

    One item (or `workers` 1) runs in the calling thread. The first exception raised by a
    call (in input order) propagates, as in the serial loop.
    """
    args = list(zip(*items, strict=True))
    if len(args) <= 1 or workers <= 1:
        return [fn(*a) for a in args]
    try:
        with ThreadPoolExecutor(min(workers, len(args)), thread_name_prefix="wakeup") as pool:
            return list(pool.map(fn, *zip(*args, strict=True)))
    finally:
        release_memory()


def started(fn: Callable[..., T], *args, **kwargs) -> Future[T]:
    """``fn(*args, **kwargs)`` started in a thread of its own: a future of its result
    (`.result()` waits for it and re-raises its exception), for work the caller needs only
    later."""
    pool = ThreadPoolExecutor(1, thread_name_prefix="wakeup")
    job = pool.submit(_released, fn, *args, **kwargs)
    pool.shutdown(wait=False)  # the thread ends with its one job
    return job


def _released(fn: Callable[..., T], *args, **kwargs) -> T:
    try:
        return fn(*args, **kwargs)
    finally:
        release_memory()


try:  # the process's own symbols: glibc's malloc_trim, where the C library is glibc
    _TRIM = getattr(ctypes.CDLL(None), "malloc_trim", None)
except (OSError, TypeError):  # no handle on the process (Windows)
    _TRIM = None


def release_memory() -> None:
    """Hand the memory freed in the worker threads back to the system (glibc `malloc_trim`;
    a no-op elsewhere). glibc gives each thread its own heap (arena) and keeps what the
    thread freed there for that arena's next use, which the main thread never makes: without
    it a build's peak memory grows by the pools' working sets (tools/BENCHMARKS.md)."""
    if _TRIM is not None:
        _TRIM(0)
