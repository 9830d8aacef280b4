"""Skin-weight relaxation: a hard weight step that tears in motion is spread out."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.character import Skin
from exporter.surface.relax import edge_elongation, pose_matrices, relax_skin, weld, welded_edges


def strip(n: int = 200):
    """A 2 m strip along x (two rows of vertices), joint 0 at x=0, joint 1 at x=1 m; the
    weights step from joint 0 to joint 1 at the middle, with a UV-seam copy of a vertex at
    the step."""
    x = np.linspace(0.0, 2.0, n)
    pts = np.concatenate([np.stack([x, np.zeros(n), np.zeros(n)], 1),
                          np.stack([x, np.full(n, 0.05), np.zeros(n)], 1)])  # fmt: skip
    faces = []
    for i in range(n - 1):
        a, b, c, d = i, i + 1, n + i, n + i + 1
        faces += [(a, b, d), (a, d, c)]
    m = n // 2  # vertex 2n is a seam copy of vertex m, beside the step
    pts = np.vstack([pts, pts[m : m + 1]])
    faces = np.array([*faces, (2 * n, m + 1, n + m + 1)], np.int32)
    side = (pts[:, 0] > 1.0).astype(np.int32)
    skin = Skin(
        indices=np.stack([side, 1 - side], 1).astype(np.int32),
        weights=np.tile(np.array([1.0, 0.0], np.float32), (len(pts), 1)),
    )
    bind = np.tile(np.eye(4), (2, 1, 1))
    bind[1, 0, 3] = 1.0
    pose = bind.copy()
    pose[1, :3, :3] = Rotation.from_rotvec([0, 0, 0.6]).as_matrix()  # joint 1 bends
    pose[1, 1, 3] = 0.3  # and lifts 30 cm: the step between the joints tears
    return pts, faces, skin, bind, np.stack([bind, pose])


def worst(pts, faces, skin, bind, poses):
    ids, rep = weld(pts)
    edges = welded_edges(faces, ids)
    p = pts[rep]
    from exporter.surface.relax import PosedPoints

    posed = PosedPoints(p, skin.indices[rep], skin.weights[rep], pose_matrices(bind, poses)).points
    rest = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
    return float(edge_elongation(posed, edges, rest).max())


def test_a_tearing_step_is_relaxed_below_the_target():
    pts, faces, skin, bind, poses = strip()
    before = worst(pts, faces, skin, bind, poses)
    assert before > 0.045  # the step tears: the edge across it lengthens
    relaxed, report = relax_skin(pts, faces, skin, bind, poses, target=0.02)
    after = worst(pts, faces, relaxed, bind, poses)
    assert after <= 0.02 + 1e-9
    assert abs(report.before_m - before) < 1e-9 and abs(report.after_m - after) < 1e-9
    np.testing.assert_allclose(relaxed.weights.sum(1), 1.0, atol=1e-6)
    # vertices far from the step keep their weights bit for bit
    far = np.abs(pts[:, 0] - 1.0) > 0.5
    assert np.array_equal(relaxed.weights[far], skin.weights[far])
    assert np.array_equal(relaxed.indices[far], skin.indices[far])
    # the seam copy was relaxed with its twin and keeps the same weights
    m = (len(pts) - 1) // 4
    assert not np.array_equal(relaxed.weights[m], skin.weights[m])
    assert np.array_equal(relaxed.weights[-1], relaxed.weights[m])
    assert np.array_equal(relaxed.indices[-1], relaxed.indices[m])


def test_nothing_to_relax_returns_the_same_skin():
    pts, faces, skin, bind, poses = strip()
    relaxed, report = relax_skin(pts, faces, skin, bind, poses[:1])  # bind pose only
    assert relaxed is skin and report.vertices == 0 and report.after_m == report.before_m


def test_a_round_grows_around_the_worst_tear_first():
    """Two steps: joint 1 lifts 30 cm from joint 0, joint 2 only 10 cm more. The first round
    relaxes around the 30 cm step only; the milder one keeps its weights until it is the
    worst."""
    n = 300
    x = np.linspace(0.0, 3.0, n)
    pts = np.concatenate([np.stack([x, np.zeros(n), np.zeros(n)], 1),
                          np.stack([x, np.full(n, 0.05), np.zeros(n)], 1)])  # fmt: skip
    faces = np.array(
        [f for i in range(n - 1) for f in ((i, i + 1, n + i + 1), (i, n + i + 1, n + i))],
        np.int32,
    )
    joint = np.digitize(pts[:, 0], [1.0, 2.0]).astype(np.int32)
    skin = Skin(
        indices=np.stack([joint, (joint + 1) % 3], 1).astype(np.int32),
        weights=np.tile(np.array([1.0, 0.0], np.float32), (len(pts), 1)),
    )
    bind = np.tile(np.eye(4), (3, 1, 1))
    pose = bind.copy()
    pose[1, 1, 3], pose[2, 1, 3] = 0.3, 0.4
    poses = np.stack([bind, pose])
    relaxed, report = relax_skin(pts, faces, skin, bind, poses, target=0.02, rounds=1)
    changed = np.any(relaxed.weights != skin.weights, axis=1) | np.any(
        relaxed.indices != skin.indices, axis=1
    )
    assert changed[np.abs(pts[:, 0] - 1.0) < 0.015].all()
    assert not changed[np.abs(pts[:, 0] - 2.0) < 0.3].any()
    assert report.rounds == 1 and report.after_m < report.before_m


def test_unique_edges_match_numpys_row_unique():
    from exporter.geometry import unique_edges

    rng = np.random.default_rng(5)
    e = np.sort(rng.integers(0, 40, (500, 2)), axis=1).astype(np.int32)
    got = unique_edges(e)
    np.testing.assert_array_equal(got, np.unique(e, axis=0))
    assert got.dtype == np.int32
    assert unique_edges(np.zeros((0, 2), np.int64)).shape == (0, 2)
