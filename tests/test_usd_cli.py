"""`wakeup template`: the command's outputs, errors and exit codes, and its debug renders."""

from __future__ import annotations

import importlib.util

import cv2
import numpy as np
import pytest
from pxr import Usd
from test_usd_support import arm_swing, validation_errors

from exporter.character import Character, Material
from exporter.cli import main
from exporter.cli.template import write_debug_renders
from exporter.usd import ExportOptions, read_character, write_character


def _motion_ready() -> bool:
    try:
        return importlib.util.find_spec("exporter.motion.procedural") is not None
    except ImportError:
        return False


MOTION = _motion_ready()
needs_motion = pytest.mark.skipif(not MOTION, reason="exporter.motion has not landed yet")


def test_bad_extension_is_a_usage_error(tmp_path, capsys):
    assert main(["template", "--out", str(tmp_path / "t.fbx")]) == 2
    assert ".usdz" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_existing_output_without_overwrite(tmp_path, capsys):
    target = tmp_path / "t.usda"
    target.write_text("keep me")
    assert main(["template", "--out", str(target)]) == 4
    assert "--overwrite" in capsys.readouterr().err
    assert target.read_text() == "keep me"
    assert [p.name for p in tmp_path.iterdir()] == ["t.usda"]


def test_unwritable_output(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert main(["template", "--out", str(tmp_path / "f" / "t.usdz")]) == 4
    assert "not writable" in capsys.readouterr().err


def test_unknown_clip(tmp_path, capsys):
    code = main(["template", "--out", str(tmp_path / "t.usdz"), "--clips", "moonwalk"])
    err = capsys.readouterr().err
    if MOTION:
        assert code == 2
        assert "moonwalk" in err and "walk" in err and "run" in err
    else:  # until the motion room lands, the command says what is missing
        assert code == 6 and "motion room" in err
    assert list(tmp_path.iterdir()) == []


@needs_motion
def test_template_command_end_to_end(tmp_path):
    out = tmp_path / "t.usdz"
    debug = tmp_path / "debug"
    argv = ["template", "--out", str(out), "--clips", "walk,run"]
    argv += ["--up-axis", "Z", "--meters-per-unit", "0.01", "--split-clips"]
    assert main([*argv, "--debug-dir", str(debug)]) == 0
    assert validation_errors(out) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "debug", "t.usdz", "t_run.usda", "t_walk.usda",
    ]  # fmt: skip
    back = read_character(out)
    assert [c.name for c in back.clips] == ["walk", "run"]
    assert len(back.skeleton.names) == 53 and len(back.mesh.points) == 13380
    assert (debug / "bind.png").is_file() and (debug / "clip.png").is_file()
    assert main(argv) == 4  # exists now
    assert main([*argv, "--overwrite"]) == 0


def test_debug_renders_show_the_clip(tmp_path):
    """The renders are what USD computes: the bind render is the template mesh's render, the
    clip frame differs from it. (Checked by eye during development: arms raised in clip.png.)"""
    from exporter.render import shaded

    tpl = pytest.importorskip("exporter.body.template").load_template()
    body = tpl.shape()
    skel = body.skeleton()
    ch = Character("template", body.mesh(), body.skin, skel, Material(), (arm_swing(skel),))
    asset = write_character(ch, tmp_path / "t.usdz", ExportOptions(up_axis="Z"))
    pngs = write_debug_renders(asset, tmp_path / "debug", overwrite=False)
    assert [p.name for p in pngs] == ["bind.png", "clip.png"]
    bind, clip = (cv2.imread(str(p))[..., ::-1] for p in pngs)
    assert bind.shape == clip.shape and bind.shape[0] >= 256
    direct = shaded(body.points, body.faces, view="front", size=512)
    close = np.abs(bind[:, :512].astype(int) - direct.astype(int)).max(axis=2) <= 2
    assert close.mean() > 0.999
    assert (np.abs(bind.astype(int) - clip.astype(int)).sum(2) > 30).mean() > 0.02
    # the stage itself is untouched by rendering
    assert Usd.Stage.Open(str(asset)).GetDefaultPrim().GetName() == "Character"


def test_template_command_plumbing(tmp_path, monkeypatch):
    """Every option reaches the writer (clips stubbed with the computed test arm swing, so
    this runs before the motion room lands)."""
    import exporter.pipeline as pipeline

    monkeypatch.setattr(
        pipeline, "clips_from_options", lambda skel, paths, names, options: (arm_swing(skel),)
    )
    out = tmp_path / "t.usda"
    argv = ["template", "--out", str(out), "--up-axis", "Z", "--meters-per-unit", "0.01"]
    argv += ["--influences", "8", "--split-clips", "--debug-dir", str(tmp_path / "dbg")]
    assert main(argv) == 0
    names = ["dbg", "t.animation.usdc", "t.geometry.usdc", "t.usda", "t_arm_swing.usda"]
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    assert sorted(p.name for p in (tmp_path / "dbg").iterdir()) == ["bind.png", "clip.png"]
    assert validation_errors(out) == []
    stage = Usd.Stage.Open(str(out))
    from pxr import UsdGeom, UsdSkel

    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    body = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Character/Body"))
    # 8 allowed; as many are written as the template's 8-influence skin really uses
    from exporter.body.template import load_template

    used = (load_template().shape(max_influences=8).skin.weights > 0).sum(axis=1).max()
    assert 4 < used <= 8
    assert body.GetJointIndicesPrimvar().GetElementSize() == used
    assert main(argv) == 4  # everything exists now
    assert main([*argv, "--overwrite"]) == 0


def test_existing_debug_render_blocks_before_writing(tmp_path):
    (tmp_path / "dbg").mkdir()
    (tmp_path / "dbg" / "clip.png").write_bytes(b"old")
    out = tmp_path / "t.usda"
    assert main(["template", "--out", str(out), "--debug-dir", str(tmp_path / "dbg")]) == 4
    assert not out.exists()
