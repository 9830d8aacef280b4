"""USD evaluates our characters as we do: UsdSkel's own skinning of the written stage equals
the project's linear blend skinning, the bind pose is the mesh, the photo camera projects
like `PhotoCamera`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom
from test_usd_support import (
    arm_swing,
    our_skinned_points,
    synthetic_character,
    usd_skinned_points,
)

from exporter.character import Character, Material, Skin
from exporter.usd import ExportOptions, write_character
from exporter.usd.options import WorldConversion

SETTINGS = [
    ExportOptions(),
    ExportOptions(up_axis="Z", meters_per_unit=0.01),
    ExportOptions(up_axis="Z", meters_per_unit=1.0),
    ExportOptions(up_axis="Y", meters_per_unit=0.01, max_influences=8),
]
FRAMES = (0, 7, 15, 22, 45, 60)


def _ids(o: ExportOptions) -> str:
    return f"{o.up_axis}-{o.meters_per_unit:g}m-{o.max_influences}"


@pytest.fixture(scope="module")
def stick() -> Character:
    ch = synthetic_character()
    return dataclasses.replace(ch, clips=(arm_swing(ch.skeleton),))


@pytest.fixture(scope="module")
def template() -> Character:
    tpl = pytest.importorskip("exporter.body.template").load_template()
    body = tpl.shape(max_influences=8)
    skeleton = body.skeleton()
    return Character(
        "template", body.mesh(), body.skin, skeleton, Material(), (arm_swing(skeleton),)
    )


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
@pytest.mark.parametrize("options", SETTINGS, ids=_ids)
def test_usd_skinning_matches_ours_synthetic(stick, options, ext, tmp_path):
    path = write_character(stick, tmp_path / f"stick{ext}", options)
    stage = Usd.Stage.Open(str(path))
    for f in FRAMES:
        usd = usd_skinned_points(stage, f) * options.meters_per_unit
        ours = our_skinned_points(stick, stick.clips[0], f, options) * options.meters_per_unit
        assert np.abs(usd - ours).max() < 1e-4, f"frame {f}"


@pytest.mark.parametrize("options", SETTINGS[:2], ids=_ids)
def test_usd_skinning_matches_ours_template(template, options, tmp_path):
    options = dataclasses.replace(options, max_influences=4)
    # our reference skins with the same top-4 the file stores
    from exporter.usd.skel import limit_influences

    idx, w = limit_influences(template.skin, 4)
    ref = dataclasses.replace(
        template, skin=dataclasses.replace(template.skin, indices=idx, weights=w)
    )
    path = write_character(template, tmp_path / "template.usda", options)
    stage = Usd.Stage.Open(str(path))
    clip = template.clips[0]
    for f in (0, 15, 30, 45):
        usd = usd_skinned_points(stage, f) * options.meters_per_unit
        ours = our_skinned_points(ref, clip, f, options) * options.meters_per_unit
        assert np.abs(usd - ours).max() < 1e-4, f"frame {f}"


def test_clip_moves_the_hands(template, tmp_path):
    """The arm swing visibly moves the arms: hand vertices move by more than 5 cm."""
    path = write_character(template, tmp_path / "template.usdz")
    stage = Usd.Stage.Open(str(path))
    bind = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body")).GetPointsAttr().Get())
    posed = usd_skinned_points(stage, 15)
    hand = template.skeleton.names.index("hand_l")
    on_hand = template.skin.indices[:, 0] == hand
    assert on_hand.sum() > 50
    assert np.linalg.norm(posed - bind, axis=1)[on_hand].min() > 0.05
    feet = template.skin.indices[:, 0] == template.skeleton.names.index("foot_l")
    # the legs only follow the root's 5 cm bob
    np.testing.assert_allclose(posed[feet] - bind[feet], [[0.0, 0.05, 0.0]] * feet.sum(), atol=1e-5)


@pytest.mark.parametrize("options", SETTINGS[:2], ids=_ids)
def test_bind_pose_is_the_mesh_exactly(template, options, tmp_path):
    path = write_character(template, tmp_path / "t.usdc", options)
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    pts = np.array(mesh.GetPointsAttr().Get(), np.float32)
    conv = WorldConversion.from_options(options)
    expected = conv.points(template.mesh.points).astype(np.float32)
    np.testing.assert_array_equal(pts, expected)
    if options.up_axis == "Y" and options.meters_per_unit == 1.0:
        np.testing.assert_array_equal(pts, template.mesh.points)
    faces = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    np.testing.assert_array_equal(faces, template.mesh.faces)
    # skinning with the pose at bind (the bind transforms themselves) leaves the mesh alone
    from pxr import UsdSkel

    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    bind = skel.GetBindTransformsAttr().Get()
    query = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    query.Populate(root, Usd.TraverseInstanceProxies())
    skinning = query.GetSkinningQuery(mesh.GetPrim())
    points = mesh.GetPointsAttr().Get()
    identity = [Gf.Matrix4d(1.0)] * len(bind)
    assert skinning.ComputeSkinnedPoints(identity, points, 0)
    np.testing.assert_allclose(np.array(points), pts, atol=1e-6 / options.meters_per_unit)


@pytest.mark.parametrize("options", SETTINGS[:3], ids=_ids)
def test_photo_camera_reproduces_the_photo(stick, options, tmp_path):
    """Projecting through USD's camera (Gf.Camera frustum) lands on PhotoCamera.project."""
    path = write_character(stick, tmp_path / "stick.usda", options)
    stage = Usd.Stage.Open(str(path))
    gf = UsdGeom.Camera(stage.GetPrimAtPath("/Character/PhotoCamera")).GetCamera(0)
    frustum = gf.frustum
    view = np.array(frustum.ComputeViewMatrix())
    proj = np.array(frustum.ComputeProjectionMatrix())
    cam = stick.camera
    pts = stick.mesh.points.astype(np.float64)
    exported = WorldConversion.from_options(options).points(pts)
    h = np.c_[exported, np.ones(len(pts))] @ view @ proj  # row vectors
    ndc = h[:, :2] / h[:, 3:4]
    pixels = np.stack([(ndc[:, 0] + 1) / 2 * cam.width, (1 - ndc[:, 1]) / 2 * cam.height], axis=1)
    np.testing.assert_allclose(pixels, cam.project(pts), atol=1e-3)


@pytest.mark.parametrize("options", SETTINGS[:2], ids=_ids)
def test_usd_skinning_matches_ours_builtin_clips(template, options, tmp_path):
    """The motion room's built-in clips (every joint moving, root translation) too."""
    motion = pytest.importorskip("exporter.motion")
    skeleton = template.skeleton
    clips = tuple(motion.builtin_clip(n, skeleton) for n in ("walk", "jump"))
    from exporter.usd.skel import limit_influences

    idx, w = limit_influences(template.skin, 4)
    ch = dataclasses.replace(template, skin=Skin(idx, w), clips=clips)
    path = write_character(ch, tmp_path / "t.usdc", options)
    stage = Usd.Stage.Open(str(path))
    vset = stage.GetDefaultPrim().GetVariantSet("clip")
    for clip in clips:
        vset.SetVariantSelection(clip.name)
        for f in range(0, clip.frame_count, max(1, clip.frame_count // 3)):
            usd = usd_skinned_points(stage, f * 30.0 / clip.fps) * options.meters_per_unit
            ours = our_skinned_points(ch, clip, f, options) * options.meters_per_unit
            assert np.abs(usd - ours).max() < 1e-4, (clip.name, f)
