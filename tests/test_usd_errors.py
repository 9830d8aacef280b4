"""Bad inputs and failing outputs: clear errors, nothing half-written, inputs untouched."""

from __future__ import annotations

import dataclasses
import zipfile

import numpy as np
import pytest
from pxr import Usd, UsdGeom
from test_usd_support import arm_swing, synthetic_character

from exporter.errors import InputError, OutputError, UsageError
from exporter.usd import ExportOptions, read_character, write_character


@pytest.fixture(scope="module")
def stick():
    ch = synthetic_character()
    return dataclasses.replace(ch, clips=(arm_swing(ch.skeleton),))


def _listing(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def test_existing_output_is_kept(stick, tmp_path):
    target = tmp_path / "c.usda"
    target.write_text("precious")
    with pytest.raises(OutputError, match="--overwrite"):
        write_character(stick, target, ExportOptions(split_clips=True))
    assert target.read_text() == "precious"
    assert _listing(tmp_path) == ["c.usda"]


def test_existing_texture_blocks_before_anything_is_written(stick, tmp_path):
    (tmp_path / "textures").mkdir()
    (tmp_path / "textures" / "c_normal.png").write_bytes(b"mine")
    with pytest.raises(OutputError, match=r"c_normal\.png"):
        write_character(stick, tmp_path / "c.usda")
    assert _listing(tmp_path) == ["textures", "textures/c_normal.png"]


def test_unwritable_location(stick, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="not writable"):
        write_character(stick, blocker / "sub" / "c.usdz")
    assert _listing(tmp_path) == ["file"]


def test_bad_extension_and_options(stick, tmp_path):
    with pytest.raises(UsageError, match=r"\.usda"):
        write_character(stick, tmp_path / "c.fbx")
    with pytest.raises(UsageError, match="up_axis"):
        ExportOptions(up_axis="X")
    with pytest.raises(UsageError, match="meters_per_unit"):
        ExportOptions(meters_per_unit=0.1)
    with pytest.raises(UsageError, match="influences"):
        ExportOptions(max_influences=6)
    assert _listing(tmp_path) == []


def test_inconsistent_character_is_a_programming_error(stick, tmp_path):
    bad_skin = dataclasses.replace(stick.skin, indices=stick.skin.indices + 100)
    with pytest.raises(ValueError, match="joint indices"):
        write_character(dataclasses.replace(stick, skin=bad_skin), tmp_path / "c.usda")
    parents = stick.skeleton.parents.copy()
    parents[1] = 5
    bad_skel = dataclasses.replace(stick.skeleton, parents=parents)
    with pytest.raises(ValueError, match="parents"):
        write_character(dataclasses.replace(stick, skeleton=bad_skel), tmp_path / "c.usda")
    short = dataclasses.replace(stick.clips[0], rotations=stick.clips[0].rotations[:, :3])
    with pytest.raises(ValueError, match="joints"):
        write_character(dataclasses.replace(stick, clips=(short,)), tmp_path / "c.usda")
    assert _listing(tmp_path) == []


def test_failure_while_packaging_leaves_nothing(stick, tmp_path, monkeypatch):
    import exporter.usd.writer as writer

    monkeypatch.setattr(writer.UsdUtils, "CreateNewARKitUsdzPackage", lambda *a: False)
    with pytest.raises(OutputError, match="package"):
        write_character(stick, tmp_path / "c.usdz", ExportOptions(split_clips=True))
    assert _listing(tmp_path) == []


def test_failure_while_writing_loose_layer_leaves_nothing(stick, tmp_path, monkeypatch):
    import exporter.usd.writer as writer

    def boom(*args):
        raise RuntimeError("disk full")

    monkeypatch.setattr(writer, "_write_clip_layer", boom)
    with pytest.raises(RuntimeError):
        write_character(stick, tmp_path / "c.usda", ExportOptions(split_clips=True))
    assert _listing(tmp_path) == []


def test_reader_rejects_bad_files(tmp_path, stick):
    with pytest.raises(InputError, match="does not exist"):
        read_character(tmp_path / "missing.usdz")
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not usd")
    with pytest.raises(InputError, match="cannot open"):
        read_character(junk)
    # a deflate-compressed package (made by a generic zip tool) cannot be opened by USD
    good = write_character(stick, tmp_path / "good" / "c.usdz")
    bad = tmp_path / "deflated.usdz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
    with pytest.raises(InputError, match="cannot open"):
        read_character(bad)
    # a stage without a skinned character
    plain = tmp_path / "plain.usda"
    stage = Usd.Stage.CreateNew(str(plain))
    UsdGeom.Xform.Define(stage, "/World")
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="SkelRoot"):
        read_character(plain)


def test_reader_rejects_non_triangle_meshes(stick, tmp_path):
    path = write_character(stick, tmp_path / "c.usda")
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
    counts[:2] = [4, 2]
    mesh.GetFaceVertexCountsAttr().Set(counts.tolist())
    stage.GetRootLayer().Export(str(tmp_path / "quads.usda"))
    with pytest.raises(InputError, match="triangles"):
        read_character(tmp_path / "quads.usda")
