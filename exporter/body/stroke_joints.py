"""The bind pose of a figure whose limbs are strokes (a stick figure): joints on its keypoints.

The fit cannot give a stick figure its own proportions: the shape prior keeps an adult's
shoulder width and torso, so on a drawing whose arms leave the spine just below the head
the fitted shoulder joints land out on the torso, beside and below the drawn arm roots
(`tools/BENCHMARKS.md`, "Stick figure joints"). Arms bound there turn about those points
and their roots slide over the torso in motion. So the skeleton's bind pose is moved in the
image plane, each joint keeping its depth from the camera:

- shoulders, elbows, wrists, hips, knees and ankles onto their keypoints;
- the torso chain (pelvis, spine, clavicles, neck, head) by the 2D similarity taking the
  fitted mid-hip -> neck segment onto the keypoints' one;
- every other joint (fingers, toes) rigidly with its parent;
- each bone whose tail moved is turned by the smallest rotation onto its new direction, so
  its axes keep their angles to the bone (Y along it, the rig's convention) and the
  retargeting, which works on bone directions, sees the bones where the drawing has them.

Joints move in the camera's image plane only (their depths are the fit's). The mesh is
untouched; its weights are the stroke skin's (`surface.stroke_skin`).
"""

from __future__ import annotations

import numpy as np

from exporter.body.fit_landmarks import JOINT_KEYPOINTS
from exporter.body.rig import align_rotation
from exporter.character import PhotoCamera
from exporter.photo.keypoints import INDEX

#: The spine's bones, pelvis to neck, each the parent of the next (the last of the head).
SPINE = ("pelvis", "spine_01", "spine_02", "spine_03", "neck_01")
#: The torso chain, moved with the torso segment as one piece.
TORSO_JOINTS = (*SPINE, "head", "clavicle_l", "clavicle_r")
#: Bone -> the joint its tail is, for the bones whose tail may move.
TAILS = {
    **dict(zip(SPINE, (*SPINE[1:], "head"), strict=True)),
    **{f"clavicle_{s}": f"upperarm_{s}" for s in "lr"},
    **{f"upperarm_{s}": f"lowerarm_{s}" for s in "lr"},
    **{f"lowerarm_{s}": f"hand_{s}" for s in "lr"},
    **{f"thigh_{s}": f"calf_{s}" for s in "lr"},
    **{f"calf_{s}": f"foot_{s}" for s in "lr"},
}


def _torso_map(xy: np.ndarray, names: list[str], keypoints: np.ndarray):
    """The 2D similarity (a function of (N, 2) points) taking the projected joints' mid-hip
    -> neck segment onto the keypoints'; None without both keypoints."""
    kp = keypoints
    if kp[INDEX["neck"], 2] <= 0 or kp[INDEX["mid_hip"], 2] <= 0:
        return None

    def mid(a: str, b: str) -> complex:
        p = 0.5 * (xy[names.index(a)] + xy[names.index(b)])
        return complex(p[0], p[1])

    a, b = mid("thigh_l", "thigh_r"), mid("upperarm_l", "upperarm_r")
    a2 = complex(*kp[INDEX["mid_hip"], :2].astype(np.float64))
    b2 = complex(*kp[INDEX["neck"], :2].astype(np.float64))
    k = (b2 - a2) / (b - a)

    def apply(p: np.ndarray) -> np.ndarray:
        z = a2 + (p[:, 0] + 1j * p[:, 1] - a) * k
        return np.stack([z.real, z.imag], axis=1)

    return apply


def joints_on_strokes(
    world: np.ndarray,
    names: tuple[str, ...],
    parents: np.ndarray,
    camera: PhotoCamera,
    keypoints: np.ndarray,
) -> np.ndarray:
    """World joint frames (J, 4, 4) `world` moved onto the drawing's `keypoints` (K, 3), as
    the module docstring says; `parents[j] < j` (the template's order)."""
    world = np.asarray(world, dtype=np.float64)
    names = list(names)
    pos = world[:, :3, 3]
    xy = camera.project(pos)
    target: dict[int, np.ndarray] = {}
    torso = _torso_map(xy, names, keypoints)
    if torso is not None:
        ids = [names.index(n) for n in TORSO_JOINTS]
        target |= dict(zip(ids, torso(xy[ids]), strict=True))
    for kp, joint in JOINT_KEYPOINTS.items():
        if keypoints[INDEX[kp], 2] > 0:
            target[names.index(joint)] = keypoints[INDEX[kp], :2].astype(np.float64)
    out = world.copy()
    ids = sorted(target)
    out[ids, :3, 3] = camera.unproject(np.array([target[j] for j in ids]), camera.depth(pos[ids]))
    for bone, tail in TAILS.items():
        j, t = names.index(bone), names.index(tail)
        if j in target or t in target:
            old, new = pos[t] - pos[j], out[t, :3, 3] - out[j, :3, 3]
            turn = align_rotation(old / np.linalg.norm(old), new / np.linalg.norm(new))
            out[j, :3, :3] = turn @ world[j, :3, :3]
    for j, p in enumerate(parents):
        if p >= 0 and j not in target:  # follows its parent rigidly
            out[j] = out[p] @ np.linalg.inv(world[p]) @ world[j]
    return out
