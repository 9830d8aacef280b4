"""`wakeup validate`: not built yet."""

from __future__ import annotations

import argparse

from exporter.errors import NotImplementedYet


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="(not built yet)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise NotImplementedYet("`wakeup validate` is not built yet")
