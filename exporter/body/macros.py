"""MakeHuman macro sliders → weights of the macro shape targets.

Each slider of MakeHuman's ``targets/macrodetails/macro.json`` (shipped in the package data,
see `assets`) is split into parts; a value picks the part
it falls in and weights that part's two named targets linearly (an empty name is "no
target": the base mesh). Combined targets multiply the per-slider weights:

- ``universal-{gender}-{age}-{muscle}-{weight}``
- ``{race}-{gender}-{age}``, with the three races at MakeHuman's default of 1/3 each
- ``height/{gender}-{age}-{muscle}-{weight}-{height}``
- ``proportions/{gender}-{age}-{muscle}-{weight}-{proportions}``

A combination whose file is absent or empty contributes nothing.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

from exporter.errors import UsageError

RACES = ("african", "asian", "caucasian")


@dataclass(frozen=True)
class ShapeParams:
    """MakeHuman macro sliders, each in [0, 1]; 0.5 everywhere is the average young adult.

    gender: 0 female … 1 male; age: 0 baby (1 year), 0.1875 child (11), 0.5 adult (25), 1 old (90);
    muscle, weight: min … max; height: min … max; proportions: 0 uncommon … 1 ideal.
    The data's ranges are wide: at 0.5 elsewhere, height 0 → 1.29 m and 1 → 2.38 m tall
    (default 1.66 m); gender 0 → 1.59 m, 1 → 1.73 m; age 0.1875 (child) → 1.31 m.
    """

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height: float = 0.5
    proportions: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (0.0 <= float(v) <= 1.0):
                raise UsageError(f"shape parameter {f.name}={v} is outside [0, 1]")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class Slider:
    """One macro slider: named targets at increasing breakpoints ("" = no target)."""

    names: tuple[str, ...]  # target name at each breakpoint
    stops: tuple[float, ...]  # breakpoints, 0 … 1, increasing


def _breakpoint(highest: float, lowest: float) -> float:
    """The value between two slider parts.

    macro.json pads the parts by a hair (``0.49998`` / ``0.49999``, ``0.49`` / ``0.51``);
    MakeHuman's breakpoints are sixteenths (age 3/16 = 11 years, 1/2 = 25 years / average),
    so a midpoint within 0.01 of a sixteenth snaps to it and the default of 0.5 selects
    exactly the average targets.
    """
    mid = 0.5 * (highest + lowest)
    snapped = round(mid * 16.0) / 16.0
    return snapped if abs(snapped - mid) <= 0.01 else mid


def make_sliders(parts_by_slider: Mapping[str, Sequence[Mapping]]) -> dict[str, Slider]:
    """Sliders from macro.json's parts: part i spans [lowest_i, highest_i] with targets
    low_i … high_i; breakpoints sit between parts."""
    out = {}
    for key, parts in parts_by_slider.items():
        names = [parts[0]["low"]] + [p["high"] for p in parts]
        stops = [0.0]
        for a, b in itertools.pairwise(parts):
            stops.append(_breakpoint(float(a["highest"]), float(b["lowest"])))
        stops.append(1.0)
        out[key] = Slider(tuple(names), tuple(stops))
    return out


def slider_weights(slider: Slider, value: float) -> dict[str, float]:
    """The two neighbouring named targets of `value` with linear weights (zeros dropped)."""
    v = min(max(float(value), 0.0), 1.0)
    stops = slider.stops
    i = 0
    while i < len(stops) - 2 and v > stops[i + 1]:
        i += 1
    t = (v - stops[i]) / (stops[i + 1] - stops[i])
    out: dict[str, float] = {}
    for name, w in ((slider.names[i], 1.0 - t), (slider.names[i + 1], t)):
        if name and w > 0.0:
            out[name] = out.get(name, 0.0) + w
    return out


def target_weights(params: ShapeParams, sliders: dict[str, Slider]) -> dict[str, float]:
    """Weight of every macro target file (relative name, no suffix) for `params`."""
    w = {k: slider_weights(sliders[k], v) for k, v in params.as_dict().items()}
    out: dict[str, float] = {}

    def add(name: str, weight: float) -> None:
        if weight > 0.0:
            out[name] = out.get(name, 0.0) + weight

    for (g, wg), (a, wa) in itertools.product(w["gender"].items(), w["age"].items()):
        for race in RACES:
            add(f"{race}-{g}-{a}", wg * wa / len(RACES))
        for (m, wm), (b, wb) in itertools.product(w["muscle"].items(), w["weight"].items()):
            base = wg * wa * wm * wb
            stem = f"{g}-{a}-{m}-{b}"
            add(f"universal-{stem}", base)
            for h, wh in w["height"].items():
                add(f"height/{stem}-{h}", base * wh)
            for p, wp in w["proportions"].items():
                add(f"proportions/{stem}-{p}", base * wp)
    return out
