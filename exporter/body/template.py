"""The template body: the MakeHuman base mesh with the `game_engine` rig, shaped by macros.

`load_template()` returns a `Template` (topology, joint names, part labels; built once per
process from the package data, see `assets`). `Template.shape(params)` mixes the macro
targets, converts to the world convention (metres, +Y up, facing +Z, feet on y = 0) and
evaluates the rig on the shaped mesh, giving a `Body` in its rest pose, ready for skinning
and export.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body import assets as _assets
from exporter.body.macros import ShapeParams, make_sliders, target_weights
from exporter.body.parts import PART_INDEX, PART_NAMES, bone_parts, vertex_parts
from exporter.body.rig import (
    BLENDER_TO_WORLD,
    bone_ends,
    joint_frames,
    local_from_world,
    reference_rotations,
)
from exporter.character import Mesh, Skeleton, Skin
from exporter.errors import UsageError
from exporter.geometry import vertex_normals

__all__ = ["Body", "ShapeParams", "Template", "load_template"]

OBJ_TO_METRES = 0.1  # hm08 is modelled in decimetres
ALLOWED_INFLUENCES = (1, 2, 3, 4, 5, 6, 7, 8)
DEFAULT_SHAPE = ShapeParams()  # every slider at 0.5: MakeHuman's default adult


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _without_cross_side(
    names: tuple[str, ...], labels: np.ndarray, indices: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Drop influences of a limb bone on the other side's limb, re-sorted (OBJ weight noise).

    The MakeHuman weights give 11 limb vertices tiny (<= 0.5 %) weights from the opposite
    limb (e.g. ``calf_l`` on the right shin), which drags them when legs cross. Weights are
    not renormalised here; `Template.skin` does that after pruning.
    """
    bone_side = np.array([n[-2:] if n[-2:] in ("_l", "_r") else "" for n in names])
    part_side = np.array([p[-2:] if p[-2:] in ("_l", "_r") else "" for p in PART_NAMES])
    vside = part_side[labels][:, None]
    bside = bone_side[indices]
    limb_bone = bone_parts(names)[indices] >= PART_INDEX["arm_l"]
    cross = (vside != "") & (bside != "") & (bside != vside) & limb_bone & (weights > 0)
    w = np.where(cross, 0.0, weights).astype(np.float32)
    order = np.argsort(-w, axis=1, kind="stable")
    idx = np.take_along_axis(indices, order, axis=1)
    w = np.take_along_axis(w, order, axis=1)
    idx[w <= 0] = 0
    return _frozen(idx.astype(np.int32)), _frozen(w)


@dataclass(frozen=True)
class Body:
    """A shaped template in its rest pose, in world units (metres, +Y up, facing +Z)."""

    params: ShapeParams
    names: tuple[str, ...]  # joint names, parents first
    parents: np.ndarray  # (J,) int32
    points: np.ndarray  # (V, 3) float64 rest-pose vertices
    faces: np.ndarray  # (F, 3) int32, CCW seen from outside
    part_labels: np.ndarray  # (V,) int16, see exporter.body.parts.PART_NAMES
    heads: np.ndarray  # (J, 3) float64 joint heads (the joint positions)
    tails: np.ndarray  # (J, 3) float64 bone tails
    rest_world: np.ndarray  # (J, 4, 4) joint frames in world (Blender bone axes, Y along bone)
    rest_local: np.ndarray  # (J, 4, 4) parent-relative joint frames
    skin: Skin  # top-K influences

    def joint_index(self, name: str) -> int:
        return self.names.index(name)

    def skeleton(self) -> Skeleton:
        """The rig as a `Skeleton` whose bind pose is this rest pose."""
        return Skeleton(
            names=self.names,
            parents=self.parents.copy(),
            bind_world=self.rest_world.copy(),
            rest_local=self.rest_local.copy(),
        )

    def normals(self) -> np.ndarray:
        """Unit vertex normals (V, 3) float32 of the rest mesh."""
        return vertex_normals(self.points, self.faces)

    def mesh(self) -> Mesh:
        """The rest mesh as a `Mesh` (float32 points, normals, part labels; no UVs)."""
        return Mesh(
            points=self.points.astype(np.float32),
            faces=np.array(self.faces, dtype=np.int32),
            normals=self.normals(),
            part_labels=np.array(self.part_labels),
        )


