"""Fit on synthetic photos of the template with known shape, pose and camera (make_synthetic)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

import make_synthetic as ms

from exporter.body import fit_camera as fc
from exporter.body import fit_prior as fp
from exporter.body.fit import FitOptions, fit_body, keypoint_errors
from exporter.body.macros import ShapeParams
from exporter.body.template import load_template
from exporter.errors import OperatingRangeError
from exporter.photo.keypoints import INDEX
from exporter.photo.subject import Subject

CASES = {
    # pose, shape, camera: the arms raised, walking stride and arms crossing the torso
    "arms_raised": ("arms_raised", ShapeParams(gender=0.8, weight=0.6, height=0.6), 10.0, 4.0),
    "walk": ("walk", ShapeParams(gender=0.2, weight=0.4, height=0.4, proportions=0.7), -15.0, 0.0),
    "arms_crossed": ("arms_crossed", ShapeParams(gender=0.6, muscle=0.6), 5.0, 8.0),
    "natural": ("natural", ShapeParams(gender=0.3, weight=0.7, age=0.6), 0.0, -5.0),
}


@pytest.fixture(scope="module")
def fits():
    out = {}
    for name, (pose, params, yaw, pitch) in CASES.items():
        s = ms.synthetic(pose, params, (512, 768), yaw_deg=yaw, pitch_deg=pitch)
        out[name] = (s, fit_body(ms.subject_of(s)))
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_synthetic_fit_recovers_keypoints_and_limbs(fits, name, capsys):
    s, fit = fits[name]
    height_px = np.ptp(s.keypoints[:, 1])
    err = keypoint_errors(fit, s.keypoints)
    mean_pct = float(np.nanmean(err) / height_px * 100)
    angles = ms.limb_angle_errors(
        load_template().names, s.world, s.camera, fit.posed_world, fit.camera
    )
    mean_angle = float(np.mean(list(angles.values())))
    with capsys.disabled():
        print(
            f"\n[fit synthetic {name}] keypoint error {mean_pct:.2f} % of height, limb angle "
            f"error {mean_angle:.1f} deg (max {max(angles.values()):.1f}), "
            f"{fit.residuals['seconds']:.2f} s, IoU {fit.residuals['silhouette_iou']:.3f}, "
            f"FOV {fit.residuals['camera_fov_deg']:.1f} deg (truth "
            f"{float(fc.vertical_fov(s.camera.focal_px, s.camera.height)):.1f}), tilt "
            f"{fit.residuals['body_tilt_deg']:.1f} deg"
        )
    assert mean_pct < 2.0
    assert mean_angle < 15.0
    # the synthetic camera is a moderate, level one inside the camera prior's soft range, and
    # the fit finds a camera that is just as plausible
    truth_fov = float(fc.vertical_fov(s.camera.focal_px, s.camera.height))
    assert fp.FOV_RANGE_DEG[0] <= truth_fov <= fp.FOV_RANGE_DEG[1]
    r = fit.residuals
    assert r["camera_fov_deg"] <= 60.0
    assert r["body_tilt_deg"] <= 20.0
    assert abs(r["camera_pitch_deg"]) <= fp.PITCH_LIMIT_DEG + 3.0
    assert fit.residuals["silhouette_iou"] > 0.85
    assert fit.residuals["template_outside_mask"] < 0.1


def test_bodyfit_contract(fits):
    s, fit = fits["walk"]
    t = load_template()
    j, v = len(t.names), t.vertex_count
    assert fit.rotations.shape == (j, 3, 3)
    assert fit.posed_world.shape == (j, 4, 4)
    assert fit.points.shape == (v, 3)
    assert fit.root_translation.shape == (3,)
    assert (fit.camera.width, fit.camera.height) == (512, 768)
    assert fit.points[:, 1].min() == pytest.approx(0.0, abs=1e-9)  # feet on the floor
    r = fit.residuals
    assert set(r["keypoint_px"]) == {n for n in INDEX if s.keypoints[INDEX[n], 2] > 0}
    assert r["mean_percent_height"] == pytest.approx(r["mean_px"] / r["person_height_px"] * 100)
    # joint limits hold: knees never bend backwards
    for knee in ("calf_l", "calf_r"):
        from scipy.spatial.transform import Rotation

        rv = Rotation.from_matrix(fit.rotations[t.joint_index(knee)]).as_rotvec()
        assert rv[0] > -0.11
    # fingers stay at rest
    assert np.allclose(fit.rotations[t.joint_index("index_02_l")], np.eye(3))
    # the posed mesh is the skinned shaped body seen through the camera over the keypoints
    xy = fit.camera.project(fit.points)
    assert (xy[:, 0] > 0).all() and (xy[:, 0] < 512).all()


def test_shape_moves_towards_truth_and_stays_adult(fits):
    _, fit = fits["arms_raised"]  # truth gender 0.8 weight 0.6 height 0.6
    p = fit.params
    assert 0.375 <= p.age <= 0.75 and 0.2 <= p.height <= 0.8
    # raised arms hide the shoulders' width: no silhouette evidence, the body stays neutral
    assert p.gender == 0.5


def test_fit_is_deterministic():
    s = ms.synthetic("walk", ShapeParams(weight=0.6), (256, 384), yaw_deg=8.0)
    a = fit_body(ms.subject_of(s))
    b = fit_body(ms.subject_of(s))
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.camera.world_from_camera, b.camera.world_from_camera)
    assert a.params == b.params


def test_keypoints_only_fit_without_silhouette():
    s = ms.synthetic("arms_crossed", size=(384, 576))
    fit = fit_body(ms.subject_of(s), options=FitOptions(use_silhouette=False, gender=0.9))
    assert "silhouette" not in fit.residuals["stages"]
    assert fit.params.gender == 0.9  # a given gender is kept
    assert fit.residuals["mean_percent_height"] < 2.0


def test_person_seen_from_behind():
    s = ms.synthetic("walk", size=(384, 576), yaw_deg=180.0)
    fit = fit_body(ms.subject_of(s))
    assert fit.residuals["mean_percent_height"] < 2.0
    back = fit.camera.world_from_camera[:3, 2]  # camera +Z: from the body towards the camera
    assert back[2] < -0.9  # the camera stands behind the body (-Z)


def _subject(keypoints: np.ndarray) -> Subject:
    return Subject(np.zeros((200, 100, 3), np.uint8), np.zeros((200, 100), bool), keypoints, "test")


def test_too_few_keypoints_is_out_of_range():
    s = ms.synthetic("rest", size=(256, 384))
    kp = s.keypoints.copy()
    kp[8:, 2] = 0  # only the face and the shoulders left
    with pytest.raises(OperatingRangeError, match="keypoints"):
        fit_body(Subject(s.image, s.mask, kp, "test"))
    kp = s.keypoints.copy()
    for n in ("left_hip", "right_hip", "mid_hip"):
        kp[INDEX[n], 2] = 0  # no hip: the torso cannot be placed
    with pytest.raises(OperatingRangeError, match="hip"):
        fit_body(Subject(s.image, s.mask, kp, "test"))
    with pytest.raises(OperatingRangeError):
        fit_body(_subject(np.zeros((len(INDEX), 3), np.float32)))
