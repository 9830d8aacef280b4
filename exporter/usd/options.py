"""Export options of the USD writer and the world conversion they imply.

The `Character` is in the project convention (metres, +Y up, faces +Z). Engines want other
frames: Unreal is Z-up centimetres, Blender Z-up metres. We bake the conversion into the data
(points, joint matrices, animation, camera) instead of putting a transform on a prim, because
several importers ignore or mishandle SkelRoot transforms; `upAxis` and `metersPerUnit` are
then authored to say what the numbers mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.character import DEFAULT_INFLUENCES, check_influences
from exporter.errors import UsageError

UP_AXES = ("Y", "Z")
METERS_PER_UNIT = (1.0, 0.01)

# Y-up -> Z-up: +90 degrees about +X, so +Y goes to +Z and the character's facing
# direction +Z goes to -Y (Blender's "front" view; what its own "Convert to Z up" does).
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def check_up_axis(axis: str) -> str:
    """`axis` when it is one of `UP_AXES`; UsageError naming ``up_axis`` otherwise."""
    if axis not in UP_AXES:
        raise UsageError(f"must be Y or Z, not {axis!r}", option="up_axis")
    return axis


def check_meters_per_unit(meters: float) -> float:
    """`meters` when it is one of `METERS_PER_UNIT`; UsageError naming the option otherwise."""
    if not any(abs(meters - m) < 1e-12 for m in METERS_PER_UNIT):
        raise UsageError(f"must be 1 or 0.01, not {meters!r}", option="meters_per_unit")
    return meters


@dataclass(frozen=True)
class ExportOptions:
    """How to write a character.

    up_axis: "Y" (default, Apple/Unity) or "Z" (Unreal/Blender).
    meters_per_unit: 1.0 or 0.01 (Unreal's centimetres).
    max_influences: 4 or 8 joint influences per vertex (fewer are kept if the skin has fewer).
    split_clips: also write one `.usda` per clip beside the main file, each referencing the
        character with just that clip bound (Blender and Unreal import only the bound one).
    overwrite: replace existing outputs instead of failing.
    """

    up_axis: str = "Y"
    meters_per_unit: float = 1.0
    max_influences: int = DEFAULT_INFLUENCES
    split_clips: bool = False
    overwrite: bool = False

    def __post_init__(self) -> None:
        check_up_axis(self.up_axis)
        check_meters_per_unit(self.meters_per_unit)
        check_influences(self.max_influences)

    @property
    def units_per_meter(self) -> float:
        return 1.0 / self.meters_per_unit

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation from the project's Y-up world to the exported world."""
        return _Y_TO_Z.copy() if self.up_axis == "Z" else np.eye(3)


@dataclass(frozen=True)
class WorldConversion:
    """Maps project-world data to the exported world: rotate by `rotation`, scale by `scale`.

    Points map as p' = s R p. Rigid frames (joints, camera) map as M' = C M K with
    C = [sR, 0; 0, 1] and K = [I/s, 0; 0, 1]: the frame's axes are rotated, its origin moved
    and scaled, but it stays orthonormal (engines and Blender reject scaled joints). The same
    K for every joint keeps skinning exact: P' B'^-1 = C P B^-1 C^-1. Parent-relative frames of
    non-root joints then only get their translation scaled.
    """

    rotation: np.ndarray  # (3, 3)
    scale: float

    @classmethod
    def from_options(cls, options: ExportOptions) -> WorldConversion:
        return cls(options.rotation, options.units_per_meter)

    def inverse(self) -> WorldConversion:
        return WorldConversion(self.rotation.T.copy(), 1.0 / self.scale)

    def points(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, np.float64) @ self.rotation.T) * self.scale

    def vectors(self, v: np.ndarray) -> np.ndarray:
        """Directions (normals): rotated, not scaled."""
        return np.asarray(v, np.float64) @ self.rotation.T

    def frames(self, m: np.ndarray) -> np.ndarray:
        """World frames (..., 4, 4): C M K."""
        m = np.asarray(m, np.float64)
        out = m.copy()
        out[..., :3, :3] = self.rotation @ m[..., :3, :3]
        out[..., :3, 3] = (m[..., :3, 3] @ self.rotation.T) * self.scale
        return out

    def local_frames(self, m: np.ndarray) -> np.ndarray:
        """Parent-relative frames of non-root joints (..., 4, 4): K^-1 M K."""
        out = np.array(m, np.float64, copy=True)
        out[..., :3, 3] *= self.scale
        return out
