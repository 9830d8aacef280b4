"""UsdSkel parts: the Skeleton, the skinned Body mesh and one SkelAnimation per clip.

Character matrices act on column vectors; Gf matrices on row vectors, so every matrix is
transposed on the way in. All data are first converted to the exported world
(`WorldConversion`), so prims carry no transforms (identity SkelRoot, mesh and
geomBindTransform), which is what every importer handles.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from exporter.character import Clip, Mesh, Skeleton, Skin
from exporter.usd.material import ST
from exporter.usd.options import WorldConversion


def gf_matrices(m: np.ndarray) -> Vt.Matrix4dArray:
    """(N, 4, 4) column-vector matrices to a Gf (row-vector) array."""
    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(np.swapaxes(m, -1, -2), np.float64))


def np_matrices(a: Vt.Matrix4dArray) -> np.ndarray:
    """Inverse of `gf_matrices`."""
    return np.swapaxes(np.array(a, dtype=np.float64).reshape(-1, 4, 4), -1, -2).copy()


def converted_skeleton(skeleton: Skeleton, conv: WorldConversion) -> tuple[np.ndarray, np.ndarray]:
    """Bind (world) and rest (local) matrices of `skeleton` in the exported world."""
    bind = conv.frames(skeleton.bind_world)
    rest = conv.local_frames(skeleton.rest_local)
    roots = np.asarray(skeleton.parents) < 0
    rest[roots] = conv.frames(skeleton.rest_local[roots])
    return bind, rest


def define_skeleton(
    stage: Usd.Stage, path: Sdf.Path, skeleton: Skeleton, conv: WorldConversion
) -> UsdSkel.Skeleton:
    bind, rest = converted_skeleton(skeleton, conv)
    skel = UsdSkel.Skeleton.Define(stage, path)
    UsdSkel.BindingAPI.Apply(skel.GetPrim())
    skel.CreateJointsAttr(Vt.TokenArray(list(skeleton.paths)))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(skeleton.names)))
    skel.CreateBindTransformsAttr(gf_matrices(bind))
    skel.CreateRestTransformsAttr(gf_matrices(rest))
    return skel


def limit_influences(skin: Skin, k: int) -> tuple[np.ndarray, np.ndarray]:
    """At most `k` influences per vertex: sorted by weight (descending), renormalised so rows
    sum to 1 in float32, zero-weight slots pointing at joint 0. Columns that are zero for
    every vertex are dropped (a skin padded to 8 with at most 6 used keeps 6)."""
    idx = np.asarray(skin.indices, np.int64)
    w = np.clip(np.asarray(skin.weights, np.float64), 0.0, None)
    order = np.argsort(-w, axis=1, kind="stable")
    used = max(1, int((w > 0).sum(axis=1).max(initial=0)))
    k = min(k, used)
    idx = np.take_along_axis(idx, order, axis=1)[:, :k]
    w = np.take_along_axis(w, order, axis=1)[:, :k]
    total = w.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise ValueError("skin has vertices without any positive weight")
    w = w / total
    idx = np.where(w > 0, idx, 0)
    w32 = w.astype(np.float32)
    # fold the float32 rounding residue into the largest weight so rows sum to 1 in float32
    w32[:, 0] += (1.0 - w32.astype(np.float64).sum(axis=1)).astype(np.float32)
    order = np.argsort(-w32, axis=1, kind="stable")  # the fold may break an exact tie
    idx = np.take_along_axis(idx, order, axis=1)
    w32 = np.take_along_axis(w32, order, axis=1)
    return idx.astype(np.int32), w32


def define_body(
    stage: Usd.Stage,
    path: Sdf.Path,
    mesh: Mesh,
    skin: Skin,
    max_influences: int,
    conv: WorldConversion,
) -> UsdGeom.Mesh:
    points = conv.points(mesh.points).astype(np.float32)
    normals = conv.vectors(mesh.normals).astype(np.float32)
    faces = np.asarray(mesh.faces, np.int32)
    body = UsdGeom.Mesh.Define(stage, path)
    body.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    body.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    body.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
    body.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
    body.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    body.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(normals))
    body.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    body.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(body.GetPointsAttr().Get()))
    body.CreateDoubleSidedAttr(False)
    if mesh.uvs is not None:
        st = UsdGeom.PrimvarsAPI(body).CreatePrimvar(
            ST, Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
        )
        st.Set(Vt.Vec2fArray.FromNumpy(np.asarray(mesh.uvs, np.float32)))
    if mesh.part_labels is not None:
        labels = body.GetPrim().CreateAttribute("wakeup:partLabels", Sdf.ValueTypeNames.IntArray)
        labels.Set(Vt.IntArray.FromNumpy(np.asarray(mesh.part_labels, np.int32)))

    idx, w = limit_influences(skin, min(max_influences, skin.max_influences))
    binding = UsdSkel.BindingAPI.Apply(body.GetPrim())
    k = idx.shape[1]
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(idx.reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(w.reshape(-1)))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    return body


def converted_clip(
    clip: Clip, parents: np.ndarray, conv: WorldConversion
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations (T, J, 4) as (x, y, z, w) quaternions, translations (T, J, 3) and scales
    (T, J, 3) of `clip` in the exported world: the root frames get C L K, the others K^-1 L K
    (see `WorldConversion`)."""
    q = np.asarray(clip.rotations, np.float64)
    t = np.asarray(clip.translations, np.float64) * conv.scale
    roots = np.asarray(parents) < 0
    if not np.allclose(conv.rotation, np.eye(3)):
        rc = Rotation.from_matrix(conv.rotation)
        qr = q[:, roots].reshape(-1, 4)
        rot = rc * Rotation.from_quat(qr, scalar_first=True)
        q = q.copy()
        q[:, roots] = rot.as_quat(scalar_first=True).reshape(q.shape[0], -1, 4)
        t[:, roots] = t[:, roots] @ conv.rotation.T
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    xyzw = np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
    if clip.scales is None:
        s = np.ones(t.shape)
    else:
        s = np.asarray(clip.scales, np.float64)
    return xyzw, t, s


