"""Characters hold together in motion: on the sample and every photo and drawing of
tests/data (its annotations and masks where present), built with the four built-in clips and
written as USD, no mesh edge stretches by more than 6 cm in any clip, as UsdSkel skins it
(`exporter.usd.stretch`). The template body alone reaches 4.0 cm.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from built import built, per_item
from testdata import items

from exporter.usd import write_character
from exporter.usd.stretch import WARN_CM, measure_stretch

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
ITEMS = {"sample/person": REPO / "samples" / "person"} | {
    f"{p.parent.name}/{p.name}": p
    for p in items()
    if p.name != "mpii_060754485_man_by_truck"  # feet cut by the frame: build refuses it
}


@pytest.mark.parametrize("name", per_item(ITEMS, ITEMS.get))
def test_no_edge_stretches_past_the_bound(name, tmp_path, capsys):
    result = built(ITEMS[name])
    report = measure_stretch(write_character(result.character, tmp_path / "c.usdc"))
    worst = {c.clip: round(c.max_edge_elongation_cm, 2) for c in report.clips}
    with capsys.disabled():
        print(f"\n[stretch] {name:40s} {worst} relaxed {result.metrics['skin_relaxation']}")
    assert result.metrics["silhouette_iou"] >= 0.97
    assert max(worst.values()) <= WARN_CM, worst
