"""Pose editing for the animation (Photo Wake-Up "User interface" (1)) and `pose.json`.

The user drags a joint of the fitted skeleton in the photo; the bone ending there (its
parent joint) turns about the camera's optical axis through the parent, in a plane parallel
to the picture, until the joint lies in the direction of the cursor (the bone keeps its
length, so it points at the cursor rather than reaching it). A side view (`side_camera`) turns
bones towards or away from the photo's camera the same way.

Edits are kept as per-joint rotations D relative to the fitted pose, applied in each joint's
frame (``local = rest_local @ R_fit @ D``, the `posed_locals` convention), so they are also
rotations relative to the character's rest pose (the character is bound in the fitted pose,
`body.skeleton.skeleton_from_fit`).

`pose.json`::

    {"format": "wakeup.pose", "version": 1, "relative_to": "fit",
     "joints": {"upperarm_l": [w, x, y, z], ...},     # every rig joint, identity when unedited
     "fix_joints": ["arm_r", ...], "clips": ["run"], "back": "mirror"}
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics, posed_locals
from exporter.motion.pose import FORMAT, read_pose  # noqa: F401  (the reader is the motion room's)

#: finger joints are not shown or dragged (too small to grab in a photo)
_FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def shown_joints(names: tuple[str, ...]) -> list[int]:
    """Indices of the joints the editor draws: everything but the root and the fingers."""
    return [i for i, n in enumerate(names) if n != "Root" and not n.startswith(_FINGERS)]


def posed_world(fit, parents: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """(J, 4, 4) world joint frames of the fitted pose with per-joint edits `delta` (J, 3, 3)."""
    rot = np.asarray(fit.rotations, dtype=np.float64) @ delta
    return forward_kinematics(parents, posed_locals(fit.body.rest_local, rot, fit.root_translation))


def side_camera(fit):
    """The photo camera swung 90 degrees about the vertical (world +Y) through the pelvis:
    the body seen from its left, so bones can also be turned towards or away from the
    photo's camera. Same image size and focal length as the photo."""
    from exporter.character import PhotoCamera

    cam = fit.camera
    centre = np.asarray(fit.posed_world[1, :3, 3], dtype=np.float64)
    swing = np.eye(4)
    swing[:3, :3] = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    to, back = np.eye(4), np.eye(4)
    to[:3, 3], back[:3, 3] = -centre, centre
    wfc = back @ swing @ to @ np.asarray(cam.world_from_camera, dtype=np.float64)
    return PhotoCamera(cam.width, cam.height, cam.focal_px, cam.principal, wfc)


def drag(
    fit, parents: np.ndarray, delta: np.ndarray, joint: int, target: np.ndarray, camera=None
) -> np.ndarray:
    """New edits after dragging `joint` to pixel `target` of `camera` (default: the photo's):
    its parent bone turns in a plane parallel to that picture (about the camera's optical
    axis through the parent joint). Returns (J, 3, 3)."""
    p = int(parents[joint])
    if p < 0:
        raise ValueError("the root joint has no bone to turn")
    world = posed_world(fit, parents, delta)
    pivot, tip = world[p, :3, 3], world[joint, :3, 3]
    cam = fit.camera if camera is None else camera
    # the camera's optical axis: the bone swings in a plane parallel to the picture, so the
    # joints keep their depth (turning about the ray through the pivot would tilt that plane)
    axis = np.asarray(cam.world_from_camera, dtype=np.float64)[:3, 2]
    axis = axis / np.linalg.norm(axis)
    p_img = cam.project(pivot[None])[0]
    want = np.arctan2(*(np.asarray(target, float) - p_img)[::-1])

    def image_angle(theta: float) -> float:
        moved = Rotation.from_rotvec(axis * theta).apply(tip - pivot) + pivot
        d = cam.project(moved[None])[0] - p_img
        return float(np.arctan2(d[1], d[0]))

    def error(theta: float) -> float:
        return float(np.angle(np.exp(1j * (image_angle(theta) - want))))

    # the picture-plane angle is nearly linear in theta; two secant steps from the best sign
    start = -error(0.0)
    theta = min((start, -start), key=lambda t: abs(error(t)))
    prev, e_prev = 0.0, error(0.0)
    for _ in range(4):
        e = error(theta)
        if abs(e) < 1e-6 or e == e_prev:
            break
        prev, theta, e_prev = theta, theta - e * (theta - prev) / (e - e_prev), e
    spin = Rotation.from_rotvec(axis * theta).as_matrix()
    frame = world[p, :3, :3]
    out = delta.copy()
    out[p] = delta[p] @ (frame.T @ spin @ frame)
    return out


def pose_document(names, delta: np.ndarray, extra: dict | None = None) -> dict:
    """The `pose.json` document of edits `delta` (J, 3, 3)."""
    q = Rotation.from_matrix(delta).as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1  # one sign per rotation: deterministic files
    joints = {n: [round(float(v), 6) for v in qi] for n, qi in zip(names, q, strict=True)}
    return {"format": FORMAT, "version": 1, "relative_to": "fit", "joints": joints, **(extra or {})}
