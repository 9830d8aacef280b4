"""Small characters for tests: a synthetic skinned figure, and the real template when present.

`synthetic_character()` builds, in a few milliseconds and without any other room, a complete
`Character` that exercises every field exporters write: a closed, UV-mapped cylinder "body"
split at its UV seam, a 6-joint single-root hierarchy whose rest frames include rotations
(so exporters cannot get away with translation-only joints), top-4 skin weights that blend
between neighbouring joints, two computed clips, a colour texture, a normal map, a photo
camera and a background plate. Other test modules may use it.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics, skin_points
from exporter.character import (
    Character,
    Clip,
    Material,
    Mesh,
    PhotoCamera,
    Provenance,
    Skeleton,
    Skin,
)

# name, parent, rest translation (in the parent frame), rest rotation (rotvec, parent frame)
_JOINTS: tuple[tuple[str, int, tuple[float, float, float], tuple[float, float, float]], ...] = (
    ("Root", -1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ("pelvis", 0, (0.0, 0.3, 0.0), (0.0, 0.0, 0.0)),
    ("spine_01", 1, (0.0, 0.35, 0.0), (0.0, 0.5 * np.pi, 0.0)),
    ("spine_02", 2, (0.0, 0.35, 0.0), (0.0, -0.5 * np.pi, 0.0)),
    ("neck_01", 3, (0.0, 0.3, 0.0), (0.0, 0.0, 0.1)),
    ("head", 4, (0.0, 0.2, 0.0), (0.0, 0.0, -0.1)),
)
HEIGHT = 1.6
RADIUS = 0.15


def _matrix(rotvec: tuple[float, float, float], t: tuple[float, float, float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    m[:3, 3] = t
    return m


def posed_world(character: Character, clip: Clip, frame: int) -> np.ndarray:
    """World joint transforms (J, 4, 4) of `clip` at `frame`."""
    local = np.repeat(np.eye(4)[None], len(character.skeleton.names), axis=0)
    local[:, :3, :3] = Rotation.from_quat(
        clip.rotations[frame].astype(np.float64), scalar_first=True
    ).as_matrix()
    local[:, :3, 3] = clip.translations[frame]
    if clip.scales is not None:
        local[:, :3, :3] *= clip.scales[frame][:, None, :]
    return forward_kinematics(character.skeleton.parents, local)


def posed_points(character: Character, clip: Clip, frame: int) -> np.ndarray:
    """Linear-blend-skinned mesh points (V, 3) float64 of `clip` at `frame`."""
    sk = character.skeleton
    return skin_points(
        character.mesh.points, character.skin, sk.bind_world, posed_world(character, clip, frame)
    )


def _skeleton() -> Skeleton:
    names = tuple(j[0] for j in _JOINTS)
    parents = np.array([j[1] for j in _JOINTS], dtype=np.int32)
    rest_local = np.stack([_matrix(j[3], j[2]) for j in _JOINTS])
    return Skeleton(names, parents, forward_kinematics(parents, rest_local), rest_local)


def _cylinder(rings: int = 17, segments: int = 16) -> Mesh:
    """A closed cylinder from y=0 to HEIGHT, faces outward (CCW), UV seam split, caps flat."""
    ys = np.linspace(0.0, HEIGHT, rings)
    angles = np.linspace(0.0, 2.0 * np.pi, segments + 1)  # last column duplicates the first
    a, y = np.meshgrid(angles, ys)  # (rings, segments + 1)
    side = np.stack([RADIUS * np.sin(a), y, RADIUS * np.cos(a)], axis=-1).reshape(-1, 3)
    side_n = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=-1).reshape(-1, 3)
    side_uv = np.stack([a / (2 * np.pi) * 0.75, y / HEIGHT], axis=-1).reshape(-1, 2)
    cols = segments + 1
    r, c = np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij")
    v00 = (r * cols + c).ravel()
    v01, v10, v11 = v00 + 1, v00 + cols, v00 + cols + 1
    faces = [np.stack([v00, v01, v11], 1), np.stack([v00, v11, v10], 1)]
    points, normals, uvs = [side], [side_n], [side_uv]
    base = len(side)
    for y_cap, sign in ((0.0, -1.0), (HEIGHT, 1.0)):
        ring_a = angles[:-1]
        ring = np.stack(
            [RADIUS * np.sin(ring_a), np.full(segments, y_cap), RADIUS * np.cos(ring_a)], 1
        )
        cap = np.vstack([[0.0, y_cap, 0.0], ring])
        points.append(cap)
        normals.append(np.tile([0.0, sign, 0.0], (segments + 1, 1)))
        centre_uv = np.array([0.875, 0.25 if sign < 0 else 0.75])
        cap_uv = centre_uv + 0.1 * np.vstack([[0.0, 0.0], ring[:, [0, 2]] / RADIUS])
        uvs.append(cap_uv)
        k = np.arange(segments)
        rim0, rim1 = base + 1 + k, base + 1 + (k + 1) % segments
        centre = np.full(segments, base)
        # seen from outside (+y for the top, -y for the bottom) the triangle must be CCW
        tri = np.stack([centre, rim0, rim1], 1) if sign > 0 else np.stack([centre, rim1, rim0], 1)
        faces.append(tri)
        base += segments + 1
    return Mesh(
        points=np.vstack(points).astype(np.float32),
        faces=np.vstack(faces).astype(np.int32),
        normals=np.vstack(normals).astype(np.float32),
        uvs=np.vstack(uvs).astype(np.float32),
    )


def _skin(points: np.ndarray, skeleton: Skeleton, k: int = 4) -> Skin:
    """Weights falling off with height distance to each joint (Root excluded), top-k, sum 1."""
    joint_y = skeleton.bind_world[1:, 1, 3]
    d = np.abs(points[:, 1:2].astype(np.float64) - joint_y[None, :])
    w = np.exp(-((d / 0.18) ** 2))
    order = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, order, axis=1)
    top[:, 2:] *= top[:, 2:] > 1e-3  # keep the tails small and sparse
    top /= top.sum(axis=1, keepdims=True)
    idx = (order + 1).astype(np.int32)
    idx[top == 0] = 0
    return Skin(indices=idx, weights=top.astype(np.float32))


def _clip(skeleton: Skeleton, name: str, frames: int, fps: float, amplitude: float) -> Clip:
    """Sway the spine and nod the head in each joint's rest frame; bob the pelvis."""
    t = np.arange(frames) / fps
    phase = 2 * np.pi * t / (frames / fps)
    local = np.repeat(skeleton.rest_local[None], frames, axis=0).copy()
    bend = {2: (0.0, 0.0, 1.0), 3: (1.0, 0.0, 0.0), 4: (0.0, 0.0, 1.0), 5: (1.0, 0.0, 0.0)}
    for j, axis in bend.items():
        angle = amplitude * np.sin(phase + 0.4 * j)
        rot = Rotation.from_rotvec(np.outer(angle, axis)).as_matrix()
        local[:, j, :3, :3] = skeleton.rest_local[j, :3, :3] @ rot
    local[:, 1, 1, 3] += 0.03 * np.sin(2 * phase)
    local[:, 1, 0, 3] += 0.05 * np.sin(phase)
    quats = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat(scalar_first=True)
    return Clip(
        name=name,
        fps=fps,
        rotations=quats.reshape(frames, -1, 4).astype(np.float32),
        translations=local[..., :3, 3].astype(np.float32),
        loop=True,
    )


