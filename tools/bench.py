"""Benchmarks: `uv run python tools/bench.py SECTION [SECTION ...]` prints one JSON object.

Each section lives in `tools/bench_<section>.py` and exposes `run() -> dict`. Timings are
wall-clock seconds on this machine; run on an idle machine for comparable numbers.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))


def sections() -> list[str]:
    return sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("section", nargs="*", help=f"one of {', '.join(sections())}; default all")
    args = parser.parse_args(argv)
    chosen = args.section or sections()
    unknown = [s for s in chosen if s not in sections()]
    if unknown:
        parser.error(f"unknown section(s) {unknown}; choose from {sections()}")
    out = {
        "machine": {"python": platform.python_version(), "cpus": _cpus()},
        "results": {s: importlib.import_module(f"bench_{s}").run() for s in chosen},
    }
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0))


if __name__ == "__main__":
    sys.exit(main())
