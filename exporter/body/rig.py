"""Bone ends and joint frames of the `game_engine` rig, evaluated on a shaped mesh.

Bone heads and tails are means of vertex sets (the rig file's CUBE / MEAN / VERTEX
strategies), so the skeleton follows the body's shape. Each joint's frame follows Blender's
bone convention, which the rig's `roll` values are defined in: the bone's local Y axis points
from head to tail, X and Z come from the smallest rotation taking +Y onto that direction,
followed by a rotation of `roll` radians about it. Frames are built in Blender's armature
space (+Z up, facing -Y) from the rig's recorded positions and then expressed in our world
(+Y up, facing +Z); a shaped body turns each by the small rotation its bone direction makes.
"""

from __future__ import annotations

import numpy as np

# ours = BLENDER_TO_WORLD @ blender: (x, y, z)_world = (x, z, -y)_blender
BLENDER_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def bone_ends(
    points: np.ndarray, end_vertices: np.ndarray, end_weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Heads and tails (…, J, 3): weighted means of `points` (…, N, 3) over each end's vertices."""
    ends = np.einsum("jkm,...jkmc->...jkc", end_weights, points[..., end_vertices, :])
    return ends[..., 0, :], ends[..., 1, :]


def blender_bone_rotation(direction: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Blender's ``vec_roll_to_mat3``: (J, 3) bone directions and rolls → (J, 3, 3).

    Columns are the bone's X, Y, Z axes; Y is the normalised direction. Near -Y Blender
    approximates ``1 + y`` by a series in ``x² + z²``; we use the exact, stable form
    ``(x² + z²) / (1 - y)`` instead, so frames stay orthonormal to float64 precision.
    """
    d = np.asarray(direction, dtype=np.float64)
    n = d / np.linalg.norm(d, axis=-1, keepdims=True)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    theta_alt = x * x + z * z
    theta = np.where(y < 0.0, theta_alt / np.maximum(1.0 - y, 1.0), 1.0 + y)
    exact_neg_y = (theta_alt <= 2.5e-4**2) & (y < 0.0)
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
    b[exact_neg_y] = np.diag([-1.0, -1.0, 1.0])  # exactly -Y: Blender's half turn about Z
    return axis_angle_matrix(n, np.asarray(roll, dtype=np.float64)) @ b


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (…, 3, 3) by `angle` radians about unit `axis` (…, 3) (Rodrigues)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    k = np.zeros((*axis.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2] = -z, y
    k[..., 1, 0], k[..., 1, 2] = z, -x
    k[..., 2, 0], k[..., 2, 1] = -y, x
    return c * np.eye(3) + s * k + (1.0 - c) * axis[..., :, None] * axis[..., None, :]


def align_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations (…, 3, 3) taking unit vectors `a` onto unit vectors `b` (not opposite)."""
    v = np.cross(a, b)
    c = np.einsum("...i,...i->...", a, b)
    k = np.zeros((*v.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2] = -v[..., 2], v[..., 1]
    k[..., 1, 0], k[..., 1, 2] = v[..., 2], -v[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -v[..., 1], v[..., 0]
    return np.eye(3) + k + (k @ k) / (1.0 + c)[..., None, None]


def reference_rotations(
    default_heads: np.ndarray, default_tails: np.ndarray, roll: np.ndarray
) -> np.ndarray:
    """World bone rotations (J, 3, 3) from the rig's recorded Blender-space heads/tails + roll.

    These are exactly the frames Blender/MPFB built for the default body.
    """
    return BLENDER_TO_WORLD @ blender_bone_rotation(default_tails - default_heads, roll)


def joint_frames(heads: np.ndarray, tails: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """World joint frames (J, 4, 4) at the heads, Y axis along head → tail.

    Each frame is its `reference` rotation (J, 3, 3) turned by the smallest rotation that
    takes the reference Y axis onto the shaped bone's direction. At the default shape this
    is Blender's frame; for other shapes it changes smoothly with the bone direction (Blender's
    own construction twists abruptly for bones near its -Y axis, such as the toes' ``ball_*``).
    """
    d = tails - heads
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    rot = align_rotation(reference[..., :, 1], d) @ reference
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
