"""Bone ends and joint frames of the `game_engine` rig, evaluated on a shaped mesh.

Bone heads and tails are means of vertex sets (the rig file's CUBE / MEAN / VERTEX
strategies), so the skeleton follows the body's shape. Each joint's frame follows Blender's
bone convention, which the rig's `roll` values are defined in: the bone's local Y axis points
from head to tail, X and Z come from the smallest rotation taking +Y onto that direction,
followed by a rotation of `roll` radians about it. Frames are built in Blender's armature
space (+Z up, facing -Y) and then expressed in our world (+Y up, facing +Z).
"""

from __future__ import annotations

import numpy as np

# ours = BLENDER_TO_WORLD @ blender: (x, y, z)_world = (x, z, -y)_blender
BLENDER_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def bone_ends(
    points: np.ndarray, end_vertices: np.ndarray, end_weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Heads and tails (J, 3): weighted means of `points` (N, 3) over each end's vertices."""
    ends = np.einsum("jkm,jkmc->jkc", end_weights, points[end_vertices])
    return ends[:, 0], ends[:, 1]


def blender_bone_rotation(direction: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Blender's ``vec_roll_to_mat3``: (J, 3) bone directions and rolls → (J, 3, 3).

    Columns are the bone's X, Y, Z axes; Y is the normalised direction.
    """
    d = np.asarray(direction, dtype=np.float64)
    n = d / np.linalg.norm(d, axis=-1, keepdims=True)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    theta = 1.0 + y
    theta_alt = x * x + z * z
    # Near -Y, Blender swaps to a series expansion of theta; exactly -Y is a 180° turn about Z.
    theta = np.where(theta <= 6.1e-3, 0.5 * theta_alt + 0.125 * theta_alt**2, theta)
    exact_neg_y = (1.0 + y <= 6.1e-3) & (theta_alt <= 2.5e-4**2)
    safe = np.where(exact_neg_y, 1.0, theta)
    b = np.empty((*n.shape[:-1], 3, 3))
    b[..., 0, 0] = 1.0 - x * x / safe
    b[..., 0, 1] = x
    b[..., 0, 2] = -x * z / safe
    b[..., 1, 0] = -x
    b[..., 1, 1] = y
    b[..., 1, 2] = -z
    b[..., 2, 0] = -x * z / safe
    b[..., 2, 1] = z
    b[..., 2, 2] = 1.0 - z * z / safe
    b[exact_neg_y] = np.diag([-1.0, -1.0, 1.0])
    # Roll: rotation about the bone axis n by `roll` (Rodrigues), applied after b.
    r = np.asarray(roll, dtype=np.float64)
    c, s = np.cos(r)[..., None, None], np.sin(r)[..., None, None]
    k = np.zeros((*n.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2] = -z, y
    k[..., 1, 0], k[..., 1, 2] = z, -x
    k[..., 2, 0], k[..., 2, 1] = -y, x
    rot = c * np.eye(3) + s * k + (1.0 - c) * n[..., :, None] * n[..., None, :]
    return rot @ b


def joint_frames(heads: np.ndarray, tails: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """World joint frames (J, 4, 4) at the heads from world heads/tails and Blender rolls."""
    direction_blender = (tails - heads) @ BLENDER_TO_WORLD  # = BLENDER_TO_WORLD.T @ v per row
    rot = BLENDER_TO_WORLD @ blender_bone_rotation(direction_blender, roll)
    out = np.zeros((*heads.shape[:-1], 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = heads
    out[..., 3, 3] = 1.0
    return out


def rigid_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of rigid 4x4 transforms (…, 4, 4) (rotation + translation)."""
    r = np.swapaxes(m[..., :3, :3], -1, -2)
    out = np.zeros_like(m)
    out[..., :3, :3] = r
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", r, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def local_from_world(parents: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Parent-relative transforms (J, 4, 4) of world frames; a root's local is its world."""
    parents = np.asarray(parents)
    local = world.copy()
    child = parents >= 0
    local[child] = rigid_inverse(world[parents[child]]) @ world[child]
    return local
