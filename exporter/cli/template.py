"""`wakeup template`: not built yet."""

from __future__ import annotations

import argparse

from exporter.errors import NotImplementedYet


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("template", help="(not built yet)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise NotImplementedYet("`wakeup template` is not built yet")
