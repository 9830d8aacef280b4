"""The character's skeleton from a body fit: the fitted joints, bound in the photo's pose."""

from __future__ import annotations

import numpy as np

from exporter.body.fit import BodyFit
from exporter.body.stroke_joints import joints_on_strokes
from exporter.body.template import Template
from exporter.character import Skeleton


def skeleton_from_fit(
    fit: BodyFit, template: Template, strokes: np.ndarray | None = None
) -> Skeleton:
    """The character's skeleton: the fitted joints, bound in the photo's pose.

    `strokes`: the keypoints (K, 3) of a figure whose limbs are strokes (a stick figure); its
    joints are put on them (`stroke_joints`).
    """
    world = np.asarray(fit.posed_world, dtype=np.float64)
    parents = np.asarray(template.parents, dtype=np.int32)
    if strokes is not None:
        world = joints_on_strokes(world, template.names, parents, fit.camera, strokes)
    local = world.copy()
    child = parents >= 0
    local[child] = np.linalg.inv(world[parents[child]]) @ world[child]
    return Skeleton(
        names=tuple(template.names), parents=parents, bind_world=world, rest_local=local
    )
