"""The Ray engine: the same items as Ray tasks, each asking for one CPU and a build's memory.

Without an address Ray starts a private one-machine cluster (on the loopback interface, no
dashboard, no usage reporting) and stops it at the end; with `--address` the driver joins an
existing cluster, whose nodes must have wakeup installed. A task whose worker dies is retried
once by Ray (`max_retries=1`), then its item fails with Ray's reason.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from exporter.batch.work import Result, limit_threads, run_task
from exporter.errors import UsageError

#: Seconds between looks at finished tasks (progress and ETA refresh this often).
POLL_S = 1.0


def one_cpu_task(task) -> Result:
    """`run_task` on a Ray worker, its libraries held to the one CPU the task asked for."""
    limit_threads(1)
    return run_task(task)


def import_ray():
    """The `ray` module, or a UsageError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--engine ray needs Ray: install the extra with `pip install 'wakeup[ray]'` "
            "(or `uv sync --extra ray`), or use --engine local"
        ) from None
    return ray


def run_ray(
    tasks: list,
    cpus: int | None,
    memory_mb: int,
    address: str | None,
    on_done: Callable[[object, Result, int | None], None],
    on_died: Callable[[object, int, str], Result],
    on_interrupt: Callable[[object], Result],
    stopped: Callable[[], bool],
) -> None:
    """Submit every task and report each as it finishes (see `run_local` for the callbacks;
    Ray does not say how many attempts a task took, so `attempts` is None). Once `stopped()`,
    the tasks left are cancelled."""
    if address is None:
        # a private cluster on this machine: every process talks over 127.0.0.1 only
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray = import_ray()
    owned = not ray.is_initialized()
    if owned:
        kwargs = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs |= {"num_cpus": cpus, "object_store_memory": 512 * 2**20}
        try:
            ray.init(address=address, **kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise UsageError(
                f"{address}: cannot join the Ray cluster: {exc}", option="address"
            ) from exc
    remote = ray.remote(one_cpu_task).options(
        num_cpus=1, memory=memory_mb * 2**20, max_retries=1, retry_exceptions=False
    )
    refs: dict = {}
    try:
        refs = {remote.remote(t): t for t in tasks}
        while refs and not stopped():
            ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=POLL_S)
            for ref in ready:
                task = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    why = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    result = on_died(task, 137, f"{type(exc).__name__}: {why}"[:300])
                on_done(task, result, None)
        for ref, task in refs.items():  # left when stopped
            ray.cancel(ref, force=True)
            on_done(task, on_interrupt(task), None)
    finally:
        if owned:
            ray.shutdown()
