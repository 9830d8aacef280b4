"""Body parts of the template: a label per vertex from its dominant bone.

The occlusion stage (body-label maps, Photo Wake-Up §5) needs to tell arms and legs from the
torso and head. Hands fold into their arms and feet into their legs; the neck belongs to the
head, the clavicles and pelvis to the torso.
"""

from __future__ import annotations

import numpy as np

PART_NAMES: tuple[str, ...] = ("torso", "head", "arm_l", "arm_r", "leg_l", "leg_r")
PART_INDEX: dict[str, int] = {name: i for i, name in enumerate(PART_NAMES)}

_EXACT = {"Root": "torso", "pelvis": "torso", "neck_01": "head", "head": "head"}
_ARM = ("upperarm", "lowerarm", "hand", "thumb", "index", "middle", "ring", "pinky")
_LEG = ("thigh", "calf", "foot", "ball")


def bone_part(bone: str) -> str:
    """The part a game_engine bone belongs to (e.g. ``lowerarm_l`` → ``arm_l``)."""
    if bone in _EXACT:
        return _EXACT[bone]
    stem, _, side = bone.rpartition("_")
    stem = stem.split("_")[0]
    if side in ("l", "r"):
        if stem in _ARM:
            return f"arm_{side}"
        if stem in _LEG:
            return f"leg_{side}"
    return "torso"  # spine_0x, clavicle_x and anything unknown


def bone_parts(names: tuple[str, ...] | list[str]) -> np.ndarray:
    """(J,) int16 part index of each bone."""
    return np.array([PART_INDEX[bone_part(n)] for n in names], dtype=np.int16)


def vertex_parts(names: tuple[str, ...], dominant_bone: np.ndarray) -> np.ndarray:
    """(V,) int16 part label of each vertex from the index of its heaviest bone."""
    return bone_parts(names)[np.asarray(dominant_bone)]
