"""`wakeup convert`: USD <-> glb through `Character`, keeping what the formats carry."""

from __future__ import annotations

import numpy as np
import pytest
from characters import posed_points, synthetic_character

from exporter.cli import main
from exporter.errors import InputError, OutputError, UsageError
from exporter.gltf import read_glb, write_glb
from exporter.usd import read_character, write_character


def same_character(a, b, atol=1e-5) -> None:
    assert a.skeleton.names == b.skeleton.names
    np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    np.testing.assert_allclose(a.mesh.points, b.mesh.points, atol=atol)
    assert [k.name for k in a.clips] == [k.name for k in b.clips]
    for ka, kb in zip(a.clips, b.clips, strict=True):
        assert ka.frame_count == kb.frame_count and ka.fps == pytest.approx(kb.fps)
        for f in (0, ka.frame_count // 2):
            np.testing.assert_allclose(posed_points(a, ka, f), posed_points(b, kb, f), atol=atol)
    np.testing.assert_array_equal(a.material.base_color_texture, b.material.base_color_texture)


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
def test_usd_to_glb(tmp_path, ext):
    c = synthetic_character()
    src = write_character(c, tmp_path / f"hero{ext}")
    out = tmp_path / "hero.glb"
    assert main(["convert", str(src), str(out)]) == 0
    same_character(read_glb(out), read_character(src))
    assert read_glb(out).camera is not None


def test_glb_to_usd_and_back(tmp_path):
    c = synthetic_character()
    glb = write_glb(c, tmp_path / "hero.glb")
    usd = tmp_path / "hero.usdz"
    assert main(["convert", str(glb), str(usd)]) == 0
    same_character(read_character(usd), c)
    again = tmp_path / "again.glb"
    assert main(["convert", str(usd), str(again)]) == 0
    same_character(read_glb(again), c)


def test_glb_to_z_up_usd(tmp_path):
    glb = write_glb(synthetic_character(), tmp_path / "hero.glb")
    out = tmp_path / "hero_z.usda"
    assert main(["convert", str(glb), str(out), "--up-axis", "Z"]) == 0
    assert 'upAxis = "Z"' in out.read_text()
    same_character(read_character(out), synthetic_character())


def test_errors(tmp_path, capsys):
    glb = write_glb(synthetic_character(), tmp_path / "hero.glb")
    cases = [
        ([str(glb), str(tmp_path / "x.glb")], UsageError, "both are glTF"),
        ([str(glb), str(tmp_path / "x.fbx")], UsageError, "OUT must end in"),
        ([str(tmp_path / "x.obj"), str(tmp_path / "x.glb")], UsageError, "IN must be"),
        ([str(tmp_path / "missing.usda"), str(tmp_path / "x.glb")], InputError, "does not exist"),
        ([str(glb), str(glb.with_suffix(".usda"))], None, ""),
        ([str(glb), str(glb.with_suffix(".usda"))], OutputError, "--overwrite"),
    ]
    for argv, error, text in cases:
        code = main(["convert", *argv])
        err = capsys.readouterr().err
        if error is None:
            assert code == 0, err
        else:
            assert code == error.exit_code and text in err, (argv, err)
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF" + b"\x00" * 40)
    assert main(["convert", str(bad), str(tmp_path / "bad.usda")]) == InputError.exit_code
    assert not (tmp_path / "bad.usda").exists()
