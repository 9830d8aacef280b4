"""Shared pytest fixtures. Kept small: locating the external consumers the import tests drive.

A consumer that is not installed skips its tests with the reason, except in CI (env CI=true),
where a missing consumer is a failure: CI runs tools/setup_consumers.sh first, so there
"not installed" means the setup broke. Every test that asks for a consumer (directly or
through a fixture) is marked `consumers`, so `-m consumers` selects exactly the tests a
machine without the consumers skips.

The suite runs on two xdist workers (`-n 2 --dist loadgroup`, pyproject.toml). A test with no
`xdist_group` of its own is grouped with its module, so a module's fixtures are built once;
the slow pipeline tests group by item instead (tests/built.py).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from exporter.validate.rules_gltf import in_ci

REPO = Path(__file__).resolve().parents[1]
CONSUMERS = Path(os.environ.get("WAKEUP_CONSUMERS_DIR", Path.home() / ".cache/wakeup/consumers"))


#: The fixtures of this file that need a consumer installed.
CONSUMER_FIXTURES = frozenset({"node", "three", "bpy_python", "chromium", "godot", "nvidia_python"})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests that need a consumer `consumers`; group the rest by module for xdist."""
    for item in items:
        params = item.callspec.params if hasattr(item, "callspec") else {}
        if CONSUMER_FIXTURES & (set(item.fixturenames) - set(params)):
            item.add_marker(pytest.mark.consumers)
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


def missing_consumer(what: str, how: str) -> None:
    """Skip (locally) or fail (in CI) because the consumer `what` is not installed."""
    message = f"{what} is not installed; run {how}"
    if in_ci():
        pytest.fail(f"CI: {message}", pytrace=False)
    pytest.skip(message)


@pytest.fixture(scope="session")
def node() -> str:
    """The `node` executable, with the project's npm packages installed."""
    exe = shutil.which("node")
    if exe is None or not (REPO / "node_modules").is_dir():
        missing_consumer("node with the project's npm packages", "`npm ci`")
    return exe


@pytest.fixture(scope="session")
def three() -> Path:
    """The npm package `three` the viewer serves (node_modules, or WAKEUP_THREE_DIR)."""
    from exporter.errors import InputError
    from exporter.viewer import find_three

    try:
        return find_three()
    except InputError:
        missing_consumer("three.js (the npm package the viewer serves)", "`npm ci`")


@pytest.fixture(scope="session")
def bpy_python() -> Path:
    """The interpreter of the Blender-as-a-module environment."""
    exe = Path(os.environ.get("WAKEUP_BPY_PYTHON", CONSUMERS / "bpy" / "bin" / "python"))
    if not exe.exists():
        missing_consumer(f"Blender as a module ({exe})", "tools/setup_consumers.sh")
    return exe


@pytest.fixture(scope="session")
def chromium() -> Path:
    """Debian's chromium, driven headless by playwright-core."""
    exe = Path(os.environ.get("WAKEUP_CHROMIUM", "/usr/bin/chromium"))
    if not exe.exists() or not (REPO / "node_modules" / "playwright-core").is_dir():
        missing_consumer(f"chromium ({exe}) with playwright-core", "tools/setup_consumers.sh")
    return exe


@pytest.fixture(scope="session")
def godot() -> Path:
    """Debian's Godot 3 headless build (`godot3-server`), which imports and plays our .glb."""
    exe = os.environ.get("WAKEUP_GODOT") or shutil.which("godot3-server")
    if exe is None or not Path(exe).exists():
        missing_consumer("Godot 3 (godot3-server)", "tools/setup_consumers.sh")
    return Path(exe)


@pytest.fixture(scope="session")
def nvidia_python() -> Path:
    """The interpreter of NVIDIA's asset validator venv (usd-validation-nvidia pins an older
    usd-core, so it cannot share ours)."""
    venv = Path(os.environ.get("WAKEUP_NVVAL_VENV", Path.home() / ".cache/wakeup/nvval"))
    exe = venv / "bin" / "python"
    if not exe.exists():
        missing_consumer(f"NVIDIA's asset validator ({venv})", "tools/setup_nvidia_validator.sh")
    return exe


@pytest.fixture(scope="session")
def debug_dir() -> Path:
    """Where consumer tests keep the pictures a person should look at (build/consumers/)."""
    out = Path(os.environ.get("WAKEUP_DEBUG_DIR", REPO / "build" / "consumers"))
    out.mkdir(parents=True, exist_ok=True)
    return out
