"""One writer per output folder: a lock file beside the folder, held with `flock`.

`wakeup build` and `wakeup batch` take the lock of their `--out` folder before writing
anything, so a second process aimed at the same folder fails at once (exit 4) instead of
silently replacing the first one's files. The kernel releases a `flock` when its process
ends however it ends, so a lock file left by a killed process is stale: the next writer takes
it over (and is told whose it was). Across machines this needs a file system with working
`flock` (local disks, NFSv4).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from exporter.errors import OutputError


def lock_path(folder: Path) -> Path:
    """The lock file of `folder`: a hidden sibling, so the folder itself can appear atomically."""
    folder = Path(folder).absolute()
    return folder.parent / f".{folder.name}.lock"


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[dict | None]:
    """Hold the one-writer lock of `folder` for the block.

    Yields the holder record of a stale lock that was taken over (a writer that died), else
    None. Raises `OutputError` when another live process holds the lock.
    """
    path = lock_path(folder)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = _acquire(path, Path(folder))
    except OSError as exc:  # not writable, or a file where a folder should be
        raise OutputError(
            f"cannot write to {path.parent}: folder is not writable ({exc.strerror})"
        ) from exc
    try:
        stale = _read(fd)
        record = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        yield stale
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def _acquire(path: Path, folder: Path) -> int:
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd) or {}
            os.close(fd)
            who = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
            raise OutputError(
                f"{folder} is being written by another wakeup process ({who}); wait for it "
                "to finish or choose another --out"
            ) from None
        try:  # the holder may have released (and unlinked) it between our open and flock
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _read(fd: int) -> dict | None:
    data = os.pread(fd, 4096, 0)
    if not data:
        return None
    try:
        return json.loads(data)
    except ValueError:
        return {"pid": "?", "host": "?"}
