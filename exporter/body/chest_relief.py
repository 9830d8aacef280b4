"""The chest of a body without evidence for a bust: the male body's relief, at this body's size.

MakeHuman's gender slider mixes the female and male targets, so the neutral body (0.5) keeps
half a bust: in the fitted template's normals, hence in the built mesh, three men of the
shared photos showed breasts and an under-bust fold. Its chest is only a little deeper than
a male chest of the same width (front-to-back thickness over width at the bust: female 0.74,
neutral 0.72, male 0.68); what reads as a bust is relief, bumps and folds of the neutral front
surface less the male's (scaled by the torso widths, relative to the chest joint) on a smooth
offset.

`flat_chest` removes the bumps of that relief: over the front of the chest it pushes back the
positive high-pass part (the difference less its Gaussian average over `RADIUS`, through a
smooth max(0, ·)) of the depth offset from the male body with the same other sliders, weighted
by a smooth window (the chest band in height, the front of the torso, inside its sides). The
chest keeps this body's overall depth and width and ends no deeper anywhere (forward moves
are under a millimetre); the folds are left, as filling them moved the torso's front in
front of crossed forearms and broke the businessman's arm parts. Only depth (z, the body's
forward axis in the rest pose) moves; joints, skin weights and the frontal silhouette stay.
On the default neutral body the breasts move back by up to 5.2 mm and the bust relief
(`tests/test_chest_relief.py`) drops from 4.2 to 2.7 mm; a body of gender 1 is unchanged.
The fit applies it to bodies of gender 0.5 and more: only a female verdict (silhouette
evidence or `--body female`) keeps the template's bust.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from exporter.body.parts import PART_INDEX
from exporter.geometry import smoothstep

CHEST_JOINT = "spine_03"
#: Gaussian averaging radius (m) of the offset: wider than a breast, narrower than the torso.
RADIUS = 0.12
#: The chest band, metres above the chest joint (default body; scaled by torso width):
#: weight rising over the first pair, falling over the second.
BAND = ((-0.06, 0.0), (0.2, 0.26))
SOFT = 0.001  # m, the softness of the max(0, relief) that keeps only the bumps
FRONT_RAMP = 0.03  # weight rises over this depth (m) ahead of the chest joint
#: Sides: full weight inside this share of the torso's half width, none beyond the second.
SIDES = (0.95, 1.25)


def _half_width(p: np.ndarray, torso: np.ndarray) -> float:
    """Half the torso's width (m) in the row of the chest joint, points relative to it."""
    row = torso & (np.abs(p[:, 1]) < 0.01)
    return 0.5 * float(np.ptp(p[row, 0]))


def flat_chest(body, template):
    """`body` (a shaped rest `Body`) with the male body's chest relief (module docstring)."""
    if body.params.gender >= 1.0:
        return body
    male = template.shape(replace(body.params, gender=1.0))
    j = body.names.index(CHEST_JOINT)
    p = body.points - body.heads[j]
    pm = male.points - male.heads[j]
    torso = body.part_labels == PART_INDEX["torso"]
    half = _half_width(p, torso)
    scale = half / _half_width(pm, torso)
    (a0, a1), (b0, b1) = ((lo * scale, hi * scale) for lo, hi in BAND)
    w = (
        smoothstep((p[:, 1] - a0) / (a1 - a0))
        * smoothstep((b1 - p[:, 1]) / (b1 - b0))
        * smoothstep(p[:, 2] / FRONT_RAMP)
        * smoothstep((SIDES[1] * half - np.abs(p[:, 0])) / ((SIDES[1] - SIDES[0]) * half))
    )
    w[~torso] = 0.0
    near = np.flatnonzero(torso & (w > 0))
    if not len(near):
        return body
    # the offset is averaged over the torso around the window, so the window's edge sees
    # the same smooth offset on both sides
    tree = cKDTree(p[torso])
    around = np.flatnonzero(torso)
    dz = p[:, 2] - scale * pm[:, 2]
    pairs = tree.sparse_distance_matrix(cKDTree(p[near]), RADIUS, output_type="coo_matrix")
    k = np.exp(-((pairs.data / (0.5 * RADIUS)) ** 2))
    kernel = sparse.coo_matrix((k, (pairs.col, pairs.row)), shape=(len(near), len(around)))
    kernel = kernel.tocsr()
    total = np.asarray(kernel.sum(axis=1)).ravel() + 1.0  # zero distances are not stored:
    average = (kernel @ dz[around] + dz[near]) / total  # ... the centre's own weight is 1
    relief = dz[near] - average
    # only the bumps go: the chest ends no deeper than it was (a smooth max(0, relief), so the
    # surface keeps its continuity where the relief changes sign)
    bumps = SOFT * np.logaddexp(0.0, relief / SOFT) - SOFT * np.log(2.0)
    points = body.points.copy()
    points[near, 2] -= w[near] * bumps
    return replace(body, points=points)
