"""exporter.threads: thread_map keeps the serial loop's results, order and errors."""

import subprocess
import sys
import threading

import numpy as np
import pytest

import exporter.threads
from exporter.threads import started, thread_map


def test_results_in_input_order_and_equal_to_serial():
    rng = np.random.default_rng(0)
    arrays = [rng.random((200, 200)) for _ in range(5)]

    def work(a, k):
        return np.linalg.matrix_power(a, 3).sum(axis=0) * k

    serial = [work(a, k) for a, k in zip(arrays, range(5), strict=True)]
    threaded = thread_map(work, arrays, range(5))
    assert len(threaded) == 5
    for s, t in zip(serial, threaded, strict=True):
        assert s.tobytes() == t.tobytes()


def test_work_runs_in_two_threads():
    names = set()
    barrier = threading.Barrier(2, timeout=10)

    def work(_):
        barrier.wait()  # both calls must be running at once to pass
        names.add(threading.current_thread().name)

    thread_map(work, range(2))
    assert len(names) == 2


def test_one_item_or_one_worker_runs_in_the_calling_thread():
    here = threading.current_thread().name
    assert thread_map(lambda _: threading.current_thread().name, [0]) == [here]
    assert thread_map(lambda _: threading.current_thread().name, [0, 1], workers=1) == [here] * 2
    assert thread_map(lambda _: 1, []) == []


def test_first_error_in_input_order_propagates():
    def work(k):
        if k in (1, 3):
            raise ValueError(f"item {k}")
        return k

    with pytest.raises(ValueError, match="item 1"):
        thread_map(work, range(4))


def test_items_of_unequal_length_are_refused():
    with pytest.raises(ValueError):
        thread_map(lambda a, b: a + b, [1, 2], [1])


def test_started_runs_beside_the_caller_and_hands_back_result_or_error():
    go = threading.Event()

    def work(k):
        assert go.wait(10)  # blocks until the caller, still running, sets it
        return threading.current_thread().name, k * 2

    job = started(work, k=21)
    assert not job.done()
    go.set()
    name, value = job.result(timeout=10)
    assert value == 42 and name != threading.current_thread().name

    def fail():
        raise KeyError("boom")

    with pytest.raises(KeyError, match="boom"):
        started(fail).result(timeout=10)


#: Run in a fresh interpreter: in a test worker that has already built characters, the
#: thread may reuse an arena whose other blocks stay in use, so less of it can be returned.
_FREED_IN_A_THREAD = """
import threading
import numpy as np
from exporter.threads import release_memory

def rss_mb():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) // 1024 for line in status if line.startswith("VmRSS"))

keep = []

def work():
    freed = []
    for _ in range(2000):
        freed.append(np.ones(60_000 // 8))  # 60 kB blocks: the thread's heap, not mmap
        keep.append(np.ones(8))  # pins the heap between the freed blocks
    freed.clear()

worker = threading.Thread(target=work)
worker.start()
worker.join()
before = rss_mb()
release_memory()
print(before - rss_mb())
"""


@pytest.mark.skipif(exporter.threads._TRIM is None, reason="glibc's malloc_trim only")
def test_release_memory_returns_what_a_worker_thread_freed():
    run = subprocess.run(
        [sys.executable, "-c", _FREED_IN_A_THREAD], capture_output=True, text=True, check=True
    )
    assert int(run.stdout) > 60  # ~115 MB freed in the thread's heap
