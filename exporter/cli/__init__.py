"""The `wakeup` command line: argument parsing, progress and exit codes, no algorithms.

Each command lives in its own module of this package with two functions, ``add(sub)`` that
declares its arguments and ``run(args) -> int`` that calls the Python API. User errors
(`WakeupError`) become a one-line message and their documented exit code; anything else is a
bug and exits 70 with a short pointer to the traceback.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import sys
import traceback

# Multi-threaded OpenBLAS is slower than one thread for the small products of this program
# (tools/BENCHMARKS.md); set before numpy loads. A user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from exporter import __version__
from exporter.errors import WakeupError

# one module per command, imported lazily so each command loads only what it needs.
COMMANDS = (
    "demo",
    "build",
    "analyze",
    "fit",
    "template",
    "motion",
    "convert",
    "validate",
    "view",
    "edit",
    "batch",
)

EXIT_INTERNAL = 70


class _Parser(argparse.ArgumentParser):
    """argparse that exits with our usage code (2) and a hint, like every other user error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"wakeup: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="wakeup",
        description="One photo of a person in, a game-engine-ready animated 3D character out.",
        epilog="Exit codes: 0 ok, 1 validation failed, 2 usage error, 3 bad input file, "
        "4 output not writable, 5 photo outside the operating range, 6 not built yet, "
        "70 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"wakeup {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in COMMANDS:
        importlib.import_module(f"exporter.cli.{module}").add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except WakeupError as exc:
        from exporter.cli.common import error_message

        print(f"wakeup: error: {error_message(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("wakeup: interrupted", file=sys.stderr)
        return 130
    except Exception:
        if os.environ.get("WAKEUP_TRACEBACK"):
            traceback.print_exc()
        else:
            kind, value, _ = sys.exc_info()
            print(
                f"wakeup: internal error: {kind.__name__}: {value}\n"
                "This is a bug in wakeup. Re-run with WAKEUP_TRACEBACK=1 for the traceback.",
                file=sys.stderr,
            )
        return EXIT_INTERNAL


def entry() -> None:
    """The `wakeup` console script: `main()`, then an exit that skips the interpreter's
    teardown (freeing every object and module, the C++ libraries' static destructors: 0.2 s
    of CPU after a build, tools/BENCHMARKS.md). The skip is an exit handler registered before
    any other module's, so it runs last: worker threads are joined and every other exit
    handler has run when it ends the process (none may come before it: CPython's count of
    them is checked, and without it the exit is the normal one)."""
    if getattr(atexit, "_ncallbacks", lambda: 1)() == 0:
        atexit.register(_exit_now)
    code = main()
    _EXIT_CODE.append(code)
    sys.exit(code)


_EXIT_CODE: list[int] = []  # set by `entry` once `main()` returned


def _exit_now() -> None:
    if not _EXIT_CODE:  # main() did not return (argparse's exit, an escaping exception)
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed pipe: the normal exit reports it
        return
    os._exit(_EXIT_CODE[0])


if __name__ == "__main__":
    entry()
