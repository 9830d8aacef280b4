"""The wheel installs lean with plain pip: none of the heavy packages the project never imports.

uv's `override-dependencies` keep torch, jax and friends out of `uv sync`, but a user who runs
`pip install wakeup` gets what the wheel's metadata asks for. So: build the wheel, and let pip
in a fresh venv resolve it against PyPI (`--dry-run --report`, nothing is installed).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import missing_consumer

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
#: Distributions a lean install must not pull (names normalised as in PEP 503).
FORBIDDEN = {
    "torch",
    "triton",
    "jax",
    "jaxlib",
    "opencv-python",
    "opencv-contrib-python",
    "sounddevice",
    "sentencepiece",
    "warp-lang",
    "roma",
    "safetensors",
}
FORBIDDEN_PREFIXES = ("nvidia-",)


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def forbidden(names) -> list[str]:
    """The names of `names` a lean install must not have (sorted)."""
    return sorted(
        n for n in map(normalise, names) if n in FORBIDDEN or n.startswith(FORBIDDEN_PREFIXES)
    )


def test_forbidden_names_are_recognised():
    names = ["Torch", "nvidia_cublas_cu12", "opencv-contrib-python", "jax", "numpy"]
    assert forbidden(names) == ["jax", "nvidia-cublas-cu12", "opencv-contrib-python", "torch"]
    assert forbidden(["opencv-contrib-python-headless", "scipy"]) == []


def test_wheel_resolves_without_heavy_packages(tmp_path):
    uv = shutil.which("uv")
    if uv is None:
        missing_consumer("uv", "`pip install uv`")
    dist = tmp_path / "dist"
    subprocess.run(
        [uv, "build", "--wheel", "--out-dir", str(dist), str(REPO)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    [wheel] = dist.glob("wakeup-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    report = tmp_path / "report.json"
    pip = [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check"]
    run = subprocess.run(
        [*pip, "install", "--dry-run", "--quiet", "--report", str(report), str(wheel)],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    names = [item["metadata"]["name"] for item in json.loads(report.read_text())["install"]]
    assert "wakeup" in map(normalise, names)
    heavy = forbidden(names)
    assert heavy == [], f"`pip install {wheel.name}` would install {heavy}"
