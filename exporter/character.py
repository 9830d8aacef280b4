"""The `Character`: the plain data every exporter writes and every reconstruction produces.

Conventions (see DESIGN.md): metres, +Y up, right-handed, the character faces +Z, feet on
y = 0. Matrices are 4x4 float64 numpy arrays acting on column vectors (translation in the
last column, ``M @ [x, y, z, 1]``); writers transpose to their format's layout. Quaternions
are (w, x, y, z), unit length.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from exporter.errors import UsageError

#: Joint influences per vertex a character's skin may be limited to: 4 by default (what every
#: engine reads), 8 on request.
INFLUENCES = (4, 8)
DEFAULT_INFLUENCES = 4


def check_influences(k: int, option: str = "max_influences") -> int:
    """`k` when it is one of `INFLUENCES`; UsageError naming `option` otherwise.

    Examples
    --------
    >>> check_influences(8)
    8
    """
    if k not in INFLUENCES:
        raise UsageError(f"must be 4 or 8, not {k!r}", option=option)
    return k


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh; UVs, when present, are per vertex (vertices are split at UV seams)."""

    points: np.ndarray  # (V, 3) float32, metres
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    normals: np.ndarray  # (V, 3) float32, unit length
    uvs: np.ndarray | None = None  # (V, 2) float32 in [0, 1], v up (USD/glTF flip as needed)
    part_labels: np.ndarray | None = None  # (V,) int16 body-part label per vertex


@dataclass(frozen=True)
class Skin:
    """Top-K linear-blend-skinning influences per vertex, sorted by weight, summing to 1."""

    indices: np.ndarray  # (V, K) int32 joint indices
    weights: np.ndarray  # (V, K) float32, descending per row, rows sum to 1

    @property
    def max_influences(self) -> int:
        return int(self.indices.shape[1])


@dataclass(frozen=True)
class Skeleton:
    """A joint hierarchy, parents first; bind = world pose the mesh was skinned in."""

    names: tuple[str, ...]  # unique joint names, e.g. "pelvis", "thigh_l"
    parents: np.ndarray  # (J,) int32, -1 for the single root, parents[j] < j
    bind_world: np.ndarray  # (J, 4, 4) world transform of each joint at bind time
    rest_local: np.ndarray  # (J, 4, 4) local (parent-relative) transform of the rest pose

    @property
    def paths(self) -> tuple[str, ...]:
        """UsdSkel joint paths such as ``Root/pelvis/spine_01``."""
        out: list[str] = []
        for j, name in enumerate(self.names):
            p = int(self.parents[j])
            out.append(name if p < 0 else f"{out[p]}/{name}")
        return tuple(out)


@dataclass(frozen=True)
class Clip:
    """A baked animation: local joint transforms per frame, sampled uniformly at `fps`."""

    name: str
    fps: float
    rotations: np.ndarray  # (T, J, 4) float32 local quaternions (w, x, y, z)
    translations: np.ndarray  # (T, J, 3) float32 local translations, metres
    scales: np.ndarray | None = None  # (T, J, 3) float32, None means all ones
    loop: bool = False

    @property
    def frame_count(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration(self) -> float:
        return (self.frame_count - 1) / self.fps


@dataclass(frozen=True)
class Material:
    """A PBR surface: a base colour, optionally an sRGB texture and a tangent-space normal map."""

    name: str = "Skin"
    base_color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    base_color_texture: np.ndarray | None = None  # (H, W, 3 or 4) uint8, sRGB, row 0 = top
    normal_texture: np.ndarray | None = None  # (H, W, 3) uint8, tangent space, OpenGL (+Y)
    roughness: float = 0.8
    metallic: float = 0.0


@dataclass(frozen=True)
class PhotoCamera:
    """The pinhole camera that took the photo; looking through it reproduces the image.

    Camera space is OpenGL/USD style: the camera looks down -Z with +Y up. Pixel (u, v) has
    u to the right and v down from the image's top-left corner.
    """

    width: int
    height: int
    focal_px: float  # focal length in pixels (square pixels)
    principal: tuple[float, float]  # (cx, cy) in pixels
    world_from_camera: np.ndarray  # (4, 4)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to pixel coordinates (N, 2)."""
        cam = np.linalg.inv(self.world_from_camera)
        p = points @ cam[:3, :3].T + cam[:3, 3]
        z = -p[:, 2]
        u = self.principal[0] + self.focal_px * p[:, 0] / z
        v = self.principal[1] - self.focal_px * p[:, 1] / z
        return np.stack([u, v], axis=1)

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Camera-space depth (distance along the view axis, positive in front) of (N, 3)."""
        cam = np.linalg.inv(self.world_from_camera)
        return -(points @ cam[2, :3] + cam[2, 3])

    def unproject(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) at camera-space depths (N,) back to world points (N, 3)."""
        x = (pixels[:, 0] - self.principal[0]) / self.focal_px * depth
        y = -(pixels[:, 1] - self.principal[1]) / self.focal_px * depth
        p = np.stack([x, y, -depth], axis=1)
        m = self.world_from_camera
        return p @ m[:3, :3].T + m[:3, 3]

    def cropped(self, x0: float, y0: float, scale: float, width: int, height: int) -> PhotoCamera:
        """The camera of the image cropped at (x0, y0) then resized by `scale`."""
        cx, cy = self.principal
        return PhotoCamera(
            width=width,
            height=height,
            focal_px=self.focal_px * scale,
            principal=((cx - x0) * scale, (cy - y0) * scale),
            world_from_camera=self.world_from_camera.copy(),
        )


@dataclass(frozen=True)
class Provenance:
    """Where a character came from, for reproducibility and `assetInfo`."""

    tool_version: str
    input_sha256: str | None = None
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Character:
    """Everything an exporter needs: one skinned mesh, its skeleton, material and clips."""

    name: str
    mesh: Mesh
    skin: Skin
    skeleton: Skeleton
    material: Material
    clips: tuple[Clip, ...] = ()
    camera: PhotoCamera | None = None
    background: np.ndarray | None = None  # (H, W, 3) uint8 photo with the person removed
    provenance: Provenance | None = None

    def clip(self, name: str) -> Clip:
        """The clip called `name`; raises `KeyError` when there is none."""
        for c in self.clips:
            if c.name == name:
                return c
        raise KeyError(name)
