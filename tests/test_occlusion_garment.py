"""Garment detection: a skirt flaring past the template's legs is a garment, legs are not,
and a painted label map decides over the silhouette."""

from __future__ import annotations

import numpy as np

from exporter.body.parts import PART_INDEX
from exporter.occlusion.garment import find_garment

TORSO, LEG_L, LEG_R = PART_INDEX["torso"], PART_INDEX["leg_l"], PART_INDEX["leg_r"]


def scene(skirt: bool):
    """A 200x120 person: torso rows 20-80, template legs rows 80-190 (two columns of 14 px);
    with `skirt`, the silhouette flares to 70 px wide over rows 80-130."""
    h, w = 200, 120
    legs = np.zeros((h, w), bool)
    legs[80:190, 40:54] = legs[80:190, 66:80] = True
    mask = legs.copy()
    mask[20:80, 38:82] = True
    labels = np.full((h, w), -1, np.int16)
    labels[mask] = TORSO
    labels[legs & (np.arange(w) < 60)] = LEG_L
    labels[legs & (np.arange(w) >= 60)] = LEG_R
    if skirt:
        for r in range(80, 130):
            half = 20 + (r - 80) // 3
            mask[r, 60 - half : 60 + half] = True
        labels[mask & (labels < 0)] = LEG_L
    return mask, labels, legs


def test_a_skirt_is_a_garment_over_its_rows():
    mask, labels, legs = scene(skirt=True)
    g = find_garment(mask, labels, legs)
    assert g is not None and not g.painted and g.flare > 1.3
    rows = np.flatnonzero(g.band.any(axis=1))
    assert rows[0] == 80 and 120 <= rows[-1] <= 135  # the skirt's rows, not the lower legs
    assert not (g.band & ~mask).any()


def test_legs_are_not_a_garment():
    mask, labels, legs = scene(skirt=False)
    assert find_garment(mask, labels, legs) is None


def test_painted_labels_decide():
    mask, labels, legs = scene(skirt=True)
    painted = mask.copy()
    as_legs = labels.copy()
    as_legs[mask & (np.arange(mask.shape[1]) < 60) & (np.arange(mask.shape[0])[:, None] >= 80)] = (
        LEG_L
    )
    as_legs[mask & (np.arange(mask.shape[1]) >= 60) & (np.arange(mask.shape[0])[:, None] >= 80)] = (
        LEG_R
    )
    assert find_garment(mask, as_legs, legs, given=painted) is None  # legs painted: no cloth
    plain, plain_labels, plain_legs = scene(skirt=False)
    as_cloth = plain_labels.copy()
    as_cloth[100:140][plain[100:140]] = TORSO  # the user paints a tunic over the thighs
    g = find_garment(plain, as_cloth, plain_legs, given=plain.copy())
    assert g is not None and g.painted
    assert np.flatnonzero(g.band.any(axis=1))[-1] == 139
