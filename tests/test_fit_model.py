"""The fit's fast model (`fit_model`) against the full template: same rest frames, same posed
landmark and sample vertices, same shapes, and the exactness of the Jacobian's shortcuts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from exporter.body import fit_prior as fp
from exporter.body import fit_silhouette as fs
from exporter.body.fit import _fit_vertices, _kinematics
from exporter.body.fit_landmarks import template_landmarks
from exporter.body.fit_model import ShapeModel, rodrigues
from exporter.body.macros import ShapeParams
from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
from exporter.body.template import load_template

SHAPES = (ShapeParams(), ShapeParams(0.9, 0.4, 0.6, 0.2, 0.75, 0.1), ShapeParams(0.1, 0.7))


@pytest.fixture(scope="module")
def t():
    return load_template()


def _s(p: ShapeParams) -> np.ndarray:
    return fp.shape_vector(p)


def test_shaped_subset_equals_shaped_points(t):
    ids = _fit_vertices(t).ids
    sub = t.shaped_subset(list(SHAPES), ids)
    for p, got in zip(SHAPES, sub, strict=True):
        assert np.abs(got - t.shaped_points(p)[ids]).max() < 1e-12


def test_rest_of_the_subset_equals_the_shaped_body(t):
    """Also at the corners of the fit's slider bounds (floor and crown candidates hold)."""
    verts = _fit_vertices(t)
    bounds = np.array([fp.SHAPE_BOUNDS[n] for n in fp.SHAPE_NAMES])
    corners = np.random.default_rng(5).integers(0, 2, (6, len(bounds)))
    shapes = list(SHAPES) + [fp.shape_params(bounds[np.arange(len(bounds)), c]) for c in corners]
    rest = verts.rest(verts.shaped(np.stack([_s(p) for p in shapes])))
    for k, p in enumerate(shapes):
        body = t.shape(p)
        assert np.abs(rest.rest_world[k] - body.rest_world).max() < 1e-12
        assert np.abs(rest.rest_local[k] - body.rest_local).max() < 1e-12
        assert (
            np.abs(rest.points[k, verts.sample] - body.points[verts.ids[verts.sample]]).max()
            < 1e-12
        )
        assert rest.height[k] == pytest.approx(body.points[:, 1].max(), abs=1e-12)


def test_posed_subset_equals_full_skinning(t):
    """Kinematics over 21 joints + skinning through the nearest rotated ancestor = full FK + LBS."""
    verts, kin = _fit_vertices(t), _kinematics(t)
    layout = fp.pose_layout(t.names)
    rng = np.random.default_rng(3)
    pose = rng.uniform(layout.low, layout.high, (4, layout.size)) * 0.5
    s = np.stack([_s(p) for p in SHAPES])
    rest = verts.rest(verts.shaped(s))
    which = np.array([0, 1, 2, 1])
    world = kin.world(rest, which, pose)
    mats = kin.skinning_matrices(rest, world, which)
    samples = verts.skin("sample", rest, mats, which)
    marks = verts.skin("landmark", rest, mats, which)
    lm = template_landmarks()
    for b in range(len(pose)):
        body = t.shape(SHAPES[which[b]])
        full = forward_kinematics(
            body.parents, posed_locals(body.rest_local, layout.rotations(pose[b]))
        )
        assert np.abs(world[b, kin.joints] - full[kin.joints]).max() < 1e-12
        pts = skin_points(body.points, body.skin, body.rest_world, full)
        assert np.abs(samples[b] - pts[verts.ids[verts.sample]]).max() < 1e-10
        kp = lm.positions(body.points, body.skin, body.rest_world, full)
        assert np.abs(marks[b] - kp[lm.vertex_rows]).max() < 1e-10
    # a subset of the samples gives the same rows
    sub = np.array([3, 10, 500])
    assert np.array_equal(verts.skin("sample", rest, mats, which, sub), samples[:, sub])


def test_landmark_joint_points_equal_the_weight_product():
    """The two-gather mix of joint heads is the matrix product to the bit (the fit's results
    must not change with it)."""
    lm = template_landmarks()
    heads = np.random.default_rng(1).normal(size=(7, lm.joint_weights.shape[1], 3))
    want = np.einsum("kj,bjc->bkc", lm.joint_weights, heads)
    assert np.array_equal(lm.joint_points(heads), want)


def test_rodrigues_matches_scipy():
    from scipy.spatial.transform import Rotation

    v = np.random.default_rng(0).normal(size=(50, 3)) * np.logspace(-9, 0.5, 50)[:, None]
    assert np.abs(rodrigues(v) - Rotation.from_rotvec(v).as_matrix()).max() < 1e-12


def test_shape_model_is_exact_per_slider_inside_a_piece(t):
    verts = _fit_vertices(t)
    s0 = _s(ShapeParams(0.8, 0.6, 0.6, 0.6, 0.6, 0.6))
    model = ShapeModel(verts, s0)
    for i in range(len(s0)):  # one slider within its piece: the targets mix linearly
        s = s0.copy()
        s[i] += 0.03
        assert np.abs(model.points(s[None])[0] - verts.shaped(s[None])[0]).max() < 1e-9
    # several at once: products of slider weights make it bilinear, off by well under 1 mm
    s = s0 + np.array([0.02, -0.02, 0.03, 0.01, -0.03, 0.02])
    off = np.abs(model.points(s[None])[0] - verts.shaped(s[None])[0]).max() * 0.1  # dm → m
    assert 1e-7 < off < 5e-4


def _target():
    mask = np.zeros((600, 400), bool)
    mask[100:520, 140:260] = True
    mask[180:260, 60:340] = True  # arms
    return fs.silhouette_target(mask, 420.0)


def test_outside_distance_is_bilinear_with_edge_continuation():
    tg = _target()
    xy = np.random.default_rng(1).uniform(-40, 640, (3, 400, 2))
    s = tg.scale
    coords = np.stack([xy[..., 1].ravel() * s - 0.5, xy[..., 0].ravel() * s - 0.5])
    d = map_coordinates(tg.outside.astype(np.float64), coords, order=1, mode="nearest")
    h, w = tg.outside.shape
    over = np.maximum(0, np.maximum(-coords[1], coords[1] - (w - 1))) + np.maximum(
        0, np.maximum(-coords[0], coords[0] - (h - 1))
    )
    ref = ((d + over) / s / tg.person_px * 100).reshape(xy.shape[:-1])
    assert np.abs(fs.outside_distance(tg, xy) - ref).max() < 1e-9


def test_points_far_inside_have_no_inside_term_under_small_moves():
    """What lets a Jacobian skip samples: not `near_boundary` → inside term 0, also nearby."""
    tg = _target()
    xy = np.random.default_rng(2).uniform(0, 600, (20000, 2))
    far = ~fs.near_boundary(tg, xy)
    assert far.sum() > 1000 and (~far).sum() > 1000
    for dx in ((0.3, 0.0), (0.0, -0.3), (0.25, 0.25)):  # 0.3 px: far beyond a probe step
        moved = xy[far] + np.array(dx) / tg.scale
        assert (fs.outside_distance(tg, moved) == 0).all()
    # and the test is not vacuous: points just outside the mask pay
    assert (fs.outside_distance(tg, xy[~far]) > 0).any()
