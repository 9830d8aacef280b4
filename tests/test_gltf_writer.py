"""The .glb writer and reader: layout rules the spec and engines need, round trip, bytes."""

from __future__ import annotations

import numpy as np
import pytest
from characters import posed_points, synthetic_character

from exporter.character import Skin
from exporter.errors import InputError, OutputError
from exporter.geometry import vertex_tangents
from exporter.gltf import glb_bytes, read_glb, write_glb
from exporter.gltf.container import read_accessor, unpack_glb
from exporter.gltf.writer import normalized_influences


@pytest.fixture(scope="module")
def glb(tmp_path_factory):
    path = tmp_path_factory.mktemp("glb") / "synthetic.glb"
    write_glb(synthetic_character(), path)
    return path


def test_deterministic_bytes():
    c = synthetic_character()
    assert glb_bytes(c) == glb_bytes(c)


def test_layout(glb):
    doc, binary = unpack_glb(glb.read_bytes())
    c = synthetic_character()
    nodes = doc["nodes"]
    mesh_node = nodes[0]
    # skinned mesh node: a scene root, no transform
    assert set(mesh_node) == {"name", "mesh", "skin"}
    assert 0 in doc["scenes"][0]["nodes"]
    assert all(0 not in n.get("children", []) for n in nodes)
    skin = doc["skins"][0]
    assert [nodes[j]["name"] for j in skin["joints"]] == list(c.skeleton.names)
    ibm = read_accessor(doc, binary, skin["inverseBindMatrices"])
    np.testing.assert_allclose(
        ibm @ c.skeleton.bind_world, np.tile(np.eye(4), (6, 1, 1)), atol=1e-6
    )
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert {"POSITION", "NORMAL", "TEXCOORD_0", "TANGENT", "JOINTS_0", "WEIGHTS_0"} <= set(attrs)
    assert "JOINTS_1" not in attrs
    w = read_accessor(doc, binary, attrs["WEIGHTS_0"]).astype(np.float64)
    nonzero = (w > 0).sum(axis=1)
    assert np.all(np.abs(w.sum(axis=1) - 1.0) <= 2e-7 * nonzero)
    j = read_accessor(doc, binary, attrs["JOINTS_0"])
    assert np.all(j[w == 0] == 0)
    # one animation per clip, LINEAR, times strictly increasing
    assert [a["name"] for a in doc["animations"]] == [k.name for k in c.clips]
    for anim in doc["animations"]:
        for s in anim["samplers"]:
            assert s["interpolation"] == "LINEAR"
            t = read_accessor(doc, binary, s["input"])
            assert np.all(np.diff(t) > 0)
    assert doc["cameras"][0]["type"] == "perspective"
    assert doc["materials"][0]["normalTexture"]["index"] == 1


