"""The AR scene (`exporter.usd.scene`): the character in front of its photo's background plate.

Checked: the picture is the photo camera's image plane behind the whole character, so seen
from the camera its corners are the image corners and every texel lands on its own pixel;
it is cut at the floor; the package holds the plate, anchors to a horizontal plane and passes
the ARKit profile; bad requests are refused without writing.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from exporter.errors import OutputError, UsageError
from exporter.pipeline import template_character
from exporter.usd.scene import backdrop_quad, write_ar_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from make_synthetic import camera_for


@pytest.fixture(scope="module")
def character():
    ch = template_character(("walk",))
    cam = camera_for(np.asarray(ch.mesh.points, np.float64), 480, 720)
    yy, xx = np.mgrid[:720, :480]
    plate = np.stack([xx % 256, yy % 256, (xx + yy) % 256], -1).astype(np.uint8)
    return dataclasses.replace(ch, camera=cam, background=plate)


def test_backdrop_is_the_image_plane_cut_at_the_floor(character):
    cam = character.camera
    depth = float(cam.depth(np.asarray(character.mesh.points, np.float64)).max()) + 0.02
    pts, uvs = backdrop_quad(cam, depth)
    np.testing.assert_allclose(cam.depth(pts), depth, atol=1e-9)
    assert pts[:, 1].min() >= -1e-9  # nothing below the floor
    # Seen from the camera each corner sits where its UV points in the photo.
    px = np.stack([uvs[:, 0] * cam.width, (1.0 - uvs[:, 1]) * cam.height], 1)
    np.testing.assert_allclose(cam.project(pts), px, atol=1e-6)
    np.testing.assert_allclose(px[:2], [[0, 0], [cam.width, 0]], atol=1e-6)  # the top corners
    above = backdrop_quad(cam, depth, floor=-10.0)[1]  # a floor far below: the whole photo
    np.testing.assert_allclose(above[:, 1], [1, 1, 0, 0])


def test_scene_package(character, tmp_path):
    out = write_ar_scene(character, tmp_path / "scene.usdz")
    stage = Usd.Stage.Open(str(out))
    root = stage.GetDefaultPrim()
    assert "Preliminary_AnchoringAPI" in root.GetMetadata("apiSchemas").GetAddedOrExplicitItems()
    assert root.GetAttribute("preliminary:anchoring:type").Get() == "plane"
    assert root.GetAttribute("preliminary:planeAnchoring:alignment").Get() == "horizontal"
    quad = np.array(UsdGeom.Mesh.Get(stage, "/Character/Backdrop").GetPointsAttr().Get(), float)
    cam = character.camera
    # The whole character, in every clip frame too, stays in front of its picture.
    assert cam.depth(quad).min() > cam.depth(np.asarray(character.mesh.points, np.float64)).max()
    # Its face looks at the camera (counter-clockwise from the viewer's side).
    idx = list(UsdGeom.Mesh.Get(stage, "/Character/Backdrop").GetFaceVertexIndicesAttr().Get())
    a, b, c = quad[idx[0]], quad[idx[1]], quad[idx[2]]
    eye = cam.world_from_camera[:3, 3]
    assert np.dot(np.cross(b - a, c - a), eye - a) > 0
    from exporter.validate import validate

    report = validate([out], profiles=("arkit",))
    assert report.passed, report.to_dict()


def test_refused_without_photo_camera_or_plate_and_nothing_written(character, tmp_path):
    bare = dataclasses.replace(character, background=None)
    with pytest.raises(UsageError, match="background plate"):
        write_ar_scene(bare, tmp_path / "scene.usdz")
    with pytest.raises(UsageError, match=r"\.usdz"):
        write_ar_scene(character, tmp_path / "scene.usda")
    (tmp_path / "taken.usdz").write_bytes(b"x")
    with pytest.raises(OutputError):
        write_ar_scene(character, tmp_path / "taken.usdz")
    assert (tmp_path / "taken.usdz").read_bytes() == b"x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.usdz"]
