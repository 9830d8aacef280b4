"""Without Node.js or the gltf-validator npm package, the Khronos check is skipped, not passed.

Every other rule still runs; the skip is said in every report format and in `build`'s
report.json and terminal output, with the command that enables the check. With CI=true a
missing validator is an error (exit 1), as for the other external consumers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from exporter.validate import validate
from exporter.validate.formats import render

REPO = Path(__file__).resolve().parents[1]
FIX = REPO / "tests" / "fixtures" / "validate"
GOOD_GLB = FIX / "good" / "character.glb"
TRUNCATED_GLB = FIX / "malformed" / "truncated.glb"
SAMPLE = REPO / "samples" / "person"


@pytest.fixture(params=["no_package", "no_node"])
def no_khronos(request, monkeypatch, tmp_path):
    """This process sees no validator: an empty node_modules, or a PATH without node."""
    monkeypatch.delenv("CI", raising=False)
    if request.param == "no_package":
        (tmp_path / "node_modules").mkdir()
        monkeypatch.setenv("WAKEUP_NODE_MODULES", str(tmp_path / "node_modules"))
        return "npm package is not installed"
    monkeypatch.setenv("PATH", str(tmp_path))
    return "node is not on PATH"


def _khronos(asset):
    return next(c for c in asset.checks if c.rule == "gltf.khronos")


def test_missing_validator_is_a_skip_in_every_format(no_khronos):
    report = validate([GOOD_GLB], ["gltf"], isolate=False)
    asset = report.assets[0]
    check = _khronos(asset)
    assert check.status == "skip" and no_khronos in check.skip_reason
    assert "`npm ci`" in check.skip_reason  # the command that enables it
    assert report.exit_code == 0 and asset.issues == ()
    others = [c for c in asset.checks if c.rule != "gltf.khronos"]
    assert others and all(c.status == "pass" for c in others)  # the other rules ran

    text = render(report, "text")
    assert f"skipped gltf.khronos: {check.skip_reason}" in text
    assert "1 check(s) skipped" in text
    data = json.loads(render(report, "json"))
    assert data["summary"]["skipped"] == 1
    [entry] = [c for c in data["assets"][0]["checks"] if c["rule"] == "gltf.khronos"]
    assert entry["status"] == "skip" and entry["skip_reason"] == check.skip_reason
    junit = ET.fromstring(render(report, "junit"))
    [case] = [c for c in junit.iter("testcase") if c.get("name") == "gltf.khronos"]
    assert case.find("skipped") is not None and junit.get("skipped") == "1"
    sarif = json.loads(render(report, "sarif"))
    notes = sarif["runs"][0]["invocations"][0]["toolExecutionNotifications"]
    assert [n["descriptor"]["id"] for n in notes] == ["gltf.khronos"]
    assert notes[0]["level"] == "warning" and check.skip_reason in notes[0]["message"]["text"]


def test_missing_validator_fails_in_ci(no_khronos, monkeypatch):
    monkeypatch.setenv("CI", "true")
    report = validate([GOOD_GLB], ["gltf"], isolate=False)
    check = _khronos(report.assets[0])
    assert check.status == "fail" and report.exit_code == 1
    [issue] = [i for i in report.assets[0].issues if i.rule == "gltf.khronos"]
    assert no_khronos in issue.message


def test_a_broken_glb_fails_without_the_validator(no_khronos):
    report = validate([TRUNCATED_GLB], ["gltf"], isolate=False)
    assert report.exit_code == 1
    assert {i.rule for i in report.assets[0].issues} == {"gltf.parses"}


def _build(tmp_path: Path, ci: bool) -> tuple[subprocess.CompletedProcess, Path]:
    """`wakeup build` of the sample (cheap options, GLB only) in a fresh interpreter that
    finds no validator: its worker processes must not inherit this session's settings."""
    (tmp_path / "node_modules").mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["WAKEUP_NODE_MODULES"] = str(tmp_path / "node_modules")
    if ci:
        env["CI"] = "true"
    out = tmp_path / f"out_ci_{ci}"
    args = [
        *("build", SAMPLE / "image.png", "--annotations", SAMPLE / "keypoints.json"),
        *("--mask", SAMPLE / "mask.png", "--out", out, "--format", "glb", "--clips", "idle"),
        *("--texture-size", "256", "--triangles", "3000", "--profile", "gltf"),
    ]
    code = "import sys; from exporter.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    return proc, out


@pytest.mark.slow
def test_build_without_validator_writes_and_says_so(tmp_path):
    proc, out = _build(tmp_path, ci=False)
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "gltf.khronos skipped" in notes[0] and "`npm ci`" in notes[0]
    validation = json.loads((out / "report.json").read_text())["validation"]
    assert validation["passed"]
    assert [(s["asset"], s["rule"]) for s in validation["skipped"]] == [
        ("character.glb", "gltf.khronos")
    ]
    assert validation["summary"]["skipped"] == 1


@pytest.mark.slow
def test_build_without_validator_fails_in_ci(tmp_path):
    proc, out = _build(tmp_path, ci=True)
    assert proc.returncode == 1, proc.stderr
    assert "gltf.khronos" in proc.stderr and not out.exists()
