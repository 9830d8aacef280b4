"""--fix writes a corrected copy (never the input unless --in-place) that passes the rule."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from exporter.validate import validate

FIX = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "validate" / "rules"


def _copy(rule: str, tmp: Path) -> Path:
    src = FIX / rule.replace(":", "__")
    dst = tmp / rule.replace(":", "__")
    shutil.copytree(src, dst)
    return next(p for p in dst.iterdir() if p.is_file() and p.suffix.startswith(".usd"))


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    "rule, profiles",
    [
        ("skel.influence.normalized", ["core"]),
        ("skel.influence.sorted", ["unity"]),
        ("skel.influence.max", ["arkit"]),
        ("skel.geom_bind", ["core"]),
        ("geom.extent", ["core"]),
        ("skel.root.extent", ["core"]),
        ("geom.subdivision_none", ["unity"]),
        ("stage.kind_component", ["core"]),
        ("usdShadeValidators:MaterialBindingApiAppliedValidator", ["core"]),  # Pixar's own fixer
        ("usdz.zip.stored", ["arkit"]),
        ("usdz.zip.alignment", ["arkit"]),
    ],
)
def test_fix_writes_a_corrected_copy(tmp_path, rule, profiles):
    asset = _copy(rule, tmp_path)
    before = _digest(asset)
    report = validate([str(asset)], profiles, fix=True)
    fixed = Path(report.assets[0].fixed)
    assert fixed != asset and fixed.name == f"{asset.stem}.fixed{asset.suffix}"
    assert _digest(asset) == before  # the input is untouched
    again = validate([str(fixed)], profiles)
    assert again.assets[0].issues == (), [i.to_dict() for i in again.assets[0].issues]


def test_fix_in_place(tmp_path):
    asset = _copy("skel.influence.normalized", tmp_path)
    report = validate([str(asset)], ["core"], fix=True, in_place=True)
    assert report.assets[0].fixed == str(asset)
    assert validate([str(asset)], ["core"]).passed


def test_nothing_fixable_writes_nothing(tmp_path):
    asset = _copy("skel.joints.order", tmp_path)
    report = validate([str(asset)], ["core"], fix=True)
    assert report.assets[0].fixed is None
    assert sorted(p.name for p in asset.parent.iterdir() if p.is_file()) == [asset.name]
