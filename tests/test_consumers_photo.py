"""A photo-built character (the shipped sample person) through every real consumer.

Builds `samples/person` once with the whole pipeline, then: the Khronos validator on its
.glb, Blender's USD and glTF importers (scene content, and Blender's deformation against
UsdSkel / our skinning), and three.js in headless Chromium seen through the photo camera
with the background plate (the paper's "walk out of the picture" view).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from characters import posed_points
from test_consumers_blender import FRAMES, blender_import, check_points, check_scene, usd_expected
from test_consumers_browser import character_pixels, drive, silhouette
from test_consumers_gltf_validator import validate

from exporter.gltf import write_glb
from exporter.usd import ExportOptions, write_character

pytestmark = [pytest.mark.consumers, pytest.mark.slow]
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "person"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from exporter.pipeline import BuildOptions, build

    if not (SAMPLE / "image.png").is_file():
        pytest.fail(f"the sample photo {SAMPLE / 'image.png'} is missing")
    options = BuildOptions(
        annotations=SAMPLE / "keypoints.json",
        mask=SAMPLE / "mask.png",
        texture_size=512,
        triangles=8000,
    )
    character = build(SAMPLE / "image.png", options).character
    folder = tmp_path_factory.mktemp("photo")
    glb = write_glb(character, folder / "character.glb")
    usdz = write_character(character, folder / "character.usdz", ExportOptions())
    if character.background is not None:
        cv2.imwrite(str(folder / "background.png"), character.background[..., ::-1])
    return character, glb, usdz


def test_validator(node, built):
    _, glb, _ = built
    (report,) = validate(node, glb)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]


def test_blender_usdz(bpy_python, built, tmp_path, debug_dir):
    c, _, usdz = built
    render = debug_dir / "blender_photo_usdz.png"
    report, points = blender_import(bpy_python, usdz, tmp_path, render, c.clips[0].fps)
    assert len(report["armatures"][0]["bones"]) == len(c.skeleton.names)
    check_scene(report, c)
    check_points(points, usd_expected(usdz))


def test_blender_glb(bpy_python, built, tmp_path):
    c, glb, _ = built
    report, points = blender_import(bpy_python, glb, tmp_path, None, c.clips[0].fps)
    check_scene(report, c)
    check_points(points, {f: posed_points(c, c.clips[0], f) for f in FRAMES})


def test_browser_photo_view(node, chromium, built, debug_dir):
    c, glb, _ = built
    result = drive(node, chromium, glb, debug_dir / "browser_photo")
    assert result["status"] == "loaded", result
    v = result["viewer"]
    assert v["bones"] == len(c.skeleton.names) and v["clips"] == len(c.clips)
    assert v["photoCamera"] and v["background"] == (c.background is not None)
    seen = character_pixels(result["shots"]["a"])
    expected, _ = silhouette(c, result["times"]["a"]["clipTime"], seen.shape)
    expected[:210, :190] = False
    iou = (seen & expected).sum() / (seen | expected).sum()
    assert iou > 0.9, f"IoU {iou:.3f} between three.js's view and our skinning"
    assert (seen ^ character_pixels(result["shots"]["b"])).sum() > 200
    assert np.isfinite(iou)