class Template:
    """The MakeHuman template: fixed topology and rig; `shape()` makes a `Body`."""

    def __init__(self, assets: _assets.TemplateAssets) -> None:
        self._a = assets
        self.names: tuple[str, ...] = assets.bone_names
        self.parents: np.ndarray = _frozen(assets.parents.astype(np.int32))
        self.faces: np.ndarray = _frozen(assets.faces.astype(np.int32))
        self.vertex_count: int = _assets.BODY_VERTEX_COUNT
        self.part_labels: np.ndarray = _frozen(
            vertex_parts(self.names, assets.weight_indices[:, 0])
        )
        self._weight_indices, self._weight_values = _without_cross_side(
            self.names, self.part_labels, assets.weight_indices, assets.weight_values
        )
        self._sliders = make_sliders(assets.macro_sliders)
        self._index = {n: j for j, n in enumerate(self.names)}
        self._targets = assets.targets()
        self._reference = reference_rotations(
            assets.default_heads, assets.default_tails, assets.roll
        )
        self._roots = np.flatnonzero(self.parents < 0)
        #: kept-vertex ids the bone heads and tails are averaged from (`rest_frames`)
        self.bone_end_ids: np.ndarray = _frozen(np.unique(assets.end_vertices).astype(np.int64))
        self._subsets: dict[bytes, np.ndarray] = {}
        self._target_column = {n: t for t, n in enumerate(assets.target_names)}
        #: the eye sockets' face ids and the lid caps replacing them (`exporter.body.eyes`)
        self.eye_sockets: np.ndarray = assets.eye_sockets
        self.eye_caps: np.ndarray = assets.eye_caps

    def joint_index(self, name: str) -> int:
        """Index of joint `name`; KeyError when the rig has no such joint."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"the template rig has no joint {name!r}") from None

    def skin(self, max_influences: int = 4) -> Skin:
        """Top-K skin weights, sorted descending, renormalised in float32 (shape-independent)."""
        if max_influences not in ALLOWED_INFLUENCES:
            raise UsageError(f"max influences must be 1..8, got {max_influences}")
        idx = self._weight_indices[:, :max_influences].astype(np.int32)
        w = self._weight_values[:, :max_influences].astype(np.float32)
        w = w / w.sum(axis=1, keepdims=True, dtype=np.float32)
        return Skin(indices=np.ascontiguousarray(idx), weights=np.ascontiguousarray(w))

    def pose_rotations(self, name: str = "t-pose") -> np.ndarray:
        """(J, 3, 3) rotations of a pose shipped with the rig (``poses/game_engine_fk/``).

        The poses store Blender pose-bone Euler XYZ angles in each bone's rest frame, which is
        exactly the `skinning.posed_locals` convention; "t-pose" turns the A-pose rest into a
        T-pose (arms horizontal), the rest pose most mocap (BVH) files use.
        """
        angles = self._a.poses.get(name)
        if angles is None:
            known = ", ".join(sorted(self._a.poses))
            raise UsageError(f"the template rig has no pose {name!r} (it has: {known})")
        rot = np.tile(np.eye(3), (len(self.names), 1, 1))
        for bone, euler in angles.items():
            if bone in self._index:
                # Blender XYZ Euler = extrinsic x, then y, then z: R = Rz Ry Rx
                rot[self._index[bone]] = Rotation.from_euler("xyz", euler).as_matrix()
        return rot

    def shaped_points(self, params: ShapeParams = DEFAULT_SHAPE) -> np.ndarray:
        """All kept vertices (body + rig helpers) after the macro targets, OBJ units/axes."""
        pts = self._a.points.copy()
        for name, w in sorted(target_weights(params, self._sliders).items()):
            target = self._targets.get(name)
            if target is None or w == 0.0:
                continue  # a combination MakeHuman has no file for (e.g. baby proportions)
            vidx, delta = target
            pts[vidx] += w * delta.astype(np.float64)
        return pts

    def shaped_subset(self, params: Sequence[ShapeParams], ids: np.ndarray) -> np.ndarray:
        """(S, len(ids), 3) `shaped_points(p)[ids]` of every `p` in `params` (equal up to
        float rounding), mixing the targets on the kept vertices `ids` only.

        The fit shapes a couple of thousand vertices many times: per id set the targets
        become one dense (targets, len(ids) * 3) matrix, so S shapes are one small product.
        """
        ids = np.asarray(ids, dtype=np.int64)
        key = ids.tobytes()
        matrix = self._subsets.get(key)
        a = self._a
        if matrix is None:
            where = np.full(len(a.points), -1, dtype=np.int64)
            where[ids] = np.arange(len(ids))
            pos = where[a.target_vertex]
            keep = np.flatnonzero(pos >= 0)
            target = np.repeat(np.arange(len(a.target_names)), np.diff(a.target_offsets))
            matrix = np.zeros((len(a.target_names), len(ids), 3))
            matrix[target[keep], pos[keep]] = a.target_delta[keep]
            matrix = matrix.reshape(len(a.target_names), -1)
            matrix.setflags(write=False)
            self._subsets[key] = matrix
        weights = np.zeros((len(params), len(a.target_names)))
        for i, p in enumerate(params):
            for name, w in target_weights(p, self._sliders).items():
                t = self._target_column.get(name)
                if t is not None:  # else a combination MakeHuman has no file for
                    weights[i, t] = w
        used = np.flatnonzero(weights.any(axis=0))
        offsets = (weights[:, used] @ matrix[used]).reshape(len(params), len(ids), 3)
        return a.points[ids] + offsets

    def rest_frames(
        self, points: np.ndarray, ids: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bone heads, tails (…, J, 3) and world rest frames (…, J, 4, 4) of shaped points.

        `points` (…, N, 3) are in world convention (metres, floor at y = 0): every kept
        vertex (`shaped_points` layout), or the sorted kept vertices `ids`, which must
        include `bone_end_ids`. Leading dimensions batch several shapes.
        """
        ends = self._a.end_vertices
        if ids is not None:
            ends = np.searchsorted(np.asarray(ids), ends)
        heads, tails = bone_ends(points, ends, self._a.end_weights)
        # The root lies on the ground pointing forward as recorded; its tail strategy averages
        # two asymmetric helper vertices, so only the length is taken from the shaped mesh.
        r = self._roots
        length = np.linalg.norm(tails[..., r, :] - heads[..., r, :], axis=-1, keepdims=True)
        tails[..., r, :] = heads[..., r, :] + length * self._reference[r, :, 1]
        return heads, tails, joint_frames(heads, tails, self._reference)

    def shape(self, params: ShapeParams = DEFAULT_SHAPE, max_influences: int = 4) -> Body:
        """The template shaped by `params`, in its rest pose, in world convention."""
        if not isinstance(params, ShapeParams):
            raise UsageError("shape() expects a ShapeParams")
        return self.body_from_points(params, self.shaped_points(params), max_influences)

    def body_from_points(
        self, params: ShapeParams, shaped: np.ndarray, max_influences: int = 4
    ) -> Body:
        """The rest `Body` of already shaped points (`shaped_points` layout: OBJ units/axes).

        Lets the fit interpolate shaped points between slider values without re-mixing targets.
        """
        skin = self.skin(max_influences)
        pts = shaped * OBJ_TO_METRES  # OBJ axes already +Y up, +Z front
        floor = pts[: self.vertex_count, 1].min()
        pts[:, 1] -= floor
        heads, tails, rest_world = self.rest_frames(pts)
        return Body(
            params=params,
            names=self.names,
            parents=self.parents,
            points=np.ascontiguousarray(pts[: self.vertex_count]),
            faces=self.faces,
            part_labels=self.part_labels,
            heads=heads,
            tails=tails,
            rest_world=rest_world,
            rest_local=local_from_world(self.parents, rest_world),
            skin=skin,
        )

    def default_joint_positions(self, floor: float) -> tuple[np.ndarray, np.ndarray]:
        """The rig file's recorded head/tail positions (J, 3), in world axes and metres.

        `floor` is `floor_offset()` of the shape to compare with (the recordings are relative
        to the OBJ origin, ours to the floor). Only for sanity checks: MPFB recorded them on
        the default body (the default `ShapeParams` reproduces them to 0.1 mm).
        """
        heads = self._a.default_heads @ BLENDER_TO_WORLD.T
        tails = self._a.default_tails @ BLENDER_TO_WORLD.T
        heads[:, 1] -= floor
        tails[:, 1] -= floor
        return heads, tails

    def floor_offset(self, params: ShapeParams = DEFAULT_SHAPE) -> float:
        """y (m) of the lowest body vertex relative to the OBJ origin (near the hips; < 0)."""
        return float(self.shaped_points(params)[: self.vertex_count, 1].min() * OBJ_TO_METRES)


@cache
def load_template() -> Template:
    """The template, built once per process from the package data."""
    return Template(_assets.load_assets())
