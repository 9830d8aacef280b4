"""Shared helpers for the motion tests (no tests here): rigs, data paths, BVH rewriting."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation
from testdata import mocap_files

from exporter.body.skinning import forward_kinematics, posed_locals
from exporter.body.template import load_template
from exporter.character import Skeleton
from exporter.motion.bvh import Bvh

MOCAP_FILES = mocap_files()
LIMBS = [
    (a + s, b + s)
    for s in ("_l", "_r")
    for a, b in (
        ("upperarm", "lowerarm"),
        ("lowerarm", "hand"),
        ("thigh", "calf"),
        ("calf", "foot"),
    )
]


@lru_cache(maxsize=1)
def template_skeleton() -> Skeleton:
    return load_template().shape().skeleton()


@lru_cache(maxsize=1)
def photo_pose_skeleton() -> Skeleton:
    """The template bound in a photo-like pose: an arm raised, an elbow bent, the left leg
    lifted sideways and its knee bent, the right foot planted (as in a yoga or walking photo)."""
    tpl = load_template()
    sk = template_skeleton()
    rot = np.tile(np.eye(3), (len(sk.names), 1, 1))
    poses = {
        "upperarm_l": ("xz", (-40, 50)),
        "lowerarm_l": ("z", (-60,)),
        "upperarm_r": ("x", (25,)),
        "thigh_l": ("xz", (20, 15)),
        "calf_l": ("x", (-35,)),
        "spine_02": ("y", (15,)),
        "head": ("x", (10,)),
    }
    for name, (axes, deg) in poses.items():
        rot[tpl.joint_index(name)] = Rotation.from_euler(axes, deg, degrees=True).as_matrix()
    local = posed_locals(sk.rest_local, rot)
    return Skeleton(sk.names, sk.parents, forward_kinematics(sk.parents, local), local)


def rename(bvh: Bvh, mapping: dict[str, str]) -> Bvh:
    return replace(bvh, names=tuple(mapping.get(n, n) for n in bvh.names))
