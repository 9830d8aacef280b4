"""Smooth surfaces: built characters have no more creases and folds than bounds measured on
the template body (`tools/measure_creases.py`: welded mesh, dihedral angle between
neighbouring triangles).

The issue's bound is a sharp-edge fraction (dihedral > 90 degrees) at most 1.5 times the
template's and no more edges folded past 150 degrees than the template's own 3. Every item
(the sample and the shared photos and drawings) is held to it; the printout shows the figures.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from built import built
from testdata import DATA

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from measure_creases import creases

from exporter.body.template import load_template

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
#: The items. They reach the bound with the creases the decimation leaves relaxed
#: (`exporter.surface.smooth.relax_creases`), the part meshes' sources removed
#: (`exporter.surface.parts`, strips of arm labels joined to the body in
#: `exporter.occlusion.layout`, normals beside the rim blended towards the contour,
#: `CONTOUR_BAND`) and front and back parted into a wedge where the integrated front runs
#: behind the back (`exporter.surface.build.PART_WEDGE`: ad_char1 0.17 % / 5 -> 0.15 % / 1).
#: Before the first three: ryota 0.30 % / 5, woman 0.62 % / 12, skier 0.57 % / 11,
#: businessman 0.67 % / 31, yoga 1.06 % / 20, ad_char1 0.98 % / 25, ad_char2 1.24 % / 59,
#: ad_char3 1.25 % / 96, stick figure 1.54 % / 27.
ITEMS = (
    "sample/person",
    "photos/pifu_ryota",
    "photos/pixabay_woman_standing_render",
    "photos/coco_000000000785_skier",
    "photos/pixabay_businessman_suit",
    "photos/pixabay_yoga_tree_pose",
    "drawings/ad_char1",
    "drawings/ad_char2",
    "drawings/ad_char3",
    "synthetic/stick_figure",
)


def _folder(name: str) -> Path:
    return REPO / "samples" / "person" if name == "sample/person" else DATA / name


@pytest.fixture(scope="module")
def template_creases():
    mesh = load_template().shape().mesh()
    return creases(mesh.points, mesh.faces)


@pytest.mark.parametrize("name", ITEMS)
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
    assert got.sharp_fraction <= 1.5 * template_creases.sharp_fraction
    assert got.folded <= template_creases.folded
    assert result.metrics["silhouette_iou"] >= 0.97
