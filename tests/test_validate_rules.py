"""Every rule fires on its own fixture and no other rule does; the good assets pass everything."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from exporter.validate import all_rules, validate
from exporter.validate.profiles import load_profiles, shipped_profiles

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures" / "validate"
MANIFEST = json.loads((FIX / "manifest.json").read_text())


def _tool():
    spec = importlib.util.spec_from_file_location(
        "mvf", ROOT / "tools" / "make_validate_fixtures.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def fixture_paths(tmp_path_factory) -> dict[str, str]:
    """Rule id -> fixture path; the few fixtures too big or machine-specific are built here."""
    out, gen = {}, None
    for rid, entry in MANIFEST["rules"].items():
        if entry.get("generated"):
            gen = gen or _tool()
            out[rid] = str(gen.build_rule_fixture(rid, tmp_path_factory.mktemp("gen")))
        else:
            out[rid] = str(FIX / entry["path"])
    return out


def _profiles_for(rid: str, entry: dict, tmp: Path) -> list[str]:
    shipped = entry.get("profiles") or shipped_profiles()
    if any(rid in p.rules for p in load_profiles(shipped)):
        return shipped
    only = tmp / f"only_{rid.replace(':', '_')}.json"  # a rule no shipped profile selects
    only.write_text(json.dumps({"name": "only", "rules": {rid: {}}}))
    return [str(only)]


def test_every_rule_has_a_fixture():
    rules = set(all_rules())
    covered = set(MANIFEST["rules"]) | set(MANIFEST["special"])
    assert rules - covered == set(), "rules without a fixture"
    assert covered - rules == set(), "fixtures for unknown rules"


def test_rules_are_documented():
    for rid, rule in all_rules().items():
        assert rule.summary and rule.summary.endswith("."), rid
        if rule.source == "wakeup":
            assert "Source:" in rule.doc or rule.phase == "meta", rid
        assert rule.formats, rid


#: Rules that need an external program (tested with it in `test_khronos_fires_alone`).
NEEDS_NODE = {"gltf.khronos"}


def test_each_rule_fires_alone(fixture_paths, tmp_path):
    """One validate call (2 workers) for all fixtures checked with every shipped profile."""
    groups: dict[tuple, list[str]] = {}
    for rid, entry in MANIFEST["rules"].items():
        if rid in NEEDS_NODE:
            continue
        profs = tuple(_profiles_for(rid, entry, tmp_path))
        groups.setdefault((profs, bool(entry.get("allow_external"))), []).append(rid)
    failures = []
    for (profs, allow), rids in groups.items():
        report = validate(
            [fixture_paths[r] for r in rids], list(profs), jobs=2, allow_external=allow
        )
        for rid, asset in zip(rids, report.assets, strict=True):
            fired = {i.rule for i in asset.issues}
            if fired != {rid}:
                failures.append((rid, sorted(fired)))
    assert failures == []


def test_good_assets_pass_every_profile():
    paths = [str(FIX / p) for p in MANIFEST["good"]]
    report = validate(paths, shipped_profiles(), jobs=2)
    for asset in report.assets:
        assert asset.issues == (), (asset.path, [i.to_dict() for i in asset.issues])
        assert set(asset.profiles) == set(shipped_profiles())
        assert all(v == "pass" for v in asset.profiles.values()), asset.profiles
        assert all(c.status in ("pass", "skip") for c in asset.checks)
    assert report.passed and report.exit_code == 0


def test_khronos_fires_alone(node, fixture_paths):
    """The Khronos validator really runs: it passes the good GLB and flags its fixture."""
    good = next(str(FIX / p) for p in MANIFEST["good"] if p.endswith(".glb"))
    report = validate([good, fixture_paths["gltf.khronos"]], ["gltf"], jobs=2)
    assert [c.status for c in report.assets[0].checks if c.rule == "gltf.khronos"] == ["pass"]
    assert {i.rule for i in report.assets[1].issues} == {"gltf.khronos"}


def test_khronos_started_early_gives_the_same_report(node, fixture_paths):
    """A Khronos run started ahead (`khronos_started`) is what the in-process check reports,
    the same findings as a run of its own; one nobody collects is stopped at the end."""
    from exporter.validate.rules_gltf import _STARTED, khronos_started

    bad = fixture_paths["gltf.khronos"]
    plain = validate([bad], ["gltf"], isolate=False).assets[0].issues
    with khronos_started(bad):
        (proc,) = _STARTED.values()
        early = validate([bad], ["gltf"], isolate=False).assets[0].issues
        assert not _STARTED and proc.returncode is not None  # collected by the check
    assert early == plain and {i.rule for i in early} == {"gltf.khronos"}
    with khronos_started(bad):
        (proc,) = _STARTED.values()
    assert not _STARTED and proc.returncode is not None


def test_thresholds_come_from_profiles(fixture_paths):
    """The 5-influence mesh fails the 4-influence profiles and passes unreal's 8."""
    report = validate([fixture_paths["skel.influence.max"]], ["arkit", "unreal", "unity"])
    assert report.assets[0].profiles == {"arkit": "fail", "unreal": "pass", "unity": "fail"}
