"""Blender (as a module, its own venv) imports our .usda/.usdz/.glb: the rig, the skinned
mesh, UVs, textures and animation arrive, and Blender's own deformation of the mesh matches
UsdSkel (USD) or our linear blend skinning (glTF) within 1 mm."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from characters import posed_points, synthetic_character, template_character
from pxr import Usd

from exporter.character import Character
from exporter.gltf import write_glb
from exporter.usd import ExportOptions, write_character
from exporter.usd.preview import usd_skinned_points

pytestmark = pytest.mark.consumers
REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "tools" / "blender_import.py"
FRAMES = (0, 5, 10)
TOLERANCE = 1e-3  # metres


def blender_import(
    bpy_python: Path,
    asset: Path,
    work: Path,
    render: Path | None,
    fps: float,
    export_glb: Path | None = None,
):
    """Run tools/blender_import.py on `asset`; returns (report, {frame: points})."""
    report, points = work / f"{asset.name}.json", work / f"{asset.name}.npz"
    cmd = [str(bpy_python), str(SCRIPT), str(asset), "--out", str(report), "--points", str(points)]
    cmd += ["--frames", ",".join(map(str, FRAMES)), "--fps", str(fps)]
    if render is not None:
        cmd += ["--render", str(render)]
    if export_glb is not None:
        cmd += ["--export-glb", str(export_glb)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=work)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = np.load(points)
    return json.loads(report.read_text()), {f: data[f"mesh0_frame{f}"] for f in FRAMES}


def check_scene(report: dict, character: Character) -> None:
    """One armature with the rig's bones, one skinned, UV-mapped, textured mesh, an action."""
    names = character.skeleton.names
    (arm,) = report["armatures"]
    assert sorted(arm["bones"]) == sorted(names)
    (mesh,) = report["meshes"]
    assert mesh["vertices"] == len(character.mesh.points)
    assert {"type": "ARMATURE", "object": arm["name"]} in mesh["modifiers"]
    used = {names[j] for j in np.unique(character.skin.indices[character.skin.weights > 1e-5])}
    assert used <= set(mesh["vertex_groups"])
    assert mesh["uv_layers"]
    base = [i for i in mesh["images"] if "Base Color" in i["links"]]
    assert base and base[0]["has_data"]
    tex = character.material.base_color_texture
    assert base[0]["size"] == [tex.shape[1], tex.shape[0]]
    assert arm["action"] is not None
    action = next(a for a in report["actions"] if a["name"] == arm["action"])
    assert action["moving_fcurves"] > 0 and action["keyframes"] > 0
    assert arm["pose_motion"] > 1e-2  # the keyframes really move the bones


def check_points(blender: dict, expected: dict) -> None:
    for f in FRAMES:
        err = np.abs(blender[f] - expected[f]).max()
        assert err < TOLERANCE, f"frame {f}: Blender's skinning differs by {err * 1000:.3f} mm"
    # and the frames differ from each other, so the check is about animation
    assert np.abs(expected[FRAMES[0]] - expected[FRAMES[-1]]).max() > 0.01


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("blender")


@pytest.fixture(scope="module")
def template():
    return template_character()


def usd_expected(path: Path) -> dict:
    stage = Usd.Stage.Open(str(path))
    return {f: usd_skinned_points(stage, float(f)) for f in FRAMES}


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
def test_blender_imports_synthetic_usd(bpy_python, work, ext):
    c = synthetic_character()
    folder = work / f"syn{ext[1:]}"
    folder.mkdir()
    path = write_character(c, folder / f"synthetic{ext}")
    report, points = blender_import(bpy_python, path, work, None, c.clips[0].fps)
    check_scene(report, c)
    check_points(points, usd_expected(path))


def test_blender_imports_synthetic_glb(bpy_python, work):
    c = synthetic_character()
    path = write_glb(c, work / "synthetic.glb")
    report, points = blender_import(bpy_python, path, work, None, c.clips[0].fps)
    check_scene(report, c)
    assert sorted(t for t in report["armatures"][0]["nla_tracks"]) == sorted(
        k.name for k in c.clips
    )
    check_points(points, {f: posed_points(c, c.clips[0], f) for f in FRAMES})


@pytest.mark.parametrize("ext", [".usdz", ".glb"])
def test_blender_imports_template(bpy_python, work, debug_dir, template, ext):
    """The real 53-joint template; Blender renders it headless (debug picture)."""
    c = template
    folder = work / f"template{ext[1:]}"
    folder.mkdir()
    render = debug_dir / f"blender_template_{ext[1:]}.png"
    if ext == ".glb":
        path = write_glb(c, folder / "template.glb")
        expected = {f: posed_points(c, c.clips[0], f) for f in FRAMES}
    else:
        path = write_character(c, folder / f"template{ext}", ExportOptions())
        expected = usd_expected(path)
    report, points = blender_import(bpy_python, path, work, render, c.clips[0].fps)
    assert len(report["armatures"][0]["bones"]) == 53
    check_scene(report, c)
    check_points(points, expected)
    assert render.is_file() and render.stat().st_size > 1000
    import cv2

    img = cv2.imread(str(render)).astype(np.int16)
    background = np.median(img[:5].reshape(-1, 3), axis=0)
    figure = np.abs(img - background).sum(axis=2) > 40
    assert figure.mean() > 0.03, "the render shows almost nothing but background"
    shutil.copy(work / f"{path.name}.json", debug_dir / f"blender_template_{ext[1:]}.json")


def test_blender_glb_export_reads_back(bpy_python, work):
    """USD -> Blender -> Blender's glTF exporter -> our reader: the same animated skin."""
    from scipy.spatial import cKDTree

    from exporter.gltf import read_glb

    c = synthetic_character()
    folder = work / "roundtrip"
    folder.mkdir()
    usdz = write_character(c, folder / "synthetic.usdz")
    exported = folder / "from_blender.glb"
    blender_import(bpy_python, usdz, work, None, c.clips[0].fps, export_glb=exported)
    back = read_glb(exported)
    assert back.skeleton.names == c.skeleton.names
    (clip,) = back.clips  # Blender exports the bound clip only
    assert clip.name == c.clips[0].name and clip.frame_count == c.clips[0].frame_count
    assert clip.fps == c.clips[0].fps
    dist, original = cKDTree(c.mesh.points).query(back.mesh.points)
    assert dist.max() < 1e-5  # every exported vertex is one of ours
    for f in FRAMES:
        err = np.abs(posed_points(back, clip, f) - posed_points(c, c.clips[0], f)[original]).max()
        assert err < TOLERANCE, f"frame {f}: {err * 1000:.3f} mm"
