"""The neutral body's chest gets the male body's relief (`exporter.body.chest_relief`)."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.body.chest_relief import CHEST_JOINT, flat_chest
from exporter.body.macros import ShapeParams
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template


def _relief(body, male) -> float:
    """Spread (m) of the chest front's depth offset from the male body, after removing its
    best plane: the bumps and folds of a bust, 0 for the male chest itself."""
    j = body.names.index(CHEST_JOINT)
    p, pm = body.points - body.heads[j], male.points - male.heads[j]
    front = (
        (body.part_labels == PART_INDEX["torso"])
        & (p[:, 1] > 0.02)
        & (p[:, 1] < 0.18)
        & (p[:, 2] > 0.05)
        & (np.abs(p[:, 0]) < 0.12)
    )
    dz = p[front, 2] - pm[front, 2]
    a = np.c_[p[front, :2], np.ones(front.sum())]
    fit = np.linalg.lstsq(a, dz, rcond=None)[0]
    return float(np.std(dz - a @ fit))


@pytest.mark.parametrize("gender", [0.0, 0.5])
def test_bust_relief_is_removed_and_only_depth_moves(gender):
    t = load_template()
    body = t.shape(ShapeParams(gender=gender, weight=0.6))
    male = t.shape(ShapeParams(gender=1.0, weight=0.6))
    flat = flat_chest(body, t)
    before, after = _relief(body, male), _relief(flat, male)
    assert before > 0.002  # millimetres of bust
    assert after < 0.75 * before, (before, after)  # measured 0.64 (neutral), 0.68 (female)
    forward = flat.points[:, 2] - body.points[:, 2]
    assert forward.max() < 0.001  # no deeper anywhere
    assert forward.min() > -0.02
    moved = np.abs(flat.points - body.points)
    assert moved[:, :2].max() == 0.0  # x, y stay: the frontal silhouette is the same
    off_torso = body.part_labels != PART_INDEX["torso"]
    assert moved[off_torso].max() == 0.0
    np.testing.assert_array_equal(flat.heads, body.heads)  # the rig stays


def test_male_body_is_unchanged():
    t = load_template()
    body = t.shape(ShapeParams(gender=1.0))
    assert flat_chest(body, t) is body
