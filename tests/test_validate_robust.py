"""Malformed files give reports, never crashes or hangs; nothing outside the asset is read."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from exporter.validate import validate
from exporter.validate.context import AssetContext
from exporter.validate.profiles import shipped_profiles

FIX = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "validate"
MANIFEST = json.loads((FIX / "manifest.json").read_text())
GOOD = str(FIX / "good" / "character.usda")


def test_malformed_corpus_gives_reports():
    paths = [str(FIX / "malformed" / m) for m in MANIFEST["malformed"]]
    t = time.perf_counter()
    report = validate(paths, shipped_profiles(), jobs=2, timeout=30)
    assert time.perf_counter() - t < 60
    assert len(report.assets) == len(paths)
    for asset in report.assets:
        assert asset.io_error is None, asset.path
        assert asset.failed(), asset.path  # every malformed file fails something
        assert not any(i.rule.startswith("validator.") for i in asset.issues), asset.path
    by_name = {Path(a.path).relative_to(FIX / "malformed").as_posix(): a for a in report.assets}
    expect = {
        "truncated.usdc": "usd.stage.open",
        "random_bytes.usda": "file.signature",
        "deflated.usdz": "usdz.zip.stored",
        "dotdot_entry.usdz": "usdz.entry_names",
        "absolute_entry.usdz": "usdz.entry_names",
        "nan_points/asset.usda": "geom.points_finite",
        "huge_joints/asset.usdc": "skel.max_joints",
        "huge_influences/asset.usda": "skel.influence.primvar_shape",
        "outside_ref/asset.usda": "package.external_refs",
        "etc_passwd/asset.usda": "package.external_refs",
        "usdz_outside_texture.usdz": "package.external_refs",
        "truncated.glb": "gltf.parses",
    }
    for name, rule in expect.items():
        assert rule in {i.rule for i in by_name[name].issues}, (name, by_name[name].issues)
    passwd = [
        i for i in by_name["etc_passwd/asset.usda"].issues if i.rule == "package.external_refs"
    ]
    assert {i.prim for i in passwd} >= {
        "/Character/Passwd",
        "/Character/Payload",
        "/Character/Looks/Skin/Albedo",
    }


def test_external_layers_are_never_opened():
    path = FIX / "malformed" / "outside_ref" / "asset.usda"
    ctx = AssetContext(path)
    ctx.open_stage()
    used = [layer.identifier for layer in ctx.stage.GetUsedLayers()]
    assert not any("outside_layer" in u for u in used)
    assert ctx.stage.GetPrimAtPath("/Character/Stolen").GetChildren() == []
    assert {e.kind for e in ctx.externals} == {"sublayer", "reference/payload"}
    ok = AssetContext(path, allow_external=True)  # opted in: now it is composed
    ok.open_stage()
    assert ok.stage.GetPrimAtPath("/Character/Stolen/Payload")


def test_time_limit_is_a_reported_failure():
    report = validate([GOOD, GOOD + ".missing.usda"], ["core"], timeout=0.001)
    first = report.assets[0]
    assert [i.rule for i in first.issues] == ["validator.time_limit"]
    assert report.assets[1].io_error == "no such file"
    assert report.exit_code == 2


def test_crashing_rule_is_reported_not_raised(monkeypatch):
    from exporter.validate.catalogue import all_rules

    rule = all_rules()["geom.extent"]

    def boom(ctx, params):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(rule, "check", boom)
    report = validate([GOOD], ["core"], isolate=False)
    issues = report.assets[0].issues
    assert [i.rule for i in issues] == ["validator.internal_error"]
    assert "geom.extent" in issues[0].message and report.exit_code == 1


def test_dead_worker_is_reported(tmp_path):
    """A worker that dies mid-asset (as on a segfault in a parser) fails that asset only."""
    from exporter.validate import runner

    die = tmp_path / "die.usda"
    shutil.copy(GOOD, die)
    reports = runner.run_assets(
        [str(die), GOOD], [], runner.Options(timeout=30), jobs=1, target=_dying_worker
    )
    assert [i.rule for i in reports[0].issues] == ["validator.internal_error"]
    assert "died" in reports[0].issues[0].message
    assert reports[1].issues == () and reports[1].io_error is None


def _dying_worker(conn):
    """Like runner._worker, but dies on files named die.usda."""
    from exporter.validate import runner

    while True:
        task = conn.recv()
        if task is None:
            return
        index, path, checks, options = task
        if path.endswith("die.usda"):
            os._exit(11)
        conn.send((index, runner.check_asset(path, checks, options)))


def test_search_path_style_reference_stays_inside(tmp_path):
    """`@part.usda@` (no ./) that is missing is a missing reference, not an external one."""
    layer = tmp_path / "a.usda"
    layer.write_text(
        '#usda 1.0\n(\n    defaultPrim = "A"\n)\n\n'
        'def Xform "A" (\n    references = @part.usda@\n)\n{\n}\n'
    )
    fired = {i.rule for i in validate([str(layer)], ["core"]).assets[0].issues}
    assert "package.external_refs" not in fired
    assert fired & {
        "usdUtilsValidators:MissingReferenceValidator",
        "usdValidation:CompositionErrorTest",
    }


def test_variants_are_checked_like_usdchecker():
    path = str(FIX / MANIFEST["variants"])
    issues = validate([path], ["core"]).assets[0].issues
    assert [(i.rule, i.message.split("]")[0]) for i in issues] == [
        ("geom.primvar_sizes", "[variant lod=broken")
    ]
    assert validate([path], ["core"], max_variants=0).passed
