"""Heads that read as faces: for the sample and every shared photo and drawing the build
writes 3/4 close-ups of the head (bind pose and a run frame, textured and plain) to
build/consumers/heads/ for a person to look at, and its face-likeness figures
(`tools/measure_heads.py`) hold: no folded triangles on the head, and where the photo shows
the face (nose and eyes detected) the nose stands ahead of the eyes about as far as on the
fitted template, no fold across the eyes, no step on the mouth, and the geometry's nose lies
where the texture's is. And the head shows no line where its front and back meet: the
colour step across that rim in side views (`head_seam`) stays under `SEAM_STEP`.

Items that do not reach a bound yet carry the figure they reach in `REACHED` (measured), so
a regression fails and an improvement shows in the printout.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from built import built, per_item
from testdata import items

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from measure_heads import contact_sheet, face_figures, head_seam

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
#: Refused by design (its feet run into the image's edge), so it has no head to look at.
REFUSED = {"mpii_060754485_man_by_truck"}
FOLDERS = [REPO / "samples" / "person", *(p for p in items() if p.name not in REFUSED)]
#: The nose ahead of the eyes: at least this fraction of the fitted template's relief, and at
#: most this multiple of it (with the face-depth prior, `exporter.surface.face_prior`, the
#: builds reach 0.76 (the woman, 0.30 before it) to 1.12 (the skier)).
RELIEF = (0.7, 1.6)
#: Largest dihedral angle (degrees) on the head around the eye line: creases, not a fold (the
#: builds reach 34-61 since the template's views see closed eyelids, 47-63 before).
EYE_FOLD_DEG = 65.0
#: Largest depth jump (mm) between neighbouring pixel rows on the mouth's profile (the
#: builds reach 2.6-4.5 mm; a step at the mouth is a centimetre).
MOUTH_STEP_MM = 6.0
#: How much farther (eye distances) the geometry's nose may lie from the keypoint than the
#: template's from its landmark.
NOSE_OFFSET = 0.25
#: Colour step (0..255) across the head's front/back rim seen from the sides, as the
#: close-ups show it (1024 px atlases reach 2.7-9.0; 7.9-24 when the renders shaded each chart
#: side with its own normals, a crease line down the side of every head).
SEAM_STEP = 12.0
#: item -> {figure: bound reached}, where an item does not meet the bound above yet.
REACHED: dict[str, dict[str, float]] = {
    # The drawings' heads fold at their outline (ad_char2: cracks at the crown beside its drawn
    # pigtail; ad_char1: flaps at the sides), where front and back meet.
    "ad_char1": {"folded": 4, "seam_step": 13.0},
    "ad_char2": {"folded": 29},
    "ad_char3": {"folded": 2, "seam_step": 15.0},
    # ... and their ink outline runs along the rim on the front only (12.4 and 14.6).
}


def _within(name: str, figure: str, value: float, bound: float, above: bool = False) -> bool:
    reached = REACHED.get(name, {}).get(figure)
    limit = bound if reached is None else reached
    return value >= limit if above else value <= limit


@pytest.mark.parametrize("folder", per_item(FOLDERS), ids=lambda p: p.name)
def test_head_reads_as_a_face(folder, debug_dir, capsys):
    import cv2

    result = built(folder)
    out = debug_dir / "heads"
    out.mkdir(exist_ok=True)
    cv2.imwrite(str(out / f"{folder.name}.png"), contact_sheet(result.character)[..., ::-1])
    fig = face_figures(result)
    seam = head_seam(result)
    with capsys.disabled():
        print(f"\n[head] {folder.name:32s} {fig.rounded()} seam {seam}")
    name = folder.name
    assert _within(name, "folded", fig.folded, 0)
    assert _within(name, "seam_step", seam["seam_step"], SEAM_STEP)
    if fig.relief_mm is None:  # a drawing: no facial keypoints to measure the face by
        return
    assert _within(name, "relief_low", fig.relief_mm, RELIEF[0] * fig.template_relief_mm, True)
    assert _within(name, "relief_high", fig.relief_mm, RELIEF[1] * fig.template_relief_mm)
    assert _within(name, "eye_fold_deg", fig.eye_fold_deg, EYE_FOLD_DEG)
    assert _within(name, "mouth_step_mm", fig.mouth_step_mm, MOUTH_STEP_MM)
    nose = fig.template_nose_offset + NOSE_OFFSET
    assert _within(name, "nose_offset", fig.nose_offset, nose)
