"""tools/make_docs.py runs, and the committed docs/stages/ pages are what it writes now (so
they follow the code: rerun the tool after changing a stage's docstring or data)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs" / "stages"


def test_make_docs_writes_the_committed_pages(tmp_path):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, str(REPO / "tools" / "make_docs.py"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    pages = sorted(p.name for p in tmp_path.glob("*.md"))
    assert pages == sorted(p.name for p in DOCS.glob("*.md"))
    assert len(pages) == 9  # eight stages and the index
    stale = [p for p in pages if (tmp_path / p).read_text() != (DOCS / p).read_text()]
    assert not stale, f"docs/stages is stale ({stale}): run `uv run python tools/make_docs.py`"
    for page in pages:
        for line in (tmp_path / page).read_text().splitlines():
            if line.startswith("!["):
                picture = tmp_path / line[line.index("(") + 1 : -1]
                assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", picture