def test_round_trip(glb):
    c, r = synthetic_character(), read_glb(glb)
    assert r.skeleton.names == c.skeleton.names
    np.testing.assert_array_equal(r.skeleton.parents, c.skeleton.parents)
    np.testing.assert_allclose(r.skeleton.rest_local, c.skeleton.rest_local, atol=1e-6)
    np.testing.assert_allclose(r.skeleton.bind_world, c.skeleton.bind_world, atol=1e-5)
    np.testing.assert_array_equal(r.mesh.points, c.mesh.points)
    np.testing.assert_array_equal(r.mesh.faces, c.mesh.faces)
    np.testing.assert_allclose(r.mesh.uvs, c.mesh.uvs, atol=1e-7)
    np.testing.assert_array_equal(r.material.base_color_texture, c.material.base_color_texture)
    np.testing.assert_array_equal(r.material.normal_texture, c.material.normal_texture)
    assert [(k.name, k.frame_count, k.fps, k.loop) for k in r.clips] == [
        (k.name, k.frame_count, k.fps, k.loop) for k in c.clips
    ]
    for a, b in zip(r.clips, c.clips, strict=True):
        for f in (0, a.frame_count // 2, a.frame_count - 1):
            np.testing.assert_allclose(posed_points(r, a, f), posed_points(c, b, f), atol=1e-5)
    cam = r.camera
    assert (cam.width, cam.height, cam.focal_px, cam.principal) == (
        c.camera.width,
        c.camera.height,
        c.camera.focal_px,
        c.camera.principal,
    )
    np.testing.assert_allclose(cam.world_from_camera, c.camera.world_from_camera, atol=1e-6)


def test_influences_normalised_and_merged():
    skin = Skin(
        indices=np.array([[3, 3, 1, 2, 5], [0, 1, 2, 3, 4]], np.int32),
        weights=np.array([[0.3, 0.3, 0.2, 0.1, 0.1], [0.1, 0.1, 0.1, 0.1, 0.1]], np.float32),
    )
    idx, w = normalized_influences(skin, 4)
    assert idx[0, 0] == 3 and w[0, 0] == pytest.approx(0.6 / 1.0, abs=1e-6)
    assert 3 not in idx[0, 1:]
    assert np.all(np.abs(w.astype(np.float64).sum(1) - 1) < 1.2e-7)
    assert np.all(w[:, :-1] >= w[:, 1:])


def test_tangents_follow_uv_axes():
    c = synthetic_character()
    t = vertex_tangents(c.mesh.points, c.mesh.faces, c.mesh.normals, c.mesh.uvs)
    assert np.allclose(np.linalg.norm(t[:, :3], axis=1), 1, atol=1e-6)
    assert set(np.unique(t[:, 3])) <= {-1.0, 1.0}
    assert np.abs(np.sum(t[:, :3] * c.mesh.normals, axis=1)).max() < 1e-5
    side = np.abs(c.mesh.normals[:, 1]) < 0.5  # on the side, +u runs around the cylinder
    around = np.cross([0.0, 1.0, 0.0], c.mesh.normals[side])
    assert np.all(np.sum(t[side, :3] * around, axis=1) > 0.99)


def test_inconsistent_character_is_an_input_error(tmp_path):
    c = synthetic_character()
    bad = Skin(indices=c.skin.indices[:-1], weights=c.skin.weights[:-1])
    from dataclasses import replace

    with pytest.raises(InputError, match="inconsistent"):
        write_glb(replace(c, skin=bad), tmp_path / "x.glb")
    assert not (tmp_path / "x.glb").exists()


def test_existing_output_needs_overwrite(tmp_path):
    path = tmp_path / "a.glb"
    write_glb(synthetic_character(), path)
    with pytest.raises(OutputError):
        write_glb(synthetic_character(), path, overwrite=False)


def test_not_a_glb_is_an_input_error(tmp_path):
    path = tmp_path / "a.glb"
    path.write_bytes(b"hello world, not gltf at all")
    with pytest.raises(InputError, match="not a glTF character"):
        read_glb(path)


def test_scale_channels_and_large_meshes(tmp_path):
    from dataclasses import replace

    c = synthetic_character()
    clip = c.clips[0]
    scales = np.ones(clip.translations.shape, np.float32)
    scales[:, 5] = np.linspace(1.0, 1.5, clip.frame_count)[:, None]
    scaled = replace(clip, scales=scales)
    doc, _ = unpack_glb(glb_bytes(replace(c, clips=(scaled,))))
    paths = [ch["target"]["path"] for ch in doc["animations"][0]["channels"]]
    assert paths.count("scale") == len(c.skeleton.names)
    path = tmp_path / "s.glb"
    path.write_bytes(glb_bytes(replace(c, clips=(scaled,))))
    back = read_glb(path).clips[0]
    np.testing.assert_allclose(back.scales, scales, atol=1e-6)
    # more than 65534 points: 32-bit indices (0xFFFF is primitive restart)
    n = 70000
    m = c.mesh
    reps = -(-n // len(m.points))
    big_mesh = replace(
        m,
        points=np.tile(m.points, (reps, 1)),
        normals=np.tile(m.normals, (reps, 1)),
        uvs=np.tile(m.uvs, (reps, 1)),
        faces=np.vstack([m.faces + k * len(m.points) for k in range(reps)]),
    )
    big_skin = Skin(np.tile(c.skin.indices, (reps, 1)), np.tile(c.skin.weights, (reps, 1)))
    doc, _ = unpack_glb(glb_bytes(replace(c, mesh=big_mesh, skin=big_skin, clips=())))
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["indices"]]["componentType"] == 5125


def test_mirrored_joint_is_rejected(tmp_path):
    from dataclasses import replace

    c = synthetic_character()
    rest = c.skeleton.rest_local.copy()
    rest[3, :3, 0] *= -1
    with pytest.raises(InputError, match="mirrored"):
        glb_bytes(replace(c, skeleton=replace(c.skeleton, rest_local=rest)))
