"""Safe output: write to a temporary sibling, then rename, so no half-written file is left."""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from exporter.errors import InputError, OutputError


def check_input_file(path: Path, what: str) -> Path:
    """Fail early on an input file that is missing: `what` names it in the message."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist (or is not a file)")
    return path


def check_output(path: Path, overwrite: bool) -> None:
    """Fail early, before any work, when `path` cannot be written."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputError(f"{path} already exists; pass --overwrite to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK):
        raise OutputError(f"cannot write to {parent}: folder is not writable")


def remove_leftovers(path: Path) -> None:
    """Remove the temporaries of `atomic_path(path)` left by a writer that was killed (call
    only while holding `path`'s lock, `exporter.lock.folder_lock`)."""
    path = Path(path)
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*"):
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success rename it onto `path`.

    Works for files and folders. On any exception the temporary is removed and `path` is
    left as it was.
    """
    path = Path(path)
    check_output(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    tmp = tmp_dir / path.name
    try:
        yield tmp
        if path.exists() and not overwrite:  # appeared while we worked: never replace it
            raise OutputError(f"{path} appeared while writing it; pass --overwrite to replace it")
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
