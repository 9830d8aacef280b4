"""Forward kinematics, posing and linear blend skinning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exporter.body.parts import PART_INDEX
from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
from exporter.body.template import load_template
from exporter.character import Skin


@pytest.fixture(scope="module")
def body():
    return load_template().shape()


def identity_pose(j: int) -> np.ndarray:
    return np.tile(np.eye(3), (j, 1, 1))


def test_identity_pose_returns_mesh(body):
    local = posed_locals(body.rest_local, identity_pose(len(body.names)))
    world = forward_kinematics(body.parents, local)
    assert np.allclose(world, body.rest_world, atol=1e-12)
    out = skin_points(body.points, body.skin, body.rest_world, world)
    assert np.abs(out - body.points).max() < 1e-12


def test_elbow_moves_hand_not_foot(body):
    rot = identity_pose(len(body.names))
    rot[body.joint_index("lowerarm_l")] = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
    out = skin_points(body.points, body.skin, body.rest_world, world)
    moved = np.linalg.norm(out - body.points, axis=1)
    hand = body.skin.indices[:, 0] == body.joint_index("hand_l")
    foot = body.part_labels == PART_INDEX["leg_l"]
    right_arm = body.part_labels == PART_INDEX["arm_r"]
    assert np.median(moved[hand]) > 0.1
    assert moved[foot].max() < 1e-12 and moved[right_arm].max() < 1e-12
    # the elbow stays where it was; the wrist keeps its distance to it (rigid forearm)
    elbow, wrist = body.joint_index("lowerarm_l"), body.joint_index("hand_l")
    assert np.allclose(world[elbow, :3, 3], body.heads[elbow])
    assert np.linalg.norm(world[wrist, :3, 3] - world[elbow, :3, 3]) == pytest.approx(
        np.linalg.norm(body.heads[wrist] - body.heads[elbow])
    )
    assert np.linalg.norm(world[wrist, :3, 3] - body.heads[wrist]) > 0.2


def test_root_translation_moves_everything(body):
    t = np.array([0.3, -0.1, 2.0])
    local = posed_locals(body.rest_local, identity_pose(len(body.names)), root_translation=t)
    world = forward_kinematics(body.parents, local)
    out = skin_points(body.points, body.skin, body.rest_world, world)
    assert np.allclose(out, body.points + t, atol=1e-9)


def test_rotation_is_in_joint_rest_frame(body):
    """local = rest_local @ R: R turns the child about the joint's own axes."""
    j = body.joint_index("upperarm_r")
    rot = identity_pose(len(body.names))
    rot[j] = Rotation.from_euler("y", 40, degrees=True).as_matrix()  # twist about the bone
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
    child = body.joint_index("lowerarm_r")
    # a twist about the bone's own Y axis (the head→tail direction) keeps the child in place
    bone = body.tails[j] - body.heads[j]
    to_child = body.heads[child] - body.heads[j]
    if np.linalg.norm(np.cross(bone, to_child)) < 1e-3 * np.linalg.norm(bone) ** 2:
        assert np.allclose(world[child, :3, 3], body.heads[child], atol=1e-6)
    assert not np.allclose(world[child, :3, :3], body.rest_world[child, :3, :3])


def test_fk_batched_matches_single(body):
    rng = np.random.default_rng(0)
    poses = Rotation.from_rotvec(rng.normal(scale=0.3, size=(3, len(body.names), 3)))
    locals_ = np.stack([posed_locals(body.rest_local, p.as_matrix()) for p in poses])
    batched = forward_kinematics(body.parents, locals_)
    for i in range(3):
        assert np.allclose(batched[i], forward_kinematics(body.parents, locals_[i]))


def test_lbs_blends_weights():
    """Two joints, one vertex half on each: the vertex moves half way."""
    bind = np.tile(np.eye(4), (2, 1, 1))
    posed = bind.copy()
    posed[1, :3, 3] = [0.0, 2.0, 0.0]
    skin = Skin(indices=np.array([[0, 1]], np.int32), weights=np.array([[0.5, 0.5]], np.float32))
    out = skin_points(np.array([[1.0, 0.0, 0.0]]), skin, bind, posed)
    assert np.allclose(out, [[1.0, 1.0, 0.0]])


def test_no_cross_side_limb_influences(body):
    """Left-limb bones never drive right-limb vertices and vice versa."""
    for part, other in (("arm_r", "_l"), ("leg_r", "_l"), ("arm_l", "_r"), ("leg_l", "_r")):
        rows = body.part_labels == PART_INDEX[part]
        used = body.skin.indices[rows][body.skin.weights[rows] > 0]
        names = {body.names[j] for j in np.unique(used)}
        assert not {n for n in names if n.endswith(other) and not n.startswith("clavicle")}


def test_rig_t_pose_makes_arms_horizontal(body):
    """The rig's own T-pose (Blender Euler angles per bone) through our frames: a T-pose.

    This checks that head/tail/roll frames and the rest-frame rotation convention match
    Blender's, where the pose was authored.
    """
    rot = load_template().pose_rotations("t-pose")
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        for bone in ("upperarm", "lowerarm"):
            axis = world[body.joint_index(f"{bone}_{side}"), :3, 1]
            assert axis[0] * sign > 0.99, (bone, side, axis)
        thigh = world[body.joint_index(f"thigh_{side}"), :3, 1]
        assert thigh[1] < -0.99
    hands = world[[body.joint_index("hand_l"), body.joint_index("hand_r")], :3, 3]
    shoulders = body.heads[[body.joint_index("upperarm_l"), body.joint_index("upperarm_r")]]
    assert np.allclose(hands[:, 1], shoulders[:, 1], atol=0.05)
