"""The shipped template data is exactly what tools/make_template_data.py derives from anny.

Needs the `anny` 0.6.2 wheel (dev dependency group): skipped without it locally, a failure in
CI (CI=true), where `uv sync` installs the dev group.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from conftest import missing_consumer

from exporter.body import assets

TOOL = Path(__file__).resolve().parents[1] / "tools" / "make_template_data.py"

pytestmark = pytest.mark.slow  # parses the MakeHuman text files: seconds


@pytest.fixture(scope="module")
def tool():
    if importlib.util.find_spec("anny") is None:
        missing_consumer("the anny 0.6.2 wheel (template data source)", "`uv sync` (dev group)")
    spec = importlib.util.spec_from_file_location("make_template_data", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_shipped_data_is_what_the_tool_derives(tool, tmp_path):
    tool.write_assets(tool.parse_assets(tool.anny_data_dir()), tmp_path)
    written = sorted(p.name for p in tmp_path.iterdir())
    shipped = sorted(p.name for p in assets.DATA_DIR.iterdir() if p.name != "CREDITS.md")
    assert written == shipped
    for name in written:
        same = (tmp_path / name).read_bytes() == (assets.DATA_DIR / name).read_bytes()
        assert same, f"{name} differs: run tools/make_template_data.py"
