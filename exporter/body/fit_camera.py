"""The fitted perspective camera: parameters, projection, and its start from the torso.

The body stays in the world convention (upright, facing +Z, root at the origin) and the
camera moves: six numbers (rotation vector and translation of ``camera_from_world``) plus a
focal length in pixels; the principal point is the image centre (square pixels). Camera
space is OpenGL style as in `PhotoCamera`: looking down -Z, +Y up.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.character import PhotoCamera
from exporter.photo.keypoints import INDEX

#: Preferred vertical field of view (degrees) of the focal prior: a portrait lens. People are
#: photographed from a few metres with moderate lenses, and drawings are effectively
#: orthographic, so the fit leans towards long focal lengths unless the keypoints need
#: perspective (see `fit_prior.camera_prior`).
PREFERRED_FOV_DEG = 30.0
TORSO = ("left_shoulder", "right_shoulder", "left_hip", "right_hip", "neck", "mid_hip")


def focal_for_fov(fov_deg, height: int):
    """Focal length (px) whose vertical field of view over an image `height` px tall is
    `fov_deg`."""
    return 0.5 * height / np.tan(np.radians(np.asarray(fov_deg, dtype=np.float64)) / 2.0)


def vertical_fov(focal, height: int):
    """Vertical field of view (degrees) of focal length(s) `focal` (px) over `height` px."""
    return np.degrees(2.0 * np.arctan(0.5 * height / np.asarray(focal, dtype=np.float64)))


def default_focal(width: int, height: int) -> float:
    """The prior focal length (px) of an image of this size (`PREFERRED_FOV_DEG` vertically)."""
    return float(focal_for_fov(PREFERRED_FOV_DEG, height))


def camera_pitch(rot: np.ndarray) -> np.ndarray:
    """(…,) signed angle (radians) of world up out of the image plane for camera_from_world
    rotations (…, 3, 3): 0 for a level camera, positive when the camera looks down (world up
    leans towards it)."""
    return np.arcsin(np.clip(rot[..., 2, 1], -1.0, 1.0))


def out_of_plane(rot: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(…,) angle (radians) of world directions (…, 3) out of the image plane of camera_from_world
    rotations (…, 3, 3) (positive: towards the camera)."""
    d = np.einsum("...ij,...j->...i", rot, direction)
    n = np.maximum(np.linalg.norm(d, axis=-1), 1e-12)
    return np.arcsin(np.clip(d[..., 2] / n, -1.0, 1.0))


def rotation(cam: np.ndarray) -> np.ndarray:
    """(…, 3, 3) camera_from_world rotations of camera parameters `cam` (…, 6)."""
    rv = np.asarray(cam)[..., :3]
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(*rv.shape[:-1], 3, 3)


def project(
    points: np.ndarray,
    cam: np.ndarray,
    focal,
    principal: tuple[float, float],
    rot: np.ndarray | None = None,
) -> np.ndarray:
    """World points (…, N, 3) → pixels (…, N, 2) through camera parameters `cam` (…, 6) and
    focal lengths (scalar or (…,)); `rot` is `rotation(cam)` when the caller has it."""
    rot = rotation(cam) if rot is None else rot
    p = points @ np.swapaxes(rot, -1, -2) + cam[..., None, 3:6]
    z = np.maximum(-p[..., 2], 1e-6)
    f = np.asarray(focal, dtype=np.float64)[..., None]
    return np.stack([principal[0] + f * p[..., 0] / z, principal[1] - f * p[..., 1] / z], -1)


def photo_camera(
    cam: np.ndarray, focal: float, width: int, height: int, offset: np.ndarray | None = None
) -> PhotoCamera:
    """The `PhotoCamera` of parameters `cam`; `offset` (3,) moves the world (the body) by it."""
    world_from_camera = np.eye(4)
    r = rotation(cam)
    world_from_camera[:3, :3] = r.T
    world_from_camera[:3, 3] = -r.T @ cam[3:6]
    if offset is not None:
        world_from_camera[:3, 3] += offset
    return PhotoCamera(
        width=int(width),
        height=int(height),
        focal_px=float(focal),
        principal=(width / 2.0, height / 2.0),
        world_from_camera=world_from_camera,
    )


def initial_camera(
    keypoints: np.ndarray, rest: np.ndarray, focal: float, principal: tuple[float, float]
) -> np.ndarray:
    """Camera parameters (6,) placing the rest torso over the torso keypoints.

    `keypoints` (K, 3) image points with confidences, `rest` (K, 3) the template's rest
    positions of the same keypoints. The camera looks at the body's front (no rotation but
    the in-image roll of the torso); its distance makes the torso's longest span match.
    """
    idx = [INDEX[n] for n in TORSO if keypoints[INDEX[n], 2] > 0]
    p2, p3 = keypoints[idx, :2].astype(np.float64), rest[idx]
    c2, c3 = p2.mean(0), p3.mean(0)
    d2 = np.linalg.norm(p2[:, None] - p2[None], axis=-1)
    d3 = np.linalg.norm(p3[:, None] - p3[None], axis=-1)
    a, b = np.unravel_index(np.argmax(d2), d2.shape)
    depth = focal * d3[a, b] / max(d2[a, b], 1e-6)
    roll = 0.0
    up_image = np.array([0.0, -1.0])
    up = [INDEX[n] for n in ("neck", "mid_hip")]
    if (keypoints[up, 2] > 0).all():
        v = keypoints[up[0], :2] - keypoints[up[1], :2]  # image up of the body (y down)
        roll = float(np.arctan2(-v[0], -v[1]))  # angle of the body's up from the image's up
        up_image = v / max(float(np.linalg.norm(v)), 1e-9)
    r = Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()
    if facing_away(keypoints, up_image):  # the back is seen: look at the body from behind
        r = r @ Rotation.from_rotvec([0.0, np.pi, 0.0]).as_matrix()
    centre = np.array(
        [(c2[0] - principal[0]) * depth / focal, -(c2[1] - principal[1]) * depth / focal, -depth]
    )
    return np.concatenate([Rotation.from_matrix(r).as_rotvec(), centre - r @ c3])


def facing_away(keypoints: np.ndarray, up_image: np.ndarray) -> bool:
    """Whether the person's left shoulder / hip appear on the image's left of the right ones
    (seen from behind, or mirrored annotations): the sign of (left - right) across the body's
    image-up direction `up_image` (2,)."""
    across = np.array([-up_image[1], up_image[0]])  # image right of a body standing up
    votes = []
    for a, b in (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip")):
        ka, kb = keypoints[INDEX[a]], keypoints[INDEX[b]]
        if ka[2] > 0 and kb[2] > 0:
            votes.append(float((ka[:2] - kb[:2]) @ across))
    return bool(votes) and sum(votes) < 0
