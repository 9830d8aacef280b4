"""Forward kinematics and linear blend skinning (vectorised numpy).

Matrices are 4x4 acting on column vectors. A pose is a rotation per joint applied in that
joint's rest frame (``local = rest_local @ R``), optionally with a world offset of the root.
"""

from __future__ import annotations

import numpy as np

from exporter.body.rig import rigid_inverse
from exporter.character import Skin


def forward_kinematics(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World transforms (…, J, 4, 4) from parent-relative ones; parents come first."""
    local = np.asarray(local, dtype=np.float64)
    world = np.empty_like(local)
    for j, p in enumerate(np.asarray(parents).tolist()):
        world[..., j, :, :] = (
            local[..., j, :, :] if p < 0 else world[..., p, :, :] @ local[..., j, :, :]
        )
    return world


def posed_locals(
    rest_local: np.ndarray,
    rotations: np.ndarray,
    root_translation: np.ndarray | None = None,
) -> np.ndarray:
    """Local transforms (J, 4, 4) of a pose: each rest local times its rotation (J, 3, 3).

    `root_translation` (3,), when given, is added to the root's (joint 0's) translation, i.e.
    it moves the whole body in world space.
    """
    rot = np.zeros((*np.shape(rotations)[:-2], 4, 4))
    rot[..., :3, :3] = rotations
    rot[..., 3, 3] = 1.0
    local = np.asarray(rest_local, dtype=np.float64) @ rot
    if root_translation is not None:
        # Joints are ordered parents first, so joint 0 is the root; its parent space is the world.
        local[..., 0, :3, 3] += np.asarray(root_translation, dtype=np.float64)
    return local


def skinning_matrices(bind_world: np.ndarray, posed_world: np.ndarray) -> np.ndarray:
    """(J, 4, 4) matrices taking bind-pose points to the posed pose per joint."""
    return np.asarray(posed_world, dtype=np.float64) @ rigid_inverse(
        np.asarray(bind_world, dtype=np.float64)
    )


def skin_points(
    points: np.ndarray, skin: Skin, bind_world: np.ndarray, posed_world: np.ndarray
) -> np.ndarray:
    """Linear blend skinning: bind-pose `points` (V, 3) → posed points (V, 3), float64.

    Each vertex moves by the weighted sum of its influencing joints' skinning matrices.
    `posed_world` may carry leading batch dimensions (…, J, 4, 4); the result is then (…, V, 3).
    """
    m = skinning_matrices(bind_world, posed_world)[..., :3, :]  # (…, J, 3, 4)
    w = np.asarray(skin.weights, dtype=np.float64)
    # float32 weights sum to 1 only within ~1e-7; blending with the exact float64 partition
    # of unity keeps LBS affine, so the bind pose reproduces the mesh to float64 precision.
    w = w / w.sum(axis=1, keepdims=True)
    blended = np.einsum("vk,...vkij->...vij", w, m[..., skin.indices, :, :])  # (…, V, 3, 4)
    p = np.asarray(points, dtype=np.float64)
    return np.einsum("...vij,vj->...vi", blended[..., :3], p) + blended[..., 3]
