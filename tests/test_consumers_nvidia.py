"""NVIDIA's asset validator (usd-validation-nvidia, which Omniverse pipelines run on ingestion)
finds nothing in what we write: the template, the sample build and every shared-photo build,
as .usdz, .usda (the interface layer and its payloads) and the AR scene, and the Unreal
recipe's per-clip layers. Our validator, with every shipped profile, agrees on the same
files.

NVIDIA's package pins an older usd-core, so it runs from its own venv
(tools/setup_nvidia_validator.sh), through the driver of tools/compare_validators.py.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from testdata import PHOTOS

from exporter.errors import OperatingRangeError
from exporter.usd import ExportOptions, write_character
from exporter.usd.scene import write_ar_scene
from exporter.validate import validate
from exporter.validate.profiles import shipped_profiles

pytestmark = [pytest.mark.consumers, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "samples" / "person"
REPORTED = {"FAILURE", "ERROR", "WARNING"}


def _compare_tool():
    spec = importlib.util.spec_from_file_location(
        "compare_validators", ROOT / "tools" / "compare_validators.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _photo_inputs() -> dict[str, tuple[Path, dict]]:
    """Name -> (photo, BuildOptions fields) for the sample and every shared photo, with
    the annotations and masks shipped beside them (as `wakeup build` is given them)."""
    out = {}
    for folder in [SAMPLE, *sorted(p for p in PHOTOS.iterdir() if p.is_dir())]:
        photo = next(iter(sorted(folder.glob("image.*"))))
        extra = {}
        if (folder / "keypoints.json").is_file():
            extra["annotations"] = folder / "keypoints.json"
        if (folder / "mask.png").is_file():
            extra["mask"] = folder / "mask.png"
        out["sample" if folder == SAMPLE else folder.name] = (photo, extra)
    return out


@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> list[str]:
    from exporter.pipeline import BuildOptions, build, template_character

    folder = tmp_path_factory.mktemp("nvidia")
    template = template_character()
    paths = [
        write_character(template, folder / "template" / "character.usdz"),
        write_character(template, folder / "template" / "character.usda"),
    ]
    unreal = ExportOptions(up_axis="Z", meters_per_unit=0.01, split_clips=True)
    two = template_character(("run", "walk"))
    main = write_character(two, folder / "unreal" / "character.usda", unreal)
    paths += [main, main.with_name("character_run.usda"), main.with_name("character_walk.usda")]
    for name, (photo, extra) in _photo_inputs().items():
        try:
            character = build(photo, BuildOptions(**extra)).character
        except OperatingRangeError:  # outside the operating range: no asset to check
            continue
        paths += [
            write_character(character, folder / name / "character.usdz"),
            write_character(character, folder / name / "character.usda"),
            write_ar_scene(character, folder / name / "scene.usdz"),
        ]
    return [str(p) for p in paths]


def test_nvidia_reports_nothing(nvidia_python, assets):
    found = _compare_tool().run_nvidia(assets, python=nvidia_python)
    assert len(found) == len(assets) >= 2 + 3 + 3 * 5  # template, Unreal recipe, 5+ builds
    bad = {
        path: [(i["rule"], i["severity"], i["message"][:120]) for i in r["issues"]]
        + ([("exception", r["exception"])] if r["exception"] else [])
        for path, r in found.items()
        if r["exception"] or any(i["severity"] in REPORTED for i in r["issues"])
    }
    assert bad == {}


def test_our_validator_agrees(assets):
    """Every shipped profile, but ARKit's (+Y up, one animation) for the Z-up Unreal layers."""
    unreal = [p for p in assets if "/unreal/" in p]
    everything = [*shipped_profiles()]
    reports = [
        validate([p for p in assets if p not in unreal], everything, jobs=2),
        validate(unreal, [p for p in everything if p != "arkit"], jobs=2),
    ]
    issues = {
        a.path: [f"{i.rule}: {i.message}" for i in a.issues] for r in reports for a in r.assets
    }
    assert {p: i for p, i in issues.items() if i} == {}
    assert all(r.passed for r in reports)
