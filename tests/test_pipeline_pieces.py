"""No part piece behind the body: every connected component of a built mesh apart from the
body (an arm built as its own part, a hand cut apart where it touches the body) lies, at
the photo's camera, not wholly behind the rest of the mesh around it in the image
(`tools/measure_pieces.py`, ``behind_cm``), and the pieces of the defect found on the
businessman built from detection alone touch the rest in 3D (``gap_cm``), in the photo's
pose and over the run clip (`posed_gaps`).

The defect: the fit put the businessman's right arm behind his back, its hand showing
beside his elbow; the photo's pixels there became an arm piece at the template hand's
depth, 4.00-4.11 m against the body's 3.12-3.81 m (behind 43.5 cm, gap 40.1 cm; mirrored
47.8 / 42.8 cm, that piece touching only the other arm in the image). The surface stage now
moves a piece lying wholly behind what it touches forward until it abuts it and skins it
like that (`exporter.surface.parts.joined`): 3.52-3.63 m (behind -4.5, gap 0.9; mirrored
-13.7 / 0.9); over the run clip its gap 25.7 -> 0.9 cm (mirrored 24.9 -> 0.6).

The woman built from detection alone lost her left upper arm: its sleeve, the shirt's colour,
went to the torso (and L_init had lost the template arm lying on S's outline), so her arm
piece started mid-arm and over the run clip floated 6.29 cm off the body (1.16 cm at rest).
The label stage now leads an arm that stops short of its shoulder back up to it
(`exporter.occlusion.arm_roots`): 0.26 cm (mirrored 4.71 -> 0.19, a darkened crop
5.95 -> 0.24 cm).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import pytest
from built import built, per_item
from testdata import DATA, PHOTOS, items

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from measure_pieces import mesh_pieces, posed_gaps

from exporter.occlusion.layout import ARM_PARTS
from exporter.pipeline import BuildOptions, build

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
#: A piece's nearest point may lie at most this far (cm) behind the farthest point of the
#: mesh around it in the image (below 0: some of it is in front of or beside the body).
MAX_BEHIND_CM = 0.0
#: A piece of the defect lies at most this far (cm) from the rest of the mesh in 3D (the
#: vertex spacing leaves 0.1-2.6 cm on pieces joined at the shoulder).
MAX_GAP_CM = 3.0
#: The items with their shipped annotations (the feet-cut man is refused by `build`).
ITEMS = [REPO / "samples" / "person"] + [
    p for p in items() if p.name != "mpii_060754485_man_by_truck"
]
BUSINESSMAN = PHOTOS / "pixabay_businessman_suit" / "image.jpg"
WOMAN = PHOTOS / "pixabay_woman_standing_render" / "image.png"
YOGA = PHOTOS / "pixabay_yoga_tree_pose" / "image.jpg"


def _pieces(result):
    ch = result.character
    return mesh_pieces(ch.mesh.points, ch.mesh.faces, ch.mesh.part_labels, ch.camera)


def test_items_are_there():
    assert len(ITEMS) >= 9 and all(p.is_dir() for p in ITEMS), ITEMS


@pytest.mark.parametrize("folder", per_item(ITEMS), ids=lambda p: p.name)
def test_no_piece_behind_the_body(folder):
    pieces = _pieces(built(folder))
    print(folder.relative_to(DATA if DATA in folder.parents else REPO), pieces)
    assert all(q.behind_cm <= MAX_BEHIND_CM for q in pieces), pieces


@pytest.mark.parametrize("mirrored", [False, True], ids=["photo", "mirrored"])
def test_detected_businessman_pieces_join_the_body(mirrored, tmp_path):
    image = BUSINESSMAN
    if mirrored:
        image = tmp_path / "image.png"
        cv2.imwrite(str(image), cv2.flip(cv2.imread(str(BUSINESSMAN)), 1))
    result = build(image, BuildOptions(texture_size=256))
    pieces, posed = _pieces(result), posed_gaps(result.character)
    print(pieces, posed)
    assert pieces, "the arms crossing the body are pieces of their own"
    assert all(q.behind_cm <= MAX_BEHIND_CM for q in pieces), pieces
    assert all(q.gap_cm <= MAX_GAP_CM for q in pieces), pieces
    assert max(posed) <= MAX_GAP_CM, posed  # and stay joined in motion


def test_detected_woman_arm_stays_on_the_shoulder():
    result = build(WOMAN, BuildOptions(texture_size=256))
    posed = posed_gaps(result.character)
    print(_pieces(result), posed)
    assert posed, "her arms are pieces of their own"
    assert max(posed) <= MAX_GAP_CM, posed


def test_detected_yoga_hand_is_no_piece_of_its_own():
    """The yoga pose from detection (426 x 640): the labels lost the left forearm in front
    of the chest, and the left hand, pressed to the right one, was an island of ``arm_l``
    built as a piece of its own (``arm_l.2``, 252 vertices) at the template hand's depth on
    its bones: 7.6 cm off the body at rest, 11.7 cm over the run clip. It is relabelled to
    the right arm it lies on (`exporter.occlusion.layout.stray_islands`): each arm is one
    piece, the right one 0.05 cm from the body at rest, 4.0 cm over the run clip."""
    result = build(YOGA, BuildOptions(texture_size=256))
    pieces, parts = _pieces(result), [p.name for p in result.recon.layout.parts]
    print(parts, pieces)
    assert not [n for n in parts if n.split(".")[0] in ARM_PARTS and "." in n], parts
    arms = [max(q.parts, key=q.parts.get) for q in pieces]
    assert len(arms) == len(set(arms)), pieces  # no arm in two pieces
