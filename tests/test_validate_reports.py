"""Report formats are valid (JSON schema, SARIF 2.1.0 fields, JUnit parses) and the CLI's
exit codes, listing, explaining, strictness, globs and parallel jobs behave."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import pytest

from exporter.cli import main
from exporter.validate import validate
from exporter.validate.formats import to_json, to_junit, to_sarif, to_text

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures" / "validate"
GOOD = str(FIX / "good" / "character.usda")
GOOD_Z = str(FIX / "good" / "character.usdz")
NORMALIZED = str(FIX / "rules" / "skel.influence.normalized" / "asset.usda")
WARN_ONLY = str(FIX / "rules" / "skel.geom_bind" / "asset.usda")  # a warning, no error
TRUNCATED = str(FIX / "malformed" / "truncated.usdc")


@pytest.fixture(scope="module")
def report():
    return validate(
        [GOOD, NORMALIZED, TRUNCATED, str(FIX / "missing.usda")], ["core", "unity"], jobs=2
    )


def test_json_matches_schema(report):
    schema = json.loads((ROOT / "schemas" / "report.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    doc = json.loads(to_json(report))
    jsonschema.validate(doc, schema)
    assert doc["exit_code"] == 2 and doc["summary"]["io_errors"] == 1
    statuses = [a["status"] for a in doc["assets"]]
    assert statuses == ["pass", "fail", "fail", "error"]


def test_sarif_has_required_fields(report):
    doc = json.loads(to_sarif(report))
    assert doc["version"] == "2.1.0" and "$schema" in doc
    run = doc["runs"][0]
    assert run["tool"]["driver"]["name"]
    rules = run["tool"]["driver"]["rules"]
    ids = [r["id"] for r in rules]
    assert "skel.influence.normalized" in ids
    for res in run["results"]:
        assert res["ruleId"] == ids[res["ruleIndex"]]
        assert res["level"] in ("error", "warning", "note")
        assert res["message"]["text"]
        assert res["locations"][0]["physicalLocation"]["artifactLocation"]["uri"]
    assert run["invocations"][0]["exitCode"] == 2


def test_junit_one_case_per_rule_per_asset(report):
    root = ET.fromstring(to_junit(report))
    suites = root.findall("testsuite")
    assert len(suites) == 4
    good, bad = suites[0], suites[1]
    names = [c.get("name") for c in good.findall("testcase")]
    assert len(names) == len(set(names)) == len(report.assets[0].checks)
    assert good.get("failures") == "0"
    failed = [c.get("name") for c in bad.findall("testcase") if c.find("failure") is not None]
    assert failed == ['skel.influence.normalized {"tolerance": 1e-05}']
    assert int(root.get("tests")) == sum(int(s.get("tests")) for s in suites)


def test_text_groups_by_prim_with_fix_hint(report):
    text = to_text(report)
    assert "  /Character/Body\n" in text
    assert "skel.influence.normalized" in text and "fix: Normalise" in text
    assert "cannot read: no such file" in text
    assert text.splitlines()[-1].startswith("4 asset(s): 1 passed, 2 failed, 1 unreadable")


def test_exit_codes(tmp_path, capsys):
    assert main(["validate", GOOD, GOOD_Z, "-p", "core,arkit"]) == 0
    assert main(["validate", NORMALIZED, "-p", "core"]) == 1
    assert main(["validate", str(tmp_path / "nope.usda")]) == 2
    assert main(["validate", GOOD, "-p", "no_such_profile"]) == 2
    assert main(["validate", WARN_ONLY, "-p", "core"]) == 0
    assert main(["validate", WARN_ONLY, "-p", "core", "--strict"]) == 1
    assert main(["validate"]) == 2
    with pytest.raises(SystemExit) as e:
        main(["validate", GOOD, "--format", "yaml"])
    assert e.value.code == 2
    capsys.readouterr()


def test_outputs_globs_jobs_and_max_issues(tmp_path, capsys):
    out = tmp_path / "r.json"
    junit, sarif = tmp_path / "r.xml", tmp_path / "r.sarif"
    pattern = str(FIX / "rules" / "skel.influence.*" / "asset.usda")
    code = main(
        [
            "validate",
            pattern,
            "-p",
            "core",
            "--format",
            "json",
            "-o",
            str(out),
            "--junit",
            str(junit),
            "--sarif",
            str(sarif),
            "--jobs",
            "2",
            "--max-issues",
            "1",
        ]
    )
    assert code == 1
    doc = json.loads(out.read_text())
    assert len(doc["assets"]) == 6  # indices_in_range max nonneg normalized primvar_shape sorted
    assert all(len(a["issues"]) <= 1 for a in doc["assets"])
    ET.parse(junit)
    assert json.loads(sarif.read_text())["version"] == "2.1.0"
    assert "asset" in capsys.readouterr().out  # the summary table still prints


def test_list_and_explain(capsys):
    assert main(["validate", "--list-rules"]) == 0
    listing = capsys.readouterr().out
    assert "usdSkelValidators:SkelBindingApiValidator" in listing
    assert "skel.influence.normalized" in listing
    assert main(["validate", "--list-rules", "--profile", "arkit"]) == 0
    arkit = capsys.readouterr().out
    assert "arkit.up_axis_y" in arkit and "ue.skel.single_root" not in arkit
    assert main(["validate", "--explain", "skel.influence.max"]) == 0
    text = capsys.readouterr().out
    assert "Source:" in text and "profiles:   arkit, gltf, godot, unity, unreal" in text
    assert main(["validate", "--explain", "skel.nope"]) == 2
    assert main(["validate", "--list-profiles"]) == 0
    assert "omniverse" in capsys.readouterr().out


def test_save_report_picks_format_from_extension(report, tmp_path):
    from exporter.validate import save_report

    assert json.loads(save_report(report, tmp_path / "r.json").read_text())["exit_code"] == 2
    assert ET.parse(save_report(report, tmp_path / "r.xml")).getroot().tag == "testsuites"
    sarif = json.loads(save_report(report, tmp_path / "r.sarif").read_text())
    assert sarif["version"] == "2.1.0"
    assert "asset(s)" in save_report(report, tmp_path / "r.txt").read_text()
