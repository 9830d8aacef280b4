"""Clips evaluated on a character: joint worlds at sampled frames (the poses the skin
relaxation checks) and the skinning deviation metric over every frame."""

from __future__ import annotations

import numpy as np

from exporter.body.skinning import forward_kinematics, skin_points, skinning_matrices
from exporter.character import Character, Skeleton
from exporter.motion.bake import clip_locals


def clip_stretch(character: Character, chunk: int = 8) -> dict[str, float]:
    """Skinning sanity over every frame of every clip: the largest distance (m) of a skinned
    vertex from its bind-pose position relative to its main (highest-weight) bone, carried
    rigidly by that bone. A vertex far from there means an exploding or stretched part."""
    sk = character.skeleton
    pts = np.asarray(character.mesh.points, dtype=np.float64)
    main = character.skin.indices[:, 0]
    out = {}
    for clip in character.clips:
        world = forward_kinematics(sk.parents, clip_locals(clip))
        worst = 0.0
        for t0 in range(0, clip.frame_count, chunk):  # every frame, a few at a time
            w = world[t0 : t0 + chunk]
            skinned = skin_points(pts, character.skin, sk.bind_world, w)
            m = skinning_matrices(sk.bind_world, w)[:, main, :3, :]  # (t, V, 3, 4)
            rigid = np.einsum("tvij,vj->tvi", m[..., :3], pts) + m[..., 3]
            worst = max(worst, float(np.linalg.norm(skinned - rigid, axis=-1).max()))
        out[clip.name] = round(worst, 4)
    return out


#: Frames per clip at which the skin is checked for tearing (`relax_skin`).
RELAX_FRAMES = 24


def clip_poses(skeleton: Skeleton, clips, frames: int = RELAX_FRAMES) -> np.ndarray:
    """(T, J, 4, 4) joint worlds at `frames` evenly spaced frames of every clip."""
    out = [skeleton.bind_world[None]]
    for clip in clips:
        t = np.unique(np.linspace(0, clip.frame_count - 1, frames).round().astype(int))
        out.append(forward_kinematics(skeleton.parents, clip_locals(clip)[t]))
    return np.concatenate(out)
