"""The body's gender slider: neutral unless the silhouette clearly says otherwise, `--body`
overrides it, and `report.json` names the fitted shape (`exporter.body.fit_gender`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from built import built, per_item
from testdata import PHOTOS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

import make_synthetic as ms

from exporter.body.fit import FitOptions, fit_body
from exporter.body.fit_gender import body_gender
from exporter.body.macros import ShapeParams
from exporter.errors import UsageError
from exporter.photo import analyze

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
MEN = ("pifu_ryota", "pixabay_businessman_suit", "coco_000000000785_skier")
SLIDERS = {"gender", "age", "muscle", "weight", "height", "proportions"}


@pytest.mark.parametrize(("truth", "verdict"), [(0.0, "female"), (0.5, "none"), (1.0, "male")])
def test_unclothed_template_renders_give_their_evidence(truth, verdict):
    s = ms.synthetic("rest", ShapeParams(gender=truth), (512, 768))
    fit = fit_body(ms.subject_of(s))
    evidence = fit.residuals["gender_evidence"]
    assert evidence["verdict"] == verdict, evidence
    assert fit.params.gender == {"female": 0.25, "none": 0.5, "male": 0.75}[verdict]


@pytest.mark.parametrize("name", MEN)
def test_men_do_not_get_a_female_body(name):
    d = PHOTOS / name
    ann, mask = d / "keypoints.json", d / "mask.png"
    subject = analyze(
        next(iter(sorted(d.glob("image.*")))),
        annotations=ann if ann.is_file() else None,
        mask=mask if mask.is_file() else None,
    ).subject
    fit = fit_body(subject)
    assert fit.params.gender >= 0.5, fit.residuals["gender_evidence"]


def test_raised_arms_give_no_evidence():
    s = ms.synthetic("arms_raised", ShapeParams(gender=1.0), (384, 576))
    fit = fit_body(ms.subject_of(s))
    assert fit.residuals["gender_evidence"]["verdict"] == "none"
    assert fit.params.gender == 0.5


@pytest.mark.parametrize(("body", "gender"), [("neutral", 0.5), ("female", 0.0), ("male", 1.0)])
def test_body_choice_overrides_the_evidence(body, gender):
    s = ms.synthetic("rest", ShapeParams(gender=1.0 - gender), (384, 576))
    fit = fit_body(ms.subject_of(s), options=FitOptions(gender=body_gender(body)))
    assert fit.params.gender == gender
    assert "gender_evidence" not in fit.residuals


def test_unknown_body_is_a_usage_error():
    assert body_gender("auto") is None
    with pytest.raises(UsageError):
        body_gender("robot")


@pytest.mark.slow
def test_report_names_the_fitted_shape(tmp_path):
    from exporter.cli import main

    out = tmp_path / "out"
    argv = ["build", SAMPLE / "image.png", "--annotations", SAMPLE / "keypoints.json",
            "--mask", SAMPLE / "mask.png", "--out", out, "--body", "male", "--quiet",
            "--texture-size", "256", "--triangles", "3000", "--clips", "idle", "--no-validate",
            "--format", "glb"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    fit = json.loads((out / "report.json").read_text())["metrics"]["fit"]
    assert set(fit["shape"]) == SLIDERS
    assert all(0.0 <= v <= 1.0 for v in fit["shape"].values())
    assert fit["shape"]["gender"] == 1.0
    assert fit["gender_evidence"] is None  # given, not looked for


@pytest.mark.slow
@pytest.mark.parametrize("name", per_item(MEN, lambda name: PHOTOS / name))
def test_mens_chest_is_no_deeper_than_the_fitted_body(name):
    result = built(PHOTOS / name)  # the session's shared build (its fit and geometry)
    fit = result.metrics["fit"]
    assert fit["shape"]["gender"] >= 0.5
    chest = fit["chest_depth"]
    # the integrated normals add no depth to the template's chest (measured 0.79 … 1.02)
    assert chest["built_m"] <= 1.1 * chest["fitted_m"], chest
    assert result.metrics["silhouette_iou"] >= 0.97
