"""Stage progress for long jobs: a line per stage on the terminal, JSON events, or silence.

The pipeline calls `stage(name)` as a context manager; the reporter times each stage and
keeps the timings for `report.json`.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TextIO


@dataclass
class Progress:
    """Reports stage starts and ends; `mode` is "text", "json" or "quiet"."""

    mode: str = "text"
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    timings: dict[str, float] = field(default_factory=dict)
    total_stages: int | None = None

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        index = len(self.timings) + 1
        self._emit("start", name, index)
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            self._emit("failed", name, index, time.perf_counter() - t0)
            raise
        elapsed = time.perf_counter() - t0
        self.timings[name] = round(elapsed, 4)
        self._emit("done", name, index, elapsed)

    def info(self, message: str) -> None:
        """A note for the user (a warning about the photo, an assumption made)."""
        if self.mode == "json":
            self._json({"event": "info", "message": message})
        elif self.mode == "text":
            print(f"  note: {message}", file=self.stream, flush=True)

    def warn(self, message: str) -> None:
        """A problem with the result the user should look at (the build still succeeded)."""
        if self.mode == "json":
            self._json({"event": "warning", "message": message})
        elif self.mode == "text":
            print(f"  warning: {message}", file=self.stream, flush=True)

    def _emit(self, event: str, name: str, index: int, seconds: float | None = None) -> None:
        if self.mode == "json":
            rec = {"event": event, "stage": name, "index": index}
            if self.total_stages:
                rec["total"] = self.total_stages
            if seconds is not None:
                rec["seconds"] = round(seconds, 4)
            self._json(rec)
        elif self.mode == "text" and event != "start":
            of = f"/{self.total_stages}" if self.total_stages else ""
            mark = "ok" if event == "done" else "FAILED"
            print(f"[{index}{of}] {name:<12} {mark} {seconds:6.2f} s", file=self.stream, flush=True)

    def _json(self, rec: dict) -> None:
        print(json.dumps(rec), file=self.stream, flush=True)
