"""Synthetic photos of the template with known shape, pose and camera (fit ground truth).

`synthetic(pose, params, camera)` poses the template, projects its canonical keypoints,
rasterizes the silhouette mask and shades an image through a `PhotoCamera`; `POSES` names the
test poses (rest, natural, arms raised, walking stride, hands resting on the thighs, arms
crossing the torso), `camera_for`
frames a body in an image. `limb_angle_errors` compares fitted limb directions with the truth.

Run as a script to write a contact sheet of every pose to a folder:
``uv run python tools/make_synthetic.py /tmp/synthetic``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from exporter.body.fit_landmarks import template_landmarks
from exporter.body.macros import ShapeParams
from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
from exporter.body.template import Body, load_template
from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize
from exporter.render import shaded

#: Test poses as rotation vectors (radians) in joint rest frames, the `posed_locals`
#: convention. On this rig: upper-arm +Z raises the left arm sideways (-Z the right), +X
#: swings an upper arm forward; thigh -X swings a leg forward; calf and lower-arm +X flex.
POSES: dict[str, dict[str, tuple[float, float, float]]] = {
    "rest": {},
    "natural": {
        "upperarm_l": (0.05, 0.0, -0.3),
        "upperarm_r": (0.05, 0.0, 0.3),
        "lowerarm_l": (-0.4, 0.0, 0.0),
        "lowerarm_r": (-0.4, 0.0, 0.0),
        "thigh_l": (0.0, 0.0, 0.04),
        "thigh_r": (0.0, 0.0, -0.04),
    },
    "arms_raised": {
        "upperarm_l": (0.0, 0.0, 1.9),
        "upperarm_r": (0.0, 0.0, -1.9),
        "lowerarm_l": (0.3, 0.0, 0.0),
        "lowerarm_r": (0.3, 0.0, 0.0),
        "spine_02": (0.0, 0.0, 0.08),
    },
    "walk": {
        "thigh_l": (-0.5, 0.0, 0.0),
        "calf_l": (0.25, 0.0, 0.0),
        "thigh_r": (0.35, 0.0, 0.0),
        "calf_r": (0.7, 0.0, 0.0),
        "foot_r": (-0.3, 0.0, 0.0),
        "upperarm_l": (0.45, 0.0, 0.0),
        "upperarm_r": (-0.45, 0.0, 0.0),
        "lowerarm_l": (0.2, 0.0, 0.0),
        "lowerarm_r": (-0.2, 0.0, 0.0),
        "pelvis": (0.0, 0.12, 0.0),
    },
    "hands_on_thighs": {  # arms hanging against the torso, hands resting on the thighs
        "upperarm_l": (0.0, 0.0, -0.74),
        "upperarm_r": (0.0, 0.0, 0.74),
        "lowerarm_l": (-0.1, 0.0, 0.0),
        "lowerarm_r": (-0.1, 0.0, 0.0),
    },
    "arms_crossed": {
        "upperarm_l": (0.9, 0.3, -0.25),
        "upperarm_r": (0.9, -0.3, 0.25),
        "lowerarm_l": (1.0, 0.0, 0.0),
        "lowerarm_r": (1.0, 0.0, 0.0),
    },
}
LIMB_BONES: tuple[tuple[str, str], ...] = tuple(
    (f"{a}_{s}", f"{b}_{s}")
    for s in ("l", "r")
    for a, b in (
        ("upperarm", "lowerarm"),
        ("lowerarm", "hand"),
        ("thigh", "calf"),
        ("calf", "foot"),
    )
)


@dataclass(frozen=True)
class Synthetic:
    """A rendered template: the inputs of a fit and the truth it should recover."""

    image: np.ndarray  # (H, W, 3) uint8
    mask: np.ndarray  # (H, W) bool
    keypoints: np.ndarray  # (K, 3) float32, confidence 1
    params: ShapeParams
    rotations: np.ndarray  # (J, 3, 3)
    world: np.ndarray  # (J, 4, 4) posed joints
    points: np.ndarray  # (V, 3) posed mesh
    body: Body
    camera: PhotoCamera


def pose_rotations(names: tuple[str, ...], pose: str | dict) -> np.ndarray:
    """(J, 3, 3) rotations of a named pose (or a {joint: rotation vector} dict)."""
    spec = POSES[pose] if isinstance(pose, str) else pose
    rotvecs = np.zeros((len(names), 3))
    for joint, v in spec.items():
        rotvecs[names.index(joint)] = v
    return Rotation.from_rotvec(rotvecs).as_matrix()


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(4, 4) world_from_camera of a camera at `eye` looking at `target`, +Y up (OpenGL)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, eye
    return m


def camera_for(
    points: np.ndarray,
    width: int,
    height: int,
    *,
    focal_per_side: float = 1.1,
    yaw_deg: float = 0.0,
    pitch_deg: float = 0.0,
    fill: float = 0.85,
) -> PhotoCamera:
    """A camera looking at the body `points` from the front (turned by yaw about +Y, raised by
    pitch), at the distance where the body fills `fill` of the image height."""
    f = focal_per_side * max(width, height)
    lo, hi = points.min(0), points.max(0)
    centre = (lo + hi) / 2
    extent = max(hi[1] - lo[1], (hi[0] - lo[0]) * height / width)
    dist = f * extent / (fill * height) + (hi[2] - lo[2]) / 2
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    direction = np.array([np.sin(yaw) * np.cos(pitch), np.sin(pitch), np.cos(yaw) * np.cos(pitch)])
    return PhotoCamera(
        width=width,
        height=height,
        focal_px=f,
        principal=(width / 2.0, height / 2.0),
        world_from_camera=look_at(centre + dist * direction, centre),
    )


def posed(params: ShapeParams, pose: str | dict):
    """(body, rotations, posed joint world, posed points) of the template."""
    t = load_template()
    body = t.shape(params)
    rot = pose_rotations(t.names, pose)
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rot))
    return body, rot, world, skin_points(body.points, body.skin, body.rest_world, world)


def synthetic(
    pose: str | dict = "rest",
    params: ShapeParams | None = None,
    size: tuple[int, int] = (512, 768),
    *,
    camera: PhotoCamera | None = None,
    colors: np.ndarray | None = None,
    **camera_options,
) -> Synthetic:
    """Render the posed, shaped template through `camera` (default: `camera_for`)."""
    params = params or ShapeParams()
    body, rot, world, points = posed(params, pose)
    cam = camera or camera_for(points, size[0], size[1], **camera_options)
    kp3 = template_landmarks().positions(body.points, body.skin, body.rest_world, world)
    kp = np.concatenate([cam.project(kp3), np.ones((len(kp3), 1))], axis=1).astype(np.float32)
    mask = rasterize(points, body.faces, cam).mask
    image = shaded(points, body.faces, camera=cam, colors=colors, background=(235, 235, 235))
    return Synthetic(image, mask, kp, params, rot, world, points, body, cam)


def true_fit(s: Synthetic):
    """The `BodyFit` a perfect fit of the synthetic photo would return (its truth)."""
    from exporter.body.fit import BodyFit

    return BodyFit(
        params=s.params,
        body=s.body,
        rotations=s.rotations,
        root_translation=np.zeros(3),
        posed_world=s.world,
        points=s.points,
        camera=s.camera,
    )


def subject_of(s: Synthetic):
    """The synthetic render as a photo-room `Subject`."""
    from exporter.photo.subject import Subject

    return Subject(s.image, s.mask, s.keypoints, "synthetic")


def limb_angle_errors(
    names: tuple[str, ...],
    truth_world: np.ndarray,
    truth_camera: PhotoCamera,
    fit_world: np.ndarray,
    fit_camera: PhotoCamera,
) -> dict[str, float]:
    """Angle (degrees) between true and fitted limb bone directions, each seen from its camera.

    Comparing in camera space removes the body/camera trade-off of global rotation; the
    remaining error is the limb's own orientation (including its depth direction).
    """
    out = {}
    rt = np.linalg.inv(truth_camera.world_from_camera)[:3, :3]
    rf = np.linalg.inv(fit_camera.world_from_camera)[:3, :3]
    for a, b in LIMB_BONES:
        i, j = names.index(a), names.index(b)
        dt = rt @ (truth_world[j, :3, 3] - truth_world[i, :3, 3])
        df = rf @ (fit_world[j, :3, 3] - fit_world[i, :3, 3])
        c = dt @ df / (np.linalg.norm(dt) * np.linalg.norm(df))
        out[a] = float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return out


def main(argv: list[str]) -> int:
    import cv2

    from exporter.render import grid

    out = Path(argv[0] if argv else "/tmp/synthetic")
    out.mkdir(parents=True, exist_ok=True)
    images = []
    for name in POSES:
        s = synthetic(name, size=(384, 576))
        img = s.image.copy()
        for x, y, _ in s.keypoints:
            cv2.circle(img, (round(float(x)), round(float(y))), 3, (220, 30, 30), -1)
        images.append(img)
    cv2.imwrite(str(out / "poses.png"), grid(images, len(images))[..., ::-1])
    print(out / "poses.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
