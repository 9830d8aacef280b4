"""Blender bone frames (head, tail, roll) and rig helpers."""

from __future__ import annotations

import numpy as np

from exporter.body.rig import (
    align_rotation,
    blender_bone_rotation,
    joint_frames,
    local_from_world,
    rigid_inverse,
)


def test_blender_frames_are_rotations_with_y_along_bone():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200, 3))
    d = np.concatenate([d, [[0, 1, 0], [0, -1, 0], [1e-9, -1, 0], [0.01, -1, 0.02]]])
    roll = rng.uniform(-np.pi, np.pi, size=len(d))
    r = blender_bone_rotation(d, roll)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[:, :, 1], d / np.linalg.norm(d, axis=1, keepdims=True))


def test_blender_reference_cases():
    # a bone pointing up (+Z in Blender) with no roll keeps X; roll turns X about the bone
    up = blender_bone_rotation(np.array([[0.0, 0.0, 1.0]]), np.array([0.0]))[0]
    assert np.allclose(up, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    rolled = blender_bone_rotation(np.array([[0.0, 0.0, 1.0]]), np.array([np.pi / 2]))[0]
    assert np.allclose(rolled[:, 0], [0, 1, 0])  # X turned 90° about +Z
    # exactly -Y: Blender's special case, a half turn about Z
    back = blender_bone_rotation(np.array([[0.0, -2.0, 0.0]]), np.array([0.0]))[0]
    assert np.allclose(back, np.diag([-1.0, -1.0, 1.0]))
    assert np.allclose(blender_bone_rotation(np.array([[0, 3.0, 0]]), np.zeros(1))[0], np.eye(3))


def test_align_rotation_and_frames():
    a = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 1.0], [0.6, 0.8, 0.0]])
    r = align_rotation(a, b)
    assert np.allclose(np.einsum("nij,nj->ni", r, a), b)
    ref = np.tile(np.eye(3), (2, 1, 1))
    heads = np.zeros((2, 3))
    frames = joint_frames(heads, heads + b, ref)
    assert np.allclose(frames[:, :3, 1], b) and np.allclose(frames[:, 3], [0, 0, 0, 1])


def test_local_from_world_and_inverse():
    rng = np.random.default_rng(2)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3, 3)))
    q *= np.sign(np.linalg.det(q))[:, None, None]
    world = np.tile(np.eye(4), (3, 1, 1))
    world[:, :3, :3] = q
    world[:, :3, 3] = rng.normal(size=(3, 3))
    assert np.allclose(rigid_inverse(world) @ world, np.eye(4))
    parents = np.array([-1, 0, 1])
    local = local_from_world(parents, world)
    assert np.allclose(local[0], world[0])
    assert np.allclose(world[1] @ local[2], world[2])