def define_animation(
    stage: Usd.Stage,
    path: Sdf.Path,
    clip: Clip,
    skeleton: Skeleton,
    conv: WorldConversion,
    time_codes_per_second: float,
) -> UsdSkel.Animation:
    """One SkelAnimation with a sample per frame at time code frame * tcps / fps."""
    joints = len(skeleton.names)
    if clip.rotations.shape[1:] != (joints, 4) or clip.translations.shape[1:] != (joints, 3):
        raise ValueError(
            f"clip {clip.name!r} has {clip.rotations.shape[1]} joints, skeleton has {joints}"
        )
    xyzw, t, s = converted_clip(clip, skeleton.parents, conv)
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(list(skeleton.paths)))
    r_attr = anim.CreateRotationsAttr()
    t_attr = anim.CreateTranslationsAttr()
    s_attr = anim.CreateScalesAttr()
    step = time_codes_per_second / float(clip.fps)
    for f in range(clip.frame_count):
        time = Usd.TimeCode(f * step)
        r_attr.Set(Vt.QuatfArray.FromNumpy(xyzw[f].astype(np.float32)), time)
        t_attr.Set(Vt.Vec3fArray.FromNumpy(t[f].astype(np.float32)), time)
        s_attr.Set(Vt.Vec3hArray.FromNumpy(s[f].astype(np.float16)), time)
    prim = anim.GetPrim()
    prim.SetCustomDataByKey("wakeup:clipName", clip.name)
    prim.SetCustomDataByKey("wakeup:fps", float(clip.fps))
    prim.SetCustomDataByKey("wakeup:loop", bool(clip.loop))
    return anim
