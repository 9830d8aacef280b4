"""Reading back what we wrote gives the same character, and writing is deterministic."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_usd_support import arm_swing, synthetic_character

from exporter.character import Provenance
from exporter.usd import ExportOptions, read_character, write_character


@pytest.fixture(scope="module")
def stick():
    ch = synthetic_character()
    return dataclasses.replace(
        ch,
        clips=(
            arm_swing(ch.skeleton, name="swing"),
            dataclasses.replace(
                arm_swing(ch.skeleton, name="Fast Swing!", seconds=1.0, fps=24.0), loop=True
            ),
        ),
        provenance=Provenance("0.1.0", "ab" * 32, {"photo": "x.jpg", "k": 3}),
    )


def _dense(skin, joints):
    d = np.zeros((skin.indices.shape[0], joints))
    np.add.at(d, (np.arange(len(d))[:, None], skin.indices), skin.weights)
    return d


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
@pytest.mark.parametrize(
    "options", [ExportOptions(), ExportOptions(up_axis="Z", meters_per_unit=0.01)], ids=["Y", "Z"]
)
def test_round_trip(stick, options, ext, tmp_path):
    back = read_character(write_character(stick, tmp_path / f"c{ext}", options))
    assert back.name == stick.name
    np.testing.assert_allclose(back.mesh.points, stick.mesh.points, atol=1e-6)
    np.testing.assert_array_equal(back.mesh.faces, stick.mesh.faces)
    np.testing.assert_allclose(back.mesh.normals, stick.mesh.normals, atol=1e-6)
    np.testing.assert_array_equal(back.mesh.uvs, stick.mesh.uvs)
    j = len(stick.skeleton.names)
    np.testing.assert_allclose(_dense(back.skin, j), _dense(stick.skin, j), atol=1e-6)
    assert back.skeleton.names == stick.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, stick.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.bind_world, stick.skeleton.bind_world, atol=1e-9)
    np.testing.assert_allclose(back.skeleton.rest_local, stick.skeleton.rest_local, atol=1e-9)
    m, m0 = back.material, stick.material
    np.testing.assert_array_equal(m.base_color_texture, m0.base_color_texture)
    np.testing.assert_array_equal(m.normal_texture, m0.normal_texture)
    assert m.roughness == pytest.approx(m0.roughness) and m.metallic == pytest.approx(m0.metallic)
    assert [c.name for c in back.clips] == ["swing", "Fast Swing!"]
    for c, c0 in zip(back.clips, stick.clips, strict=True):
        assert c.fps == c0.fps and c.loop == c0.loop and c.frame_count == c0.frame_count
        angle = (
            Rotation.from_quat(c.rotations.reshape(-1, 4), scalar_first=True).inv()
            * Rotation.from_quat(c0.rotations.reshape(-1, 4), scalar_first=True)
        ).magnitude()
        assert angle.max() < 1e-5
        np.testing.assert_allclose(c.translations, c0.translations, atol=1e-6)
    cam, cam0 = back.camera, stick.camera
    assert (cam.width, cam.height) == (cam0.width, cam0.height)
    assert cam.focal_px == pytest.approx(cam0.focal_px)
    np.testing.assert_allclose(cam.principal, cam0.principal, atol=1e-6)
    np.testing.assert_allclose(cam.world_from_camera, cam0.world_from_camera, atol=1e-9)
    assert back.provenance == stick.provenance


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
def test_byte_identical_reexport(stick, ext, tmp_path):
    options = ExportOptions(split_clips=True)
    digests = []
    for run in ("a", "b"):
        main = write_character(stick, tmp_path / run / f"c{ext}", options)
        files = sorted(p for p in main.parent.rglob("*") if p.is_file())
        digests.append(
            {p.relative_to(main.parent).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
             for p in files}
        )  # fmt: skip
    assert digests[0] == digests[1]
    assert len(digests[0]) >= 3  # main layer + split layers (+ textures unless packaged)


def test_overwrite_replaces_in_place(stick, tmp_path):
    path = write_character(stick, tmp_path / "c.usda")
    first = path.read_bytes()
    smaller = dataclasses.replace(stick, clips=stick.clips[:1])
    write_character(smaller, path, ExportOptions(overwrite=True))
    assert path.read_bytes() != first
    assert [c.name for c in read_character(path).clips] == ["swing"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "c.animation.usdc",
        "c.geometry.usdc",
        "c.usda",
        "textures",
    ]


def test_per_clip_layer_holds_only_its_clip(stick, tmp_path):
    main = write_character(stick, tmp_path / "c.usdz", ExportOptions(split_clips=True))
    back = read_character(main.with_name("c_Fast_Swing_.usda"))
    assert [c.name for c in back.clips] == ["Fast Swing!"]
    np.testing.assert_allclose(back.mesh.points, stick.mesh.points, atol=1e-6)


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
def test_shared_test_character(ext, tmp_path):
    """The project-wide test character (tests/characters.py) survives the trip too, and
    USD skins it like the shared reference skinning does."""
    characters = pytest.importorskip("characters")
    from pxr import Usd
    from test_usd_support import usd_skinned_points, validation_errors

    ch = characters.synthetic_character()
    path = write_character(ch, tmp_path / f"shared{ext}", ExportOptions(split_clips=True))
    assert validation_errors(path) == []
    back = read_character(path)
    assert [c.name for c in back.clips] == [c.name for c in ch.clips]
    np.testing.assert_array_equal(back.mesh.uvs, ch.mesh.uvs)
    stage = Usd.Stage.Open(str(path))
    clip = ch.clips[0]
    for f in range(0, clip.frame_count, max(1, clip.frame_count // 4)):
        ref = characters.posed_points(ch, clip, f)
        assert np.abs(usd_skinned_points(stage, f) - ref).max() < 1e-4


def test_reader_maps_a_mesh_joint_order(stick, tmp_path):
    """A mesh with its own `skel:joints` order (allowed by UsdSkel) reads back the same."""
    from pxr import Usd, UsdSkel, Vt

    path = write_character(stick, tmp_path / "c.usda")
    stage = Usd.Stage.Open(str(path))
    body = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Character/Body"))
    joints = list(stick.skeleton.paths)[::-1]
    body.CreateJointsAttr(Vt.TokenArray(joints))
    idx = np.array(body.GetJointIndicesPrimvar().Get())
    mapped = (len(joints) - 1 - idx).astype(np.int32)
    body.GetJointIndicesPrimvar().Set(Vt.IntArray.FromNumpy(mapped))
    stage.GetRootLayer().Export(str(tmp_path / "mapped.usda"))
    back = read_character(tmp_path / "mapped.usda")
    j = len(joints)
    np.testing.assert_allclose(_dense(back.skin, j), _dense(stick.skin, j), atol=1e-6)


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
def test_overwrite_while_a_stage_is_open(stick, ext, tmp_path):
    """A stage opened before an overwrite (a notebook, a pipeline server) does not make the
    next read see the old file: USD's layer registry is refreshed."""
    from pxr import Usd

    path = write_character(stick, tmp_path / f"c{ext}")
    held = Usd.Stage.Open(str(path))
    one = dataclasses.replace(stick, clips=stick.clips[1:])
    write_character(one, path, ExportOptions(overwrite=True))
    assert [c.name for c in read_character(path).clips] == ["Fast Swing!"]
    assert held.GetPrimAtPath("/Character/Animations/swing").IsValid() is False