def _texture(size: int = 64) -> np.ndarray:
    """A checker with colour ramps (RGB, row 0 = top), easy to spot in renders."""
    yy, xx = np.mgrid[0:size, 0:size]
    check = ((xx // 8 + yy // 8) % 2).astype(np.float64)
    img = np.stack([40 + 180 * xx / size, 60 + 120 * check, 220 - 180 * yy / size], axis=-1)  # RGB
    return np.clip(img, 0, 255).astype(np.uint8)


def _normal_map(size: int = 32) -> np.ndarray:
    """Horizontal grooves as a tangent-space normal map (OpenGL +Y)."""
    yy = np.mgrid[0:size, 0:size][0]
    ny = 0.3 * np.sin(2 * np.pi * yy / 8.0)
    n = np.stack([np.zeros_like(ny), ny, np.ones_like(ny)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.round((n * 0.5 + 0.5) * 255).astype(np.uint8)


def _camera(distance: float = 3.0) -> PhotoCamera:
    """A 480x640 photo taken from `distance` in front of the figure at chest height."""
    m = np.eye(4)
    m[:3, 3] = (0.0, 0.9, distance)
    return PhotoCamera(
        width=480, height=640, focal_px=700.0, principal=(236.0, 330.0), world_from_camera=m
    )


def _background(camera: PhotoCamera) -> np.ndarray:
    yy, xx = np.mgrid[0 : camera.height, 0 : camera.width]
    img = np.stack([120 + 60 * yy / camera.height, 150 + 0 * xx, 90 + 80 * xx / camera.width], -1)
    return img.astype(np.uint8)


@lru_cache(maxsize=1)
def synthetic_character() -> Character:
    """The synthetic test figure (cached: treat it as read-only)."""
    skeleton = _skeleton()
    mesh = _cylinder()
    camera = _camera()
    return Character(
        name="synthetic",
        mesh=mesh,
        skin=_skin(mesh.points, skeleton),
        skeleton=skeleton,
        material=Material(
            name="Skin", base_color_texture=_texture(), normal_texture=_normal_map(), roughness=0.7
        ),
        clips=(
            _clip(skeleton, "sway", frames=24, fps=24.0, amplitude=0.35),
            _clip(skeleton, "nod", frames=16, fps=30.0, amplitude=0.6),
        ),
        camera=camera,
        background=_background(camera),
        provenance=Provenance(tool_version="test", input_sha256=None),
    )


def template_character() -> Character:
    """The real template body (53 joints) with planar front UVs, the synthetic textures, a
    photo camera in front and two clips: the motion room's built-in walk when it exists, and
    a computed arm/leg swing."""
    from exporter.body.skinning import posed_locals
    from exporter.body.template import load_template

    template = load_template()
    body = template.shape()
    skeleton = body.skeleton()
    mesh = body.mesh()
    lo, hi = mesh.points.min(0), mesh.points.max(0)
    uvs = ((mesh.points[:, :2] - lo[:2]) / (hi[:2] - lo[:2])).astype(np.float32)
    frames, fps = 30, 30.0
    phase = 2 * np.pi * np.arange(frames) / frames
    swing = {
        "upperarm_l": 0.8,
        "upperarm_r": -0.8,
        "thigh_l": 0.5,
        "thigh_r": -0.5,
        "spine_02": 0.15,
    }
    rot = np.tile(np.eye(3), (frames, len(skeleton.names), 1, 1))
    for name, amp in swing.items():
        j = skeleton.names.index(name)
        rot[:, j] = Rotation.from_rotvec(np.outer(amp * np.sin(phase), [1.0, 0.0, 0.0])).as_matrix()
    local = np.stack([posed_locals(skeleton.rest_local, r) for r in rot])
    quats = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat(scalar_first=True)
    clips = [
        Clip(
            name="swing",
            fps=fps,
            rotations=quats.reshape(frames, -1, 4).astype(np.float32),
            translations=local[..., :3, 3].astype(np.float32),
            loop=True,
        )
    ]
    try:
        from exporter.motion import builtin_clip

        clips.insert(0, builtin_clip("walk", skeleton))
    except ImportError:
        pass
    return Character(
        name="template",
        mesh=replace(mesh, uvs=uvs),
        skin=body.skin,
        skeleton=skeleton,
        material=synthetic_character().material,
        clips=tuple(clips),
        camera=_camera(distance=3.6),
        provenance=Provenance(tool_version="test"),
    )
