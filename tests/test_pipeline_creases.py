"""Smooth surfaces: built characters have no more creases and folds than bounds measured on
the template body (`tools/measure_creases.py`: welded mesh, dihedral angle between
neighbouring triangles).

The issue's bound is a sharp-edge fraction (dihedral > 90 degrees) at most 1.5 times the
template's and no more edges folded past 150 degrees than the template's own 3. The sample
meets it; the other items assert the figures they reach (the bound they do not meet yet is in
`REACHED`, measured), so a regression fails and an improvement shows in the printout.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from built import built
from testdata import DATA

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from measure_creases import creases, mesh_rim_wiggle

from exporter.body.template import load_template

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
#: item -> (largest sharp-edge fraction, most folded edges) reached; None: the issue's bound.
#: With the creases the decimation leaves relaxed (`exporter.surface.smooth.relax_creases`)
#: and the part meshes' sources removed (`exporter.surface.parts`, strips of arm labels
#: joined to the body in `exporter.occlusion.layout`, normals beside the rim blended towards
#: the contour, `CONTOUR_BAND`); before all three: ryota 0.30 % / 5,
#: woman 0.62 % / 12, skier 0.57 % / 11, businessman 0.67 % / 31, yoga 1.06 % / 20,
#: ad_char1 0.98 % / 25, ad_char2 1.24 % / 59, ad_char3 1.25 % / 96, stick figure 1.54 % / 27.
REACHED = {
    "sample/person": None,
    "photos/pifu_ryota": None,
    "photos/pixabay_woman_standing_render": None,
    "photos/coco_000000000785_skier": None,
    "photos/pixabay_businessman_suit": None,
    "photos/pixabay_yoga_tree_pose": None,
    "drawings/ad_char1": (0.0018, 5),
    "drawings/ad_char2": None,
    "drawings/ad_char3": None,
    "synthetic/stick_figure": None,
}


def _folder(name: str) -> Path:
    return REPO / "samples" / "person" if name == "sample/person" else DATA / name


@pytest.fixture(scope="module")
def template_creases():
    mesh = load_template().shape().mesh()
    return creases(mesh.points, mesh.faces)


@pytest.mark.parametrize("name", list(REACHED))
def test_creases_and_folds_within_bounds(name, template_creases, capsys):
    result = built(_folder(name))
    mesh = result.character.mesh
    got = creases(mesh.points, mesh.faces)
    with capsys.disabled():
        print(
            f"\n[creases] {name:40s} sharp {100 * got.sharp_fraction:.3f} % "
            f"(template {100 * template_creases.sharp_fraction:.3f} %), folded {got.folded} "
            f"(template {template_creases.folded})"
        )
    bound = REACHED[name] or (1.5 * template_creases.sharp_fraction, template_creases.folded)
    assert got.sharp_fraction <= bound[0]
    assert got.folded <= bound[1]
    assert result.metrics["silhouette_iou"] >= 0.97


#: The issue's streaks along the sides: the rim band's depth wiggle (`mesh_rim_wiggle`, front
#: and back) at most this many times the inside's, for every item but those in `RIM_REACHED`.
RIM_RATIO = 1.5
#: item -> the largest ratio reached, where it is above `RIM_RATIO` (measured).
RIM_REACHED: dict[str, float] = {}


@pytest.mark.parametrize("name", list(REACHED))
def test_sides_have_no_streaks(name, capsys):
    result = built(_folder(name))
    mesh = result.character.mesh
    sides = mesh_rim_wiggle(mesh.points, mesh.faces, result.recon.frame.camera)
    with capsys.disabled():
        print(
            f"\n[rim] {name:40s} "
            + " ".join(f"{w.rim_mm:.3f}/{w.inside_mm:.3f} mm ({w.ratio:.2f})" for w in sides)
        )
    for w in sides:
        assert w.ratio <= RIM_REACHED.get(name, RIM_RATIO)
