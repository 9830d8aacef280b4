"""The cold command around `build()`: errors before the heavy imports, the quick exit."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
HEAVY = ("exporter.pipeline", "exporter.output", "pxr", "scipy")


def _python(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )


LIGHT = """
    import sys
    from exporter.cli import main
    code = main(sys.argv[1:])
    heavy = [m for m in {heavy!r} if m in sys.modules]
    print(code, heavy)
"""


@pytest.mark.parametrize(
    ("argv", "code", "words"),
    [
        (["build", str(SAMPLE / "image.png")], 2, "--out DIR is required"),
        (["build", "/nonexistent/photo.png", "--out", "{tmp}/out"], 3, "does not exist"),
        (["build", str(SAMPLE / "image.png"), "--out", "{tmp}"], 4, "already exists"),
        (["demo", "--out", "{tmp}"], 4, "already exists"),
    ],
    ids=["no_out", "missing_photo", "output_exists", "demo_output_exists"],
)
def test_common_errors_before_heavy_imports(argv, code, words, tmp_path):
    """A missing --out, a missing photo and an existing output folder fail with their exit
    code and message before the pipeline, USD or scipy are imported."""
    proc = _python(LIGHT.format(heavy=HEAVY), *(a.format(tmp=tmp_path) for a in argv))
    assert proc.stdout.split()[0] == str(code), proc.stdout + proc.stderr
    assert proc.stdout.strip().endswith("[]"), proc.stdout
    assert words in proc.stderr


QUICK = """
    import atexit, sys, threading, time
    import exporter.cli as cli

    class Teardown:
        def __del__(self):
            print("teardown ran", flush=True)

    def main():
        kept = Teardown()  # alive until the interpreter's teardown
        atexit.register(lambda: print("handler ran"))
        def late():
            time.sleep(0.3)
            print("thread done")
        threading.Thread(target=late).start()
        sys.stdout.write("x" * 200000 + "\\n")  # a buffered tail the exit must flush
        cli.KEEP = kept
        return 7

    cli.main = main
    cli.entry()
"""


def test_quick_exit_after_threads_and_handlers():
    """`entry` ends the process with main's code after the running threads ended and the
    later-registered exit handlers ran, with stdout flushed, and skips the teardown."""
    proc = _python(QUICK)
    assert proc.returncode == 7, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "x" * 200000
    assert lines[1:] == ["thread done", "handler ran"], lines[1:]  # no "teardown ran"


def test_main_exit_escaping_entry_exits_normally():
    """argparse's own exit (--version) leaves through the normal interpreter exit."""
    code = "import sys, exporter.cli; sys.argv = ['wakeup', '--version']; exporter.cli.entry()"
    proc = _python(code)
    assert proc.returncode == 0 and proc.stdout.startswith("wakeup "), proc


def test_exit_handler_registered_before_entry_keeps_the_normal_exit():
    """An exit handler registered before `entry` would run after the quick exit: then the
    exit is the interpreter's own, and the handler runs."""
    code = """
        import atexit, sys
        atexit.register(lambda: print("early handler ran"))
        import exporter.cli as cli
        cli.main = lambda: 0
        cli.entry()
    """
    proc = _python(code)
    assert proc.returncode == 0 and proc.stdout == "early handler ran\n", proc


def test_bad_option_value_does_not_load_usd(tmp_path):
    """A bad option value needs the option classes (the pipeline's imports), not USD."""
    argv = ["build", str(SAMPLE / "image.png"), "--out", str(tmp_path / "o"), "--triangles", "5"]
    proc = _python(LIGHT.format(heavy=("pxr",)), *argv)
    assert proc.stdout.strip() == "2 []", proc.stdout + proc.stderr
    assert "--triangles" in proc.stderr
