"""MakeHuman macro slider interpolation."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.body.assets import load_assets
from exporter.body.macros import ShapeParams, Slider, make_sliders, slider_weights, target_weights


@pytest.fixture(scope="module")
def sliders():
    return make_sliders(load_assets().macro_sliders)


def test_breakpoints(sliders):
    assert sliders["age"].names == ("baby", "child", "young", "old")
    assert sliders["age"].stops == (0.0, 0.1875, 0.5, 1.0)
    assert sliders["gender"].names == ("female", "male") and sliders["gender"].stops == (0, 1)
    assert sliders["height"].names == ("minheight", "", "maxheight")
    assert sliders["height"].stops == (0.0, 0.5, 1.0)
    assert sliders["proportions"].names == ("uncommonproportions", "", "idealproportions")


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("age", 0.5, {"young": 1.0}),
        ("age", 0.0, {"baby": 1.0}),
        ("age", 0.1875, {"child": 1.0}),
        ("age", 0.75, {"young": 0.5, "old": 0.5}),
        ("age", 0.34375, {"child": 0.5, "young": 0.5}),
        ("gender", 0.25, {"female": 0.75, "male": 0.25}),
        ("muscle", 0.5, {"averagemuscle": 1.0}),
        ("weight", 0.0, {"minweight": 1.0}),
        ("height", 0.5, {}),
        ("height", 0.75, {"maxheight": 0.5}),
        ("height", 0.1, {"minheight": 0.8}),
        ("proportions", 1.0, {"idealproportions": 1.0}),
    ],
)
def test_slider_weights(sliders, key, value, expected):
    got = slider_weights(sliders[key], value)
    assert got.keys() == expected.keys()
    for k, v in expected.items():
        assert got[k] == pytest.approx(v)


def test_slider_is_linear_between_neighbours():
    s = Slider(("a", "b", "c"), (0.0, 0.4, 1.0))
    for v in np.linspace(0, 1, 21):
        w = slider_weights(s, v)
        assert sum(w.values()) == pytest.approx(1.0)
        assert len(w) <= 2
        # reproduces the value as a convex combination of the breakpoints
        pos = {"a": 0.0, "b": 0.4, "c": 1.0}
        assert sum(pos[k] * x for k, x in w.items()) == pytest.approx(v)


def test_target_weights_multiply(sliders):
    p = ShapeParams(gender=0.25, age=0.75, muscle=1.0, weight=0.25, height=0.75, proportions=0.5)
    w = target_weights(p, sliders)
    assert w["universal-male-old-maxmuscle-averageweight"] == pytest.approx(0.25 * 0.5 * 0.5)
    assert w["universal-female-young-maxmuscle-minweight"] == pytest.approx(0.75 * 0.5 * 0.5)
    assert w["height/female-old-maxmuscle-minweight-maxheight"] == pytest.approx(
        0.75 * 0.5 * 0.5 * 0.5
    )
    assert w["caucasian-male-old"] == pytest.approx(0.25 * 0.5 / 3)
    universal = sum(v for k, v in w.items() if k.startswith("universal-"))
    race = sum(
        v for k, v in w.items() if "-" in k and k.split("-")[0] in ("african", "asian", "caucasian")
    )
    assert universal == pytest.approx(1.0) and race == pytest.approx(1.0)
    assert not any(k.startswith("proportions/") for k in w)  # 0.5 is no proportions target


def test_default_names_exist_in_data(sliders):
    from exporter.body.template import load_template

    names = set(load_template()._targets)
    for params in (ShapeParams(), ShapeParams(gender=1, age=1, muscle=0, weight=1, height=0)):
        used = target_weights(params, sliders)
        missing = [k for k in used if k not in names and "baby" not in k]
        assert not missing
