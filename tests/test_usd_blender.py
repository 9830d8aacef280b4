"""Blender (as a module) imports our USD characters and deforms them as we do.

Drives tools/blender_import.py in the bpy environment (tools/setup_consumers.sh): Blender's
own USD importer builds the armature, skin and action; the evaluated (armature-deformed)
vertices at several frames must equal the project's linear blend skinning.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_usd_support import arm_swing, our_skinned_points, synthetic_character

from exporter.character import Character, Material
from exporter.usd import ExportOptions, write_character

pytestmark = pytest.mark.consumers
REPO = Path(__file__).resolve().parents[1]
FRAMES = (0, 15, 45)


def blender_import(bpy_python: Path, asset: Path, out: Path, render: Path | None = None):
    cmd = [str(bpy_python), str(REPO / "tools" / "blender_import.py"), str(asset)]
    cmd += ["--out", str(out / "report.json"), "--frames", ",".join(map(str, FRAMES))]
    cmd += ["--points", str(out / "points.npz")]
    if render is not None:
        cmd += ["--render", str(render)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    with np.load(out / "points.npz") as z:
        points = {k: z[k] for k in z.files}
    return report, points


@pytest.fixture(scope="module")
def template() -> Character:
    tpl = pytest.importorskip("exporter.body.template").load_template()
    body = tpl.shape()
    skel = body.skeleton()
    return Character("template", body.mesh(), body.skin, skel, Material(), (arm_swing(skel),))


@pytest.mark.parametrize(
    ("ext", "options"),
    [(".usda", ExportOptions()), (".usdz", ExportOptions(up_axis="Z", meters_per_unit=0.01))],
    ids=["Y-m-usda", "Z-cm-usdz"],
)
def test_blender_deforms_like_us(bpy_python, debug_dir, template, ext, options, tmp_path):
    asset = write_character(template, tmp_path / f"template{ext}", options)
    render = debug_dir / f"usd_blender_{options.up_axis}{ext[1:]}.png"
    report, points = blender_import(bpy_python, asset, tmp_path, render)
    (arm,) = report["armatures"]
    assert arm["bones"] == list(template.skeleton.names)
    assert arm["action"] == "arm_swing"
    (mesh,) = report["meshes"]
    assert mesh["vertices"] == len(template.mesh.points)
    assert any(m["type"] == "ARMATURE" for m in mesh["modifiers"])
    for f in FRAMES:
        ours = our_skinned_points(template, template.clips[0], f, ExportOptions())
        assert np.abs(points[f"mesh0_frame{f}"] - ours).max() < 1e-4, f"frame {f}"
    assert render.is_file()


def test_blender_imports_the_clip_a_split_layer_binds(bpy_python, tmp_path):
    stick = synthetic_character()
    clips = (
        arm_swing(stick.skeleton, name="slow"),
        arm_swing(stick.skeleton, name="fast", seconds=1, fps=24),
    )
    stick = dataclasses.replace(stick, clips=clips)
    main = write_character(stick, tmp_path / "stick.usda", ExportOptions(split_clips=True))
    report, points = blender_import(bpy_python, main.with_name("stick_fast.usda"), tmp_path)
    (arm,) = report["armatures"]
    assert arm["action"] == "fast"
    # the layer runs at the clip's 24 fps: Blender's frames are the clip's frames
    assert (report["frame_start"], report["frame_end"]) == (0, 24)
    (mesh,) = report["meshes"]
    assert mesh["uv_layers"] and mesh["images"]  # UVs and the base colour texture came along
    for f in (0, 15):
        ours = our_skinned_points(stick, clips[1], f, ExportOptions())
        assert np.abs(points[f"mesh0_frame{f}"] - ours).max() < 1e-4, f"frame {f}"
