"""Profiles are data: shipped files validate against the schema, user files are accepted,
bad ones are usage errors, thresholds and severities are honoured."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from exporter.errors import UsageError
from exporter.validate import validate
from exporter.validate.profiles import load_profile, plan, shipped_profiles

ROOT = Path(__file__).resolve().parents[1]
GOOD = str(ROOT / "tests" / "fixtures" / "validate" / "good" / "character.usda")


def test_shipped_profiles_validate():
    schema = json.loads((ROOT / "schemas" / "profile.schema.json").read_text())
    assert set(shipped_profiles()) == {
        "core",
        "arkit",
        "unreal",
        "unity",
        "blender",
        "omniverse",
        "gltf",
        "godot",
    }
    for name in shipped_profiles():
        jsonschema.validate(
            json.loads((ROOT / "schemas" / "profiles" / f"{name}.json").read_text()), schema
        )
        prof = load_profile(name)
        assert prof.rules, name
        if name != "core":
            assert set(load_profile("core").rules) <= set(prof.rules), name


def test_user_profile_thresholds(tmp_path):
    strict = tmp_path / "studio.json"
    strict.write_text(
        json.dumps(
            {
                "name": "studio",
                "extends": ["core"],
                "rules": {
                    "skel.influence.max": {"params": {"max": 1}},
                    "geom.subdivision_none": {"severity": "error"},
                },
            }
        )
    )
    report = validate([GOOD], [str(strict)])
    assert {i.rule for i in report.assets[0].issues} == {"skel.influence.max"}
    assert report.assets[0].profiles == {"studio": "fail"}


def test_same_rule_different_params_runs_twice():
    checks = [
        c
        for c in plan([load_profile("arkit"), load_profile("unreal")])
        if c.rule.id == "skel.influence.max"
    ]
    assert sorted(c.params["max"] for c in checks) == [4, 8]
    core = [
        c
        for c in plan([load_profile("arkit"), load_profile("unreal")])
        if c.rule.id == "skel.bind.count"
    ]
    assert len(core) == 1 and set(core[0].profiles) == {"arkit", "unreal"}


@pytest.mark.parametrize(
    "bad, words",
    [
        ({"rules": {}}, "name"),
        ({"name": "x", "rules": {"no.such.rule": {}}}, "unknown rule"),
        ({"name": "x", "rules": {"skel.influence.max": {"params": {"maximum": 3}}}}, "parameter"),
        ({"name": "x", "rules": {"skel.influence.max": {"severity": "fatal"}}}, "invalid"),
    ],
)
def test_bad_profiles_are_usage_errors(tmp_path, bad, words):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(UsageError, match=words):
        load_profile(str(path))


def test_unknown_profile_name():
    with pytest.raises(UsageError, match="shipped profiles"):
        load_profile("quake3")
