"""Contacts: parts the skeleton moves apart touching in the photo are cut apart.

A synthetic photo of the template with its arms hanging against the torso and the hands on
the thighs (`tools/make_synthetic.py`, pose ``hands_on_thighs``) is reconstructed with the
true fit: the contacts are found, the arms become their own parts, no triangle joins a hand
to a thigh, and the body part (torso, head, legs) covers the true body's silhouette behind
the arms. Units: the skin restriction and the slit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from exporter.body.parts import PART_INDEX, bone_part
from exporter.body.template import load_template
from exporter.character import Skin
from exporter.maps import rasterize
from exporter.occlusion.contacts import slit
from exporter.occlusion.layout import BODY_PARTS, render_part
from exporter.pipeline import BuildOptions, reconstruct
from exporter.progress import Progress
from exporter.surface.part_skin import allowed_bones, restrict_skin

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import make_synthetic as ms


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.fixture(scope="module")
def scene():
    t = load_template()
    s = ms.synthetic("hands_on_thighs", size=(512, 768))
    rec = reconstruct(
        s.mask, ms.true_fit(s), t, BuildOptions(), Progress(mode="quiet"), image=s.image
    )
    return t, s, rec


@pytest.mark.slow
def test_contacts_found_and_arms_cut_off(scene):
    _, _, rec = scene
    pairs = {tuple(sorted(c.parts)) for c in rec.layout.contacts}
    assert ("arm_l", "torso") in pairs and ("arm_r", "torso") in pairs
    assert ("arm_l", "leg_l") in pairs and ("arm_r", "leg_r") in pairs
    assert {"arm_l", "arm_r"} <= {p.name for p in rec.layout.parts}
    assert all(c.length_px >= 4 for c in rec.layout.contacts)


@pytest.mark.slow
def test_no_triangle_joins_a_hand_to_a_thigh(scene):
    t, _, rec = scene
    m = rec.surface
    owner = np.array([bone_part(n) for n in t.names])
    main = np.asarray(m.skin.indices)[:, 0]
    hand = np.array(["hand" in n or n.split("_")[0] in ("thumb", "index", "middle", "ring",
                     "pinky") for n in t.names])[main]  # fmt: skip
    thigh = np.char.startswith(np.array(t.names)[main], "thigh")
    f = np.asarray(m.faces)
    joins = (hand[f].any(axis=1)) & (thigh[f].any(axis=1))
    assert hand.any() and thigh.any()
    assert not joins.any(), f"{int(joins.sum())} triangles join hand and thigh vertices"
    # every vertex of an arm part moves with arm or torso bones only
    arm_side = np.isin(owner[main], ("arm_l", "arm_r"))
    leg_side = np.isin(owner[main], ("leg_l", "leg_r"))
    assert not (arm_side[f].any(axis=1) & leg_side[f].any(axis=1)).any()


@pytest.mark.slow
def test_body_part_covers_the_true_body_behind_the_arms(scene):
    t, s, rec = scene
    m = rec.surface
    owner = np.array([bone_part(n) for n in t.names])[np.asarray(m.skin.indices)[:, 0]]
    body_vertex = np.isin(owner, BODY_PARTS)
    faces = np.asarray(m.faces)[body_vertex[np.asarray(m.faces)].all(axis=1)]
    seen = rasterize(np.asarray(m.points, np.float64), faces, s.camera).mask
    ids = tuple(PART_INDEX[n] for n in BODY_PARTS)
    truth = render_part(s.points, t.faces, t.part_labels, ids, s.camera, "front", cull=False)
    assert _iou(seen, truth.mask) >= 0.95


def test_skin_restricted_to_the_part_bones():
    names = load_template().names
    j = {n: i for i, n in enumerate(names)}
    skin = Skin(
        indices=np.array(
            [
                [j["calf_l"], j["calf_r"], j["pelvis"], 0],  # left leg, a right-leg weight
                [j["calf_l"], j["thigh_l"], 0, 0],  # left leg, nothing forbidden
                [j["hand_r"], j["lowerarm_r"], 0, 0],
            ],  # labelled left leg: all forbidden
            np.int32,
        ),
        weights=np.array([[0.5, 0.3, 0.2, 0], [0.7, 0.3, 0, 0], [0.6, 0.4, 0, 0]], np.float32),
    )
    leg_l = PART_INDEX["leg_l"]
    out = restrict_skin(skin, np.array([leg_l, leg_l, leg_l], np.int16), names)
    assert out.indices[0, 0] == j["calf_l"] and out.weights[0, 0] == pytest.approx(0.8)
    assert out.indices[0, 1] == j["pelvis"] and out.weights[0, 1] == pytest.approx(0.2)
    assert np.array_equal(out.indices[1], skin.indices[1])
    assert np.array_equal(out.weights[1], skin.weights[1])
    assert out.indices[2, 0] == j["thigh_l"] and out.weights[2, 0] == 1.0
    np.testing.assert_allclose(out.weights.sum(1), 1.0, atol=1e-6)
    allowed = allowed_bones(names)
    assert allowed[PART_INDEX["torso"], j["upperarm_l"]]  # the shoulder moves with the arm
    assert not allowed[PART_INDEX["torso"], j["hand_l"]]
    assert not allowed[PART_INDEX["arm_l"], j["hand_r"]]
    # unlabelled vertices keep their weights
    same = restrict_skin(skin, np.full(3, -1, np.int16), names)
    assert same is skin


def test_slit_keeps_one_region():
    mask = np.zeros((40, 30), bool)
    mask[5:35, 5:25] = True
    open_cut = np.zeros_like(mask)
    open_cut[20:35, 14:16] = True  # from the bottom edge up: a slit between two legs
    out = slit(mask, open_cut)
    assert not (out & open_cut).any() and out.sum() == mask.sum() - open_cut.sum()
    through = np.zeros_like(mask)
    through[5:35, 14:16] = True  # would split the region in two: not cut
    assert np.array_equal(slit(mask, through), mask)
