"""`wakeup analyze`: not built yet."""

from __future__ import annotations

import argparse

from exporter.errors import NotImplementedYet


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="(not built yet)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise NotImplementedYet("`wakeup analyze` is not built yet")
