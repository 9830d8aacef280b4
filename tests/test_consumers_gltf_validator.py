"""Khronos glTF-Validator (npm `gltf-validator`) on every kind of .glb we write."""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest
from characters import synthetic_character, template_character

from exporter.gltf import write_glb
from exporter.gltf.container import pack_glb, unpack_glb

pytestmark = pytest.mark.consumers
REPO = Path(__file__).resolve().parents[1]


def validate(node: str, *paths) -> list[dict]:
    out = subprocess.run(
        [node, str(REPO / "tools" / "browser_validate_gltf.mjs"), *map(str, paths)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return [json.loads(line) for line in out.stdout.splitlines() if line.strip()]


def _summary(report: dict) -> str:
    return "\n".join(
        f"{m['code']} {m.get('pointer', '')}: {m['message']}" for m in report["messages"]
    )


def test_validator_catches_a_broken_file(node, tmp_path):
    """The harness itself can fail: a glb with non-normalised weights must report errors."""
    path = tmp_path / "broken.glb"
    doc, binary = unpack_glb(write_glb(synthetic_character(), path).read_bytes())
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    attrs["WEIGHTS_0"] = attrs["NORMAL"]  # wrong type and not normalised: errors
    path.write_bytes(pack_glb(doc, binary))
    (report,) = validate(node, path)
    assert report["numErrors"] > 0


@pytest.mark.parametrize("variant", ["synthetic", "no_camera_no_textures", "eight_influences"])
def test_our_glb_has_no_errors_or_warnings(node, tmp_path, variant):
    c = synthetic_character()
    kwargs = {}
    if variant == "no_camera_no_textures":
        c = replace(
            c,
            camera=None,
            material=replace(c.material, base_color_texture=None, normal_texture=None),
        )
    elif variant == "eight_influences":
        kwargs["max_influences"] = 8
    path = write_glb(c, tmp_path / f"{variant}.glb", **kwargs)
    (report,) = validate(node, path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, _summary(report)
    assert report["info"]["hasSkins"] and report["info"]["animationCount"] == len(c.clips)


def test_template_glb_has_no_errors_or_warnings(node, tmp_path):
    c = template_character()
    path = write_glb(c, tmp_path / "template.glb")
    (report,) = validate(node, path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, _summary(report)
    assert report["info"]["maxInfluences"] == 4
