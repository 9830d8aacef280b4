"""Shared helpers of the USD tests: a small synthetic character with arms, a computed
arm-swing clip, our own LBS of a clip frame, USD's own skinning of a written stage (from
exporter.usd.preview) and every registered UsdValidation validator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Usd, UsdValidation
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics, skin_points
from exporter.character import Character, Clip, Material, Mesh, PhotoCamera, Skeleton, Skin
from exporter.geometry import vertex_normals
from exporter.usd.options import ExportOptions, WorldConversion
from exporter.usd.preview import usd_skinned_points  # noqa: F401  (re-exported for tests)


def _frame(rot: np.ndarray, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = t
    return m


def _tube(a: np.ndarray, b: np.ndarray, radius: float, rings: int, sides: int):
    """Points and faces of a closed tube from a to b (for a tiny test body)."""
    axis = b - a
    length = np.linalg.norm(axis)
    z = axis / length
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    s = np.linspace(0, 1, rings)
    ring = radius * (np.cos(ang)[:, None] * x + np.sin(ang)[:, None] * y)
    pts = (a + s[:, None, None] * axis + ring[None]).reshape(-1, 3)
    pts = np.vstack([pts, a, b])
    faces = []
    for r in range(rings - 1):
        for k in range(sides):
            i0, i1 = r * sides + k, r * sides + (k + 1) % sides
            j0, j1 = i0 + sides, i1 + sides
            faces += [(i0, i1, j1), (i0, j1, j0)]
    ca, cb = rings * sides, rings * sides + 1
    last = (rings - 1) * sides
    for k in range(sides):
        faces.append((ca, (k + 1) % sides, k))
        faces.append((cb, last + k, last + (k + 1) % sides))
    return pts, np.asarray(faces, np.int32)


def synthetic_character(
    bent_rest: bool = True, uvs: bool = True, textures: bool = True, camera: bool = True
) -> Character:
    """A stick person (torso + two arms) with a 7-joint skeleton, smooth 4-influence weights,
    a rest pose different from the bind pose (`bent_rest`), UVs, textures and a camera."""
    names = ("Root", "pelvis", "spine_01", "upperarm_l", "hand_l", "upperarm_r", "hand_r")
    parents = np.array([-1, 0, 1, 2, 3, 2, 5], np.int32)
    heads = np.array(
        [[0, 0, 0], [0, 0.9, 0], [0, 1.2, 0], [0.2, 1.45, 0], [0.5, 1.45, 0],
         [-0.2, 1.45, 0], [-0.5, 1.45, 0]], float,
    )  # fmt: skip
    # joint frames: x along the bone for the arms, a twist to make them non-trivial
    rots = [np.eye(3)] * 3 + [
        Rotation.from_euler("zx", [-90, 10], degrees=True).as_matrix(),
        Rotation.from_euler("zx", [-90, 20], degrees=True).as_matrix(),
        Rotation.from_euler("zx", [90, -10], degrees=True).as_matrix(),
        Rotation.from_euler("zx", [90, 5], degrees=True).as_matrix(),
    ]
    bind = np.stack([_frame(r, h) for r, h in zip(rots, heads, strict=True)])
    rest_local = np.stack(
        [bind[j] if parents[j] < 0 else np.linalg.inv(bind[parents[j]]) @ bind[j] for j in
         range(len(names))]
    )  # fmt: skip
    if bent_rest:  # rest differs from bind: arms slightly lowered
        for j, deg in ((3, 15), (5, -15)):
            rest_local[j] = rest_local[j] @ _frame(
                Rotation.from_euler("x", deg, degrees=True).as_matrix(), 0
            )
    parts = [
        _tube(np.array([0, 0.7, 0.0]), np.array([0, 1.45, 0.0]), 0.12, 8, 10),
        _tube(np.array([0.1, 1.45, 0.0]), np.array([0.62, 1.45, 0.0]), 0.04, 10, 8),
        _tube(np.array([-0.1, 1.45, 0.0]), np.array([-0.62, 1.45, 0.0]), 0.04, 10, 8),
    ]
    points, faces, off = [], [], 0
    for p, f in parts:
        points.append(p)
        faces.append(f + off)
        off += len(p)
    points = np.vstack(points)
    faces = np.vstack(faces)
    d = np.linalg.norm(
        points[:, None, :] - (heads + 0.5 * (np.roll(heads, -1, 0) - heads))[None], axis=2
    )
    d[:, 0] += 10.0  # Root carries nothing
    w = np.exp(-((d / 0.08) ** 2))
    idx = np.argsort(-w, axis=1)[:, :4].astype(np.int32)
    wk = np.take_along_axis(w, idx, axis=1) + 1e-9
    wk = (wk / wk.sum(axis=1, keepdims=True)).astype(np.float32)
    wk[:, 0] += 1 - wk.sum(axis=1)
    uv = None
    if uvs:
        uv = np.stack([(points[:, 0] + 0.7) / 1.4, (points[:, 1] - 0.6) / 1.0], 1).astype(
            np.float32
        )
    yy, xx = np.mgrid[0:32, 0:32]
    color = np.stack([xx * 8, yy * 8, np.full_like(xx, 128)], -1).astype(np.uint8)
    normal = np.zeros((16, 16, 3), np.uint8) + np.array([128, 128, 255], np.uint8)
    cam = None
    if camera:
        turn = Rotation.from_euler("y", 5, degrees=True).as_matrix()
        cam = PhotoCamera(640, 480, 700.0, (300.0, 260.0), _frame(turn, [0.1, 1.1, 3.0]))
    return Character(
        name="stick",
        mesh=Mesh(
            points.astype(np.float32), faces, vertex_normals(points, faces).astype(np.float32), uv
        ),
        skin=Skin(idx, wk),
        skeleton=Skeleton(names, parents, bind, rest_local),
        material=Material(
            base_color_texture=color if textures else None,
            normal_texture=normal if textures else None,
        ),
        camera=cam,
    )  # fmt: skip


def arm_swing(
    skeleton: Skeleton,
    arms=("upperarm_l", "upperarm_r"),
    seconds=2.0,
    fps=30.0,
    degrees=60.0,
    name="arm_swing",
) -> Clip:
    """A computed test clip: the arm joints swing about their local z by ±`degrees` over one
    sine period; every other joint keeps its rest transform; the root bobs up and down."""
    frames = round(seconds * fps) + 1
    t = np.arange(frames) / fps
    local = np.repeat(skeleton.rest_local[None], frames, axis=0)
    for k, arm in enumerate(arms):
        j = skeleton.names.index(arm)
        ang = np.radians(degrees) * np.sin(2 * np.pi * t / seconds) * (1 if k == 0 else -1)
        r = Rotation.from_euler("z", ang[:, None]).as_matrix()
        local[:, j, :3, :3] = local[:, j, :3, :3] @ r
    local[:, 0, 1, 3] += 0.05 * np.sin(2 * np.pi * t / seconds)
    q = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat(scalar_first=True)
    return Clip(
        name=name, fps=fps,
        rotations=q.reshape(frames, -1, 4).astype(np.float32),
        translations=local[..., :3, 3].astype(np.float32),
    )  # fmt: skip


def clip_locals(clip: Clip, frame: int) -> np.ndarray:
    """(J, 4, 4) local matrices of a clip frame."""
    m = np.zeros((clip.rotations.shape[1], 4, 4))
    m[:, :3, :3] = Rotation.from_quat(clip.rotations[frame], scalar_first=True).as_matrix()
    m[:, :3, 3] = clip.translations[frame]
    m[:, 3, 3] = 1
    return m


def our_skinned_points(
    character: Character, clip: Clip, frame: int, options: ExportOptions
) -> np.ndarray:
    """The project's LBS of a clip frame, converted to the exported world."""
    world = forward_kinematics(character.skeleton.parents, clip_locals(clip, frame))
    p = skin_points(character.mesh.points, character.skin, character.skeleton.bind_world, world)
    return WorldConversion.from_options(options).points(p)


def validation_errors(path: Path) -> list[str]:
    """Errors of every registered `pxr.UsdValidation` validator on the asset at `path`."""
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    stage = Usd.Stage.Open(str(path))
    return [
        e.GetErrorAsString()
        for e in ctx.Validate(stage)
        if e.GetType() == UsdValidation.ValidationErrorType.Error
    ]
