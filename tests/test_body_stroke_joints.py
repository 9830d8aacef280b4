"""A stick figure's skeleton on its strokes (`body.stroke_joints`) and its skin on its drawn
bones (`surface.stroke_skin`), on tests/data/synthetic/stick_figure.

- Fitted, the template's shoulder joints sit out on the torso, beside and below the drawn arm
  roots; on the strokes every limb joint is on its keypoint, at the depth the fit gave it,
  and the skeleton stays one rigid skeleton whose bones turn with their tails.
- Mocap retargeted onto it still follows the source's bone directions.
- The stroke skin weights each tube to the drawn bone it lies along and keeps the head's.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_retarget import limb_errors
from testdata import MOCAP, SYNTHETIC

from exporter.body.fit import fit_body
from exporter.body.fit_landmarks import JOINT_KEYPOINTS
from exporter.body.skeleton import skeleton_from_fit
from exporter.body.stroke_joints import TAILS
from exporter.body.template import load_template
from exporter.character import Skin
from exporter.photo.analyze import analyze
from exporter.photo.keypoints import INDEX
from exporter.surface.stroke_skin import stroke_skin

STICK = SYNTHETIC / "stick_figure"


@pytest.fixture(scope="module")
def stick():
    subject = analyze(STICK / "image.png", STICK / "keypoints.json").subject
    template = load_template()
    fit = fit_body(subject, template)
    fitted = skeleton_from_fit(fit, template)
    return subject, fit, fitted, skeleton_from_fit(fit, template, subject.keypoints)


def _offsets(skeleton, camera, keypoints) -> dict[str, float]:
    """Image distance (px) of each limb joint of the bind pose from its keypoint."""
    names = list(skeleton.names)
    xy = camera.project(skeleton.bind_world[:, :3, 3])
    return {
        j: float(np.hypot(*(xy[names.index(j)] - keypoints[INDEX[k], :2])))
        for k, j in JOINT_KEYPOINTS.items()
    }


def test_the_joints_lie_where_the_drawn_limbs_are(stick):
    subject, fit, fitted, drawn = stick
    before = _offsets(fitted, fit.camera, subject.keypoints)
    after = _offsets(drawn, fit.camera, subject.keypoints)
    # fitted: the shoulders 52.8 / 53.9 px from the drawn ones (tools/BENCHMARKS.md)
    assert min(before["upperarm_l"], before["upperarm_r"]) > 30.0, before
    assert max(after.values()) < 0.01, after
    np.testing.assert_allclose(
        fit.camera.depth(drawn.bind_world[:, :3, 3]),
        fit.camera.depth(fitted.bind_world[:, :3, 3]),
        atol=1e-9,  # moved in the camera's image plane only
    )


def test_the_skeleton_on_the_strokes_is_one_rigid_skeleton(stick):
    _, _, fitted, drawn = stick
    rot = drawn.bind_world[:, :3, :3]
    np.testing.assert_allclose(
        rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9
    )
    local = drawn.rest_local
    child = drawn.parents >= 0
    np.testing.assert_allclose(
        drawn.bind_world[child], drawn.bind_world[drawn.parents[child]] @ local[child], atol=1e-9
    )
    # each moved bone turns with its tail: its Y axis makes the same angle with the bone
    names = list(drawn.names)
    for bone, tail in TAILS.items():
        j, t = names.index(bone), names.index(tail)
        cosines = []
        for sk in (fitted, drawn):
            d = sk.bind_world[t, :3, 3] - sk.bind_world[j, :3, 3]
            cosines.append(sk.bind_world[j, :3, 1] @ d / np.linalg.norm(d))
        assert abs(cosines[0] - cosines[1]) < 1e-9, bone


def test_mocap_on_the_stroke_skeleton_follows_the_source(stick):
    errors, _ = limb_errors(MOCAP / "cmu_12_01_walk.bvh", stick[3])
    assert max(errors.values()) < 10.0, errors


def test_the_stroke_skin_weights_each_tube_to_its_drawn_bone(stick):
    subject, fit, _, drawn = stick
    names = list(drawn.names)
    cam = fit.camera
    world = drawn.bind_world[:, :3, 3]
    bones = ("upperarm_l", "lowerarm_r", "thigh_l", "calf_r", "spine_02")
    mids = np.array([(world[names.index(b)] + world[names.index(TAILS[b])]) / 2 for b in bones])
    nose = subject.keypoint("nose")[:2].astype(np.float64)
    top = subject.keypoint("head_top")[:2].astype(np.float64)
    face = cam.unproject(np.array([nose, (nose + top) / 2, top]), cam.depth(world[[0, 0, 0]]))
    points = np.vstack([mids, face])
    # warped-template weights: the limbs on the wrong bones, the head on the head
    wrong = names.index("hand_l")
    indices = np.zeros((len(points), 4), np.int32)
    indices[:, 0] = wrong
    indices[len(bones) :, 0] = names.index("head")
    weights = np.zeros((len(points), 4), np.float32)
    weights[:, 0] = 1.0
    skin = stroke_skin(points, Skin(indices, weights), drawn, cam, nose)
    assert [names[i] for i in skin.indices[: len(bones), 0]] == list(bones)
    assert (skin.indices[len(bones) :, 0] == names.index("head")).all()
    np.testing.assert_allclose(skin.weights.sum(1), 1.0, atol=1e-6)
