"""What a USD consumer sees: the mesh of a written asset skinned by UsdSkel itself.

Used for `--debug-dir` renders and by tests comparing USD's skinning with our own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from exporter.errors import InputError
from exporter.usd.options import ExportOptions, WorldConversion


def usd_skinned_points(stage: Usd.Stage, time: float, mesh_path: str = "/Character/Body"):
    """(V, 3) points of the mesh at `mesh_path` at time code `time`, skinned by
    `UsdSkel.Cache` / `SkinningQuery.ComputeSkinnedPoints` with the bound animation, in the
    stage's own units and axes."""
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
        skel_query = cache.GetSkelQuery(binding.GetSkeleton())
        for skinning in binding.GetSkinningTargets():
            if str(skinning.GetPrim().GetPath()) != mesh_path:
                continue
            xforms = skel_query.ComputeSkinningTransforms(time)
            points = UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get(time)
            if not skinning.ComputeSkinnedPoints(xforms, points, time):
                raise InputError(f"UsdSkel could not skin {mesh_path} at time {time}")
            return np.array(points, np.float64)
    raise InputError(f"{mesh_path} is not a skinned mesh bound to a skeleton")


def stage_conversion(stage: Usd.Stage) -> WorldConversion:
    """The conversion from the project world to this stage's axes and units."""
    up = "Z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "Y"
    return WorldConversion(
        ExportOptions(up_axis=up).rotation, 1.0 / UsdGeom.GetStageMetersPerUnit(stage)
    )


def skinned_points_project_world(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{"bind": (points, faces), "clip": (points, faces)}: the bind pose and, of eight
    evenly spaced frames of the bound clip, the one furthest from it (the rest pose when
    there is no clip), converted back to metres, +Y up."""
    stage = Usd.Stage.Open(str(path))
    back = stage_conversion(stage).inverse()
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body"))
    faces = np.array(mesh.GetFaceVertexIndicesAttr().Get(), np.int64).reshape(-1, 3)
    bind = np.array(mesh.GetPointsAttr().Get(), np.float64)
    times = np.linspace(stage.GetStartTimeCode(), stage.GetEndTimeCode(), 8)
    poses = [usd_skinned_points(stage, float(t)) for t in times]
    posed = max(poses, key=lambda p: float(np.abs(p - bind).max()))
    return {"bind": (back.points(bind), faces), "clip": (back.points(posed), faces)}
