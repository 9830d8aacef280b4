"""Characters hold together in motion: on the sample and every photo and drawing of
tests/data (its annotations and masks where present), built with the four built-in clips and
written as USD, no mesh edge stretches by more than 6 cm in any clip, as UsdSkel skins it
(`exporter.usd.stretch`). The template body alone reaches 4.0 cm.

Items the project cannot hold together yet are strict xfails with the measured reason, so a
fix shows up as an unexpected pass.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from testdata import items

from exporter.pipeline import BuildOptions, build
from exporter.usd import write_character
from exporter.usd.stretch import WARN_CM, measure_stretch

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
ITEMS = {"sample/person": REPO / "samples" / "person"} | {
    f"{p.parent.name}/{p.name}": p
    for p in items()
    if p.name != "mpii_060754485_man_by_truck"  # feet cut by the frame: build refuses it
}
KNOWN = {
    "photos/pixabay_businessman_suit": "arms crossed over the chest are fitted as arms at the "
    "sides: the forearms stay in the body part and the relaxed skin still stretches ~11 cm",
    "photos/pixabay_yoga_tree_pose": "the knee folded flat against the other leg unfolds in "
    "every clip; relaxing 20 % of the mesh leaves ~13 cm",
    "drawings/ad_char1": "a round body over short legs: the belly's skin blends into both "
    "thighs and stretches ~10 cm in run",
    "drawings/ad_char2": "the skirt's band is blended between pelvis and legs, and its hem "
    "still stretches ~6.5 cm in run",
}


@pytest.mark.parametrize("name", list(ITEMS))
def test_no_edge_stretches_past_the_bound(name, tmp_path, request, capsys):
    if name in KNOWN:
        request.applymarker(pytest.mark.xfail(reason=KNOWN[name], strict=True))
    folder = ITEMS[name]
    image = next(iter(sorted(folder.glob("image.*"))))
    ann, mask = folder / "keypoints.json", folder / "mask.png"
    result = build(
        image,
        BuildOptions(
            clip_names=("run", "walk", "jump", "idle"),
            annotations=ann if ann.is_file() else None,
            mask=mask if mask.is_file() else None,
            texture_size=256,
        ),
    )
    report = measure_stretch(write_character(result.character, tmp_path / "c.usdc"))
    worst = {c.clip: round(c.max_edge_elongation_cm, 1) for c in report.clips}
    with capsys.disabled():
        print(f"\n[stretch] {name:40s} {worst} relaxed {result.metrics['skin_relaxation']}")
    assert result.metrics["silhouette_iou"] >= 0.97
    assert max(worst.values()) <= WARN_CM, worst
