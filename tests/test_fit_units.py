"""Unit checks of the fit's pieces: landmarks, camera, pose layout, capsules, silhouette terms."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.body import fit_camera as fc
from exporter.body import fit_prior as fp
from exporter.body import fit_silhouette as fs
from exporter.body.fit_landmarks import template_landmarks
from exporter.body.skinning import forward_kinematics, posed_locals
from exporter.body.template import load_template
from exporter.photo.keypoints import INDEX


@pytest.fixture(scope="module")
def body():
    return load_template().shape()


def _rest_keypoints(body):
    return template_landmarks().positions(body.points, body.skin, body.rest_world, body.rest_world)


def test_landmarks_sit_where_anatomy_says(body):
    p = _rest_keypoints(body)

    def at(n):
        return p[INDEX[n]]

    assert abs(at("nose")[0]) < 1e-3 and at("nose")[2] > at("left_eye")[2] > 0.08
    assert at("head_top")[1] == pytest.approx(body.points[:, 1].max())
    for side, sign in (("left", 1), ("right", -1)):
        assert sign * at(f"{side}_eye")[0] > 0.02  # the person's left is +X
        assert sign * at(f"{side}_ear")[0] > sign * at(f"{side}_eye")[0]
        assert at(f"{side}_eye")[1] > at("nose")[1]  # eyes above the nose tip
        assert at(f"{side}_heel")[2] < at(f"{side}_ankle")[2] < at(f"{side}_toe")[2]
        assert at(f"{side}_heel")[1] < 0.05 and at(f"{side}_toe")[1] < 0.05
    assert np.allclose(at("neck"), (at("left_shoulder") + at("right_shoulder")) / 2)
    assert np.allclose(at("left_knee"), body.heads[body.joint_index("calf_l")])


def test_camera_parameters_match_photo_camera(body):
    kp3 = _rest_keypoints(body)
    cam = np.array([0.05, -0.2, 0.1, 0.1, -0.9, -3.2])
    pc = fc.photo_camera(cam, 900.0, 600, 800)
    assert np.allclose(fc.project(kp3, cam, 900.0, pc.principal), pc.project(kp3))
    # an offset of the world moves the camera with it: the picture does not change
    shift = np.array([0.0, 0.3, 0.0])
    moved = fc.photo_camera(cam, 900.0, 600, 800, offset=shift)
    assert np.allclose(moved.project(kp3 + shift), pc.project(kp3))


def test_initial_camera_frames_the_torso(body):
    kp3 = _rest_keypoints(body)
    truth = fc.photo_camera(np.array([0.0, 0.0, 0.15, 0.0, -1.0, -3.0]), 800.0, 600, 800)
    kp = np.concatenate([truth.project(kp3), np.ones((len(kp3), 1))], 1).astype(np.float32)
    cam = fc.initial_camera(kp, kp3, 800.0, truth.principal)
    xy = fc.project(kp3, cam, 800.0, truth.principal)
    torso = [INDEX[n] for n in fc.TORSO]
    assert np.abs(xy[torso] - kp[torso, :2]).max() < 0.05 * np.ptp(kp[:, 1])


def test_pose_layout_rotations_and_bounds(body):
    t = load_template()
    layout = fp.pose_layout(t.names)
    assert (layout.low < layout.high).all() and layout.size == len(layout.sigma)
    assert np.allclose(layout.rotations(np.zeros(layout.size)), np.eye(3))
    pose = np.zeros((2, layout.size))
    spine = [g.joints for g in fp.POSE_GROUPS].index(("spine_01", "spine_02", "spine_03"))
    a, _ = layout.slots[spine]
    pose[1, a] = 0.6
    rot = layout.rotations(pose)  # batched
    assert rot.shape == (2, len(t.names), 3, 3)
    angle = np.arccos((np.trace(rot[1, t.joint_index("spine_02")]) - 1) / 2)
    assert angle == pytest.approx(0.2)  # shared evenly by the three spine joints
    for hand in ("hand_l", "index_01_l", "thumb_02_r"):
        assert np.allclose(rot[1, t.joint_index(hand)], np.eye(3))


def test_capsules_free_at_rest_and_hit_when_arms_cross(body):
    caps = fp.capsules(body)
    assert (fp.penetration(caps, body.rest_world) == 0).all()
    t = load_template()
    rot = np.tile(np.eye(3), (len(t.names), 1, 1))
    from scipy.spatial.transform import Rotation

    # swing the left arm through the chest (adduction far past the midline, no forward lift)
    rot[t.joint_index("upperarm_l")] = Rotation.from_rotvec([0.0, 0.0, -1.6]).as_matrix()
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
    depth = fp.penetration(caps, world, per_pair=True)
    pairs = dict(zip(fp.PAIRS, depth, strict=True))
    assert pairs[("upperarm_l", "torso")] > 0.01 or pairs[("lowerarm_l", "torso")] > 0.01


def test_silhouette_terms():
    mask = np.zeros((200, 100), bool)
    mask[50:150, 30:70] = True
    target = fs.silhouette_target(mask, 100.0)
    inside = np.array([[50.0, 100.0]])
    outside = np.array([[90.0, 100.0]])  # 20 px right of the mask
    assert fs.outside_distance(target, inside)[0] == pytest.approx(0.0, abs=1e-6)
    assert fs.outside_distance(target, outside)[0] == pytest.approx(20.0, abs=1.5)
    square = np.array([[x, y] for x in (30.0, 70.0) for y in np.linspace(50, 150, 30)])
    d = fs.contour_distance(target, square)[0]
    m = fs.nearest(target, square)
    assert np.allclose(fs.matched_distance(target, square, m), d)
    assert fs.silhouette_target(np.zeros((10, 10), bool), 1.0) is None


def test_camera_prior_terms():
    assert fc.vertical_fov(fc.focal_for_fov(40.0, 600), 600) == pytest.approx(40.0)
    assert fc.vertical_fov(fc.default_focal(400, 600), 600) == pytest.approx(fc.PREFERRED_FOV_DEG)
    # a camera turned to look down by 30°: world up leans towards it by 30°
    from scipy.spatial.transform import Rotation

    down = Rotation.from_rotvec([np.radians(30.0), 0.0, 0.0]).as_matrix()
    assert np.degrees(fc.camera_pitch(down)) == pytest.approx(30.0)
    level = fp.camera_prior(np.zeros(1), np.zeros(1), np.array([30.0]))
    assert np.allclose(level, 0.0)  # the preferred lens, level: free
    wide = fp.camera_prior(np.array([-0.9]), np.zeros(1), np.array([70.0]))
    steep = fp.camera_prior(np.zeros(1), np.radians([30.0]), np.array([30.0]))
    assert wide[0, 1] > 5.0 and steep[0, 3] > 10.0  # past the soft limits: hinges bite


def test_posture_priors_catch_tilt_and_folded_legs(body):
    t = load_template()
    legs = fp.leg_segments(t.names)
    joints = np.array([t.joint_index(n) for n in fp.UPRIGHT_JOINTS])
    rest = body.rest_world
    eye = np.eye(3)
    assert np.allclose(fp.upright_prior(rest, rest, joints)[:1], 0.0)
    assert np.allclose(fp.tilt_prior(eye, rest, rest, joints), 0.0)
    assert np.allclose(fp.stance_prior(eye, rest, legs), 0.0)
    from scipy.spatial.transform import Rotation

    def posed(spec):
        rot = np.tile(np.eye(3), (len(t.names), 1, 1))
        for name, v in spec.items():
            rot[t.joint_index(name)] = Rotation.from_rotvec(v).as_matrix()
        return forward_kinematics(body.parents, posed_locals(body.rest_local, rot))

    bowed = posed({"pelvis": (0.6, 0.0, 0.0)})  # 34° forward: out of the image plane
    assert fp.upright_prior(bowed, rest, joints)[0] > 5.0
    assert fp.tilt_prior(eye, bowed, rest, joints).max() > 5.0
    crouch = posed(
        {f"thigh_{s}": (-1.0, 0, 0) for s in "lr"} | {f"calf_{s}": (2.0, 0, 0) for s in "lr"}
    )
    assert fp.stance_prior(eye, crouch, legs).max() > 5.0  # knees folded towards the camera
    stride = posed({"thigh_l": (-0.5, 0, 0), "calf_l": (0.25, 0, 0), "thigh_r": (0.35, 0, 0)})
    assert fp.stance_prior(eye, stride, legs).max() == 0.0  # a walking stride is free


def test_inconsistent_neck_is_dropped():
    from exporter.body.fit import _drop_inconsistent

    kp = np.zeros((len(INDEX), 3), np.float32)
    for name, xy in {"left_shoulder": (60, 100), "right_shoulder": (40, 100), "neck": (50, 101),
                     "left_hip": (58, 200), "right_hip": (42, 200), "left_ankle": (58, 300),
                     "right_ankle": (42, 300), "mid_hip": (50, 200)}.items():  # fmt: skip
        kp[INDEX[name]] = (*xy, 1.0)
    same, dropped = _drop_inconsistent(kp)
    assert dropped == () and np.array_equal(same, kp)
    kp[INDEX["neck"], 1] = 60.0  # a drawing's "neck" at the base of the head
    out, dropped = _drop_inconsistent(kp)
    assert dropped == ("neck",) and out[INDEX["neck"], 2] == 0 and kp[INDEX["neck"], 2] == 1
