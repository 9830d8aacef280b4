"""Anatomical limits of the toe and finger joints, applied to retargeted rotations.

Retargeting copies the source's bone directions, so a source rig whose toes or fingers sit
differently from the template's (other rest proportions, a toe base aimed at one toe) can
bend the template's toes and fingers far past what a human joint does, and the skin of the
ball of the foot or the knuckles stretches. Each limited joint's rotation relative to its
bind pose is split into Euler angles in the bone's own frame and each angle is clamped.

Axes of the `game_engine` rig (checked by posing the template and rendering the skin, on
both sides, since the right side's axes are the left's mirrored): every toe, finger and
thumb bone runs along its local +Y; a positive angle about local X is flexion (toes curl
down towards the sole, fingers and thumb towards the palm), a negative one extension; Z is
abduction (spreading), Y the twist along the bone. The bind pose is the zero: toes flat,
fingers relaxed and slightly curled (up to 12.5 degrees per joint, so the extension limits
of PIP and DIP joints leave room to straighten them and a little over).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.character import Skeleton
from exporter.motion.dialects import FINGERS

EULER = "XZY"  # intrinsic: flexion first, then abduction, then twist (no gimbal lock in range)
KNEE_DEG = 5.0  # width of the soft zone inside each bound (at most a quarter of the range)


@dataclass(frozen=True)
class JointLimit:
    """Range of one joint relative to its bind pose, degrees, in the bone's local frame."""

    extension: float  # largest angle about -X (toe up, finger bent back)
    flexion: float  # largest angle about +X (toe curled down, finger towards the palm)
    abduction: float  # largest |angle| about Z
    twist: float  # largest |angle| about Y

    def bounds(self) -> np.ndarray:
        """(3, 2) low and high bounds of the `EULER` angles (degrees)."""
        return np.array(
            [
                [-self.extension, self.flexion],
                [-self.abduction, self.abduction],
                [-self.twist, self.twist],
            ]
        )


# Normal ranges of motion from the American Academy of Orthopaedic Surgeons' "Joint Motion:
# Method of Measuring and Recording" (1965): great toe MTP flexion 45 / extension 70, lesser
# toes flexion 40 / extension 40; finger MCP flexion 90 / hyperextension 45, PIP flexion
# 100, DIP flexion 90 / hyperextension 10; thumb MCP flexion 50, IP flexion 80 /
# hyperextension 20, CMC flexion 15 / extension 20 / abduction 70 (about its own clinical
# axes). Our choices on top: the rig's single toe joint takes the great toe's extension and
# the lesser toes' flexion; DIP flexion 80 (the active figure usually quoted); MCP
# hyperextension 20 (a retargeted hand bends back only by rest-pose mismatch) and finger
# spread 20. Hinges (PIP, DIP, thumb MCP and IP, the toe) have no abduction or twist of
# their own; their 10-15 degrees absorb rest-pose differences between rigs. The rig's thumb
# CMC frame is turned far from the clinical axes (its bind rotation off the hand is 60-120
# degrees), so its box is generous rather than the clinical figures.
TOE = JointLimit(extension=70.0, flexion=40.0, abduction=15.0, twist=10.0)
FINGER_LIMITS: dict[int, JointLimit] = {
    1: JointLimit(extension=20.0, flexion=90.0, abduction=20.0, twist=10.0),  # MCP
    2: JointLimit(extension=20.0, flexion=100.0, abduction=10.0, twist=10.0),  # PIP
    3: JointLimit(extension=20.0, flexion=80.0, abduction=10.0, twist=10.0),  # DIP
}
THUMB_LIMITS: dict[int, JointLimit] = {
    1: JointLimit(extension=20.0, flexion=50.0, abduction=40.0, twist=30.0),  # CMC
    2: JointLimit(extension=10.0, flexion=50.0, abduction=10.0, twist=10.0),  # MCP
    3: JointLimit(extension=20.0, flexion=80.0, abduction=10.0, twist=10.0),  # IP
}


def _limits() -> dict[str, JointLimit]:
    out: dict[str, JointLimit] = {}
    for s in ("l", "r"):
        out[f"ball_{s}"] = TOE
        for f in FINGERS:
            table = THUMB_LIMITS if f == "thumb" else FINGER_LIMITS
            out.update({f"{f}_0{k}_{s}": lim for k, lim in table.items()})
    return out


LIMITS = _limits()


def soft_clamp(x: np.ndarray, lo: float, hi: float, knee: float) -> np.ndarray:
    """`x` unchanged (bit for bit) inside ``[lo + knee, hi - knee]``; beyond, eased
    exponentially towards the bound (value and slope continuous), never past it."""
    x = np.asarray(x, dtype=np.float64)
    a, b = lo + knee, hi - knee
    top = hi - knee * np.exp(-(np.maximum(x, b) - b) / knee)
    bottom = lo + knee * np.exp((np.minimum(x, a) - a) / knee)
    return np.where(x > b, top, np.where(x < a, bottom, x))


def clamp_rotation(delta: np.ndarray, limit: JointLimit) -> tuple[np.ndarray, np.ndarray]:
    """((T, 3, 3) rotations within `limit`, (T,) mask of the frames that changed) for
    rotations `delta` (T, 3, 3) relative to the bind pose, in frame order; unchanged frames
    are the input."""
    bounds = limit.bounds()
    knee = np.minimum(KNEE_DEG, 0.25 * (bounds[:, 1] - bounds[:, 0]))
    # Unwrapped along the frames, so a joint turning on through ±180 degrees stays at the
    # bound it reached instead of jumping to the other one.
    angles = np.unwrap(
        Rotation.from_matrix(delta).as_euler(EULER, degrees=True), axis=0, period=360
    )
    clamped = np.stack([soft_clamp(angles[:, i], *bounds[i], knee[i]) for i in range(3)], axis=-1)
    changed = np.any(clamped != angles, axis=-1)
    out = delta.copy()
    if changed.any():
        out[changed] = Rotation.from_euler(EULER, clamped[changed], degrees=True).as_matrix()
    return out, changed


def limit_rotations(world_rot: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(T, J, 3, 3) world rotations with the `LIMITS` joints' local rotations (relative to
    the bind pose) clamped, parents first; a joint moves only where it or an ancestor was
    clamped, so every other joint and frame is returned bit for bit."""
    out = world_rot.copy()
    rest = skeleton.rest_local[:, :3, :3]
    moved = np.zeros(world_rot.shape[:2], dtype=bool)  # (T, J) world rotation changed
    for j, name in enumerate(skeleton.names):
        p = int(skeleton.parents[j])
        if p < 0:
            continue
        if name not in LIMITS and not moved[:, p].any():
            continue
        local = np.swapaxes(world_rot[:, p], -1, -2) @ world_rot[:, j]
        changed = moved[:, p].copy()
        if name in LIMITS:
            delta, clamped = clamp_rotation(rest[j].T @ local, LIMITS[name])
            local = np.where(clamped[:, None, None], rest[j] @ delta, local)
            changed |= clamped
        out[changed, j] = out[changed, p] @ local[changed]
        moved[:, j] = changed
    return out
