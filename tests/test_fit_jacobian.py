"""The fit's Jacobian probes pose columns together (`_Problem.pose_dependency`): exact only if
a row the dependency leaves out of a column never moves with it. Checked to the bit under
large random moves of every pose column, with the silhouette terms on and limbs pressed
into each other (penetration rows active)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exporter.body import fit_prior as fp
from exporter.body.fit import FitOptions, _probe_groups, _Problem
from exporter.body.template import load_template
from exporter.photo.analyze import analyze

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "person"


@pytest.fixture(scope="module")
def problem():
    subject = analyze(SAMPLE / "image.png", SAMPLE / "keypoints.json", SAMPLE / "mask.png").subject
    h, w = subject.mask.shape
    prob = _Problem(load_template(), subject.keypoints, subject.mask, (w, h), FitOptions())
    prob.use_sil = True
    shape = np.full(prob.n_shape, 0.5)
    prob.start_stage(shape, uses_shape=False)
    return prob


def _states(prob: _Problem, rng, count: int) -> list[np.ndarray]:
    """Random poses inside the joint limits, in front of a camera that sees the whole
    person: of 200, the `count` with the most limb pairs in contact."""
    x = np.zeros((200, prob.size))
    x[:, prob.shape0 :] = 0.5
    x[:, :6] = [0.0, 0.0, 0.0, 0.0, -0.9, -4.5]
    lo, hi = prob.layout.low, prob.layout.high
    x[:, prob.pose0 : prob.shape0] = lo + (hi - lo) * rng.uniform(0.1, 0.9, (200, len(lo)))
    rest = prob.rest(x[:1, prob.shape0 :])
    world = prob.kin.world(rest, np.zeros(200, dtype=np.int64), x[:, prob.pose0 : prob.shape0])
    contacts = (fp.penetration(prob.caps, world, per_pair=True) > 0).sum(axis=1)
    best = np.argsort(-contacts, kind="stable")[:count]
    assert (contacts[best] >= 2).all()
    return list(x[best])


def test_rows_outside_the_dependency_do_not_move(problem):
    prob = problem
    rng = np.random.default_rng(7)
    which = np.zeros(1, dtype=np.int64)
    moved = np.zeros(prob.n_pose, dtype=bool)
    for x in _states(prob, rng, 4):
        rest = prob.rest(x[None, prob.shape0 :])
        prob.match, prob.near = prob.contour_match(x, rest)
        dependency = prob.pose_dependency()
        probes = np.repeat(x[None], prob.n_pose + 1, axis=0)
        step = rng.uniform(-0.5, 0.5, prob.n_pose)
        probes[1 + np.arange(prob.n_pose), prob.pose0 + np.arange(prob.n_pose)] += step
        f = prob.residuals(probes, rest, np.zeros(len(probes), dtype=np.int64))
        assert f.shape[1] == len(dependency)
        changed = (f[1:] != f[0]).T  # (R, n_pose)
        assert not (changed & ~dependency).any()
        moved |= changed.any(axis=0)
        single = prob.residuals(x[None], rest, which)[0]
        assert np.array_equal(single, f[0])
        prob.match = prob.near = None
    assert moved.all()  # every pose column moves some row: the check saw them all


def test_probe_groups_share_no_row():
    rng = np.random.default_rng(2)
    dep = rng.uniform(size=(60, 12)) < 0.1
    group = _probe_groups(dep.tobytes(), dep.shape[1])
    for g in np.unique(group):
        assert (dep[:, group == g].sum(axis=1) <= 1).all()
    assert len(np.unique(group)) < dep.shape[1]
