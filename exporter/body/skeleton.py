"""The character's skeleton from a body fit: the fitted joints, bound in the photo's pose."""

from __future__ import annotations

import numpy as np

from exporter.body.fit import BodyFit
from exporter.body.template import Template
from exporter.character import Skeleton


def skeleton_from_fit(fit: BodyFit, template: Template) -> Skeleton:
    """The character's skeleton: the fitted joints, bound in the photo's pose."""
    world = np.asarray(fit.posed_world, dtype=np.float64)
    parents = np.asarray(template.parents, dtype=np.int32)
    local = world.copy()
    child = parents >= 0
    local[child] = np.linalg.inv(world[parents[child]]) @ world[child]
    return Skeleton(
        names=tuple(template.names), parents=parents, bind_world=world, rest_local=local
    )
