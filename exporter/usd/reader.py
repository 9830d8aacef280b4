"""Read a UsdSkel character (as written by `write_character`) back into a `Character`.

Used by `wakeup convert in.usdz out.glb`. Reads the first SkelRoot's single skinned mesh,
its skeleton, bound UsdPreviewSurface material (textures through USD's asset resolver, so
files inside a .usdz work), every SkelAnimation under the root (in prim order) and the photo
camera, and converts them back from the stage's `upAxis` / `metersPerUnit` to the project
world (metres, +Y up).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from pxr import Ar, Tf, Usd, UsdGeom, UsdShade, UsdSkel
from scipy.spatial.transform import Rotation

from exporter.character import Character, Clip, Material, Mesh, Provenance, Skeleton, Skin
from exporter.errors import InputError
from exporter.geometry import vertex_normals
from exporter.usd.camera import read_camera
from exporter.usd.options import WorldConversion
from exporter.usd.preview import stage_conversion
from exporter.usd.skel import np_matrices


def read_character(path: str | Path) -> Character:
    """The character stored in the USD file at `path` (.usda, .usdc or .usdz).

    Raises `InputError` when the file is missing, cannot be opened, or holds no single
    skinned triangle mesh bound to a skeleton.
    """
    path = Path(path)
    return character_from_stage(open_stage(path), path.name)


def open_stage(path: Path) -> Usd.Stage:
    """The USD stage at `path`, every payload loaded; `InputError` when it is missing or USD
    cannot open it."""
    if not path.is_file():
        raise InputError(f"{path} does not exist or is not a file")
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise InputError(f"USD cannot open {path}: {str(exc).strip().splitlines()[-1]}") from exc
    if stage is None:
        raise InputError(f"USD cannot open {path}")
    return stage


def character_from_stage(stage: Usd.Stage, source: str = "<stage>") -> Character:
    """The character of an open stage; see `read_character`."""
    back = stage_conversion(stage).inverse()

    root = _skel_root(stage, source)
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    bindings = cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
    targets = [(b, q) for b in bindings for q in b.GetSkinningTargets()]
    if len(targets) != 1:
        raise InputError(
            f"{source}: expected exactly one skinned mesh under {root.GetPath()}, "
            f"found {len(targets)}"
        )
    binding, skinning = targets[0]
    skel = binding.GetSkeleton()
    skeleton = _skeleton(skel, back, source)
    mesh_prim = skinning.GetPrim()
    mesh = _mesh(mesh_prim, skinning, back, source)
    skin = _skin(skinning, skel, skeleton, len(mesh.points), source)
    material = _material(mesh_prim)
    anims = [p for p in Usd.PrimRange(root.GetPrim()) if p.IsA(UsdSkel.Animation)]
    bound = cache.GetSkelQuery(skel).GetAnimQuery()
    if bound:  # the bound clip first: a per-clip layer converts to that clip by default
        anims.sort(key=lambda p: p.GetPath() != bound.GetPrim().GetPath())
    tcps = stage.GetTimeCodesPerSecond()
    clips = tuple(_clip(UsdSkel.Animation(p), skeleton, back, tcps, source) for p in anims)
    cameras = [p for p in Usd.PrimRange(root.GetPrim()) if p.IsA(UsdGeom.Camera)]
    camera = read_camera(cameras[0], back) if cameras else None
    info = Usd.ModelAPI(root.GetPrim()).GetAssetInfo()
    return Character(
        name=str(info.get("name") or root.GetPrim().GetName()),
        mesh=mesh,
        skin=skin,
        skeleton=skeleton,
        material=material,
        clips=clips,
        camera=camera,
        provenance=_provenance(stage),
    )


def _skel_root(stage: Usd.Stage, source: str) -> UsdSkel.Root:
    prim = stage.GetDefaultPrim()
    if prim and prim.IsA(UsdSkel.Root):
        return UsdSkel.Root(prim)
    for p in stage.Traverse():
        if p.IsA(UsdSkel.Root):
            return UsdSkel.Root(p)
    raise InputError(f"{source}: no SkelRoot prim; is this a skinned character?")


def _skeleton(skel: UsdSkel.Skeleton, back: WorldConversion, source: str) -> Skeleton:
    joints = [str(j) for j in skel.GetJointsAttr().Get() or []]
    if not joints:
        raise InputError(f"{source}: skeleton {skel.GetPath()} has no joints")
    topology = UsdSkel.Topology(joints)
    ok, why = topology.Validate()
    if not ok:
        raise InputError(f"{source}: skeleton {skel.GetPath()}: {why}")
    parents = np.array(topology.GetParentIndices(), np.int32)
    if int((parents < 0).sum()) != 1:
        raise InputError(f"{source}: skeleton {skel.GetPath()} must have a single root joint")
    bind = skel.GetBindTransformsAttr().Get()
    rest = skel.GetRestTransformsAttr().Get()
    if bind is None or len(bind) != len(joints) or rest is None or len(rest) != len(joints):
        raise InputError(
            f"{source}: skeleton {skel.GetPath()} needs bindTransforms and restTransforms "
            "for every joint"
        )
    rest_local = back.local_frames(np_matrices(rest))
    rest_local[parents < 0] = back.frames(np_matrices(rest)[parents < 0])
    names = tuple(j.rsplit("/", 1)[-1] for j in joints)
    if len(set(names)) != len(names):
        names = tuple(joints)
    return Skeleton(names, parents, back.frames(np_matrices(bind)), rest_local)


def _mesh(prim: Usd.Prim, skinning: UsdSkel.SkinningQuery, back: WorldConversion, source: str):
    geom = UsdGeom.Mesh(prim)
    counts = np.array(geom.GetFaceVertexCountsAttr().Get() or [], np.int64)
    indices = np.array(geom.GetFaceVertexIndicesAttr().Get() or [], np.int32)
    if counts.size == 0 or np.any(counts != 3):
        raise InputError(f"{source}: mesh {prim.GetPath()} must be made of triangles only")
    points = np.array(geom.GetPointsAttr().Get(), np.float64)
    geom_bind = np.array(skinning.GetGeomBindTransform(), np.float64).T
    points = points @ geom_bind[:3, :3].T + geom_bind[:3, 3]
    normals = geom.GetNormalsAttr().Get()
    if normals is not None and geom.GetNormalsInterpolation() in ("vertex", "varying"):
        n = np.array(normals, np.float64) @ np.linalg.inv(geom_bind[:3, :3])
    else:
        n = vertex_normals(points, indices.reshape(-1, 3))
    n = back.vectors(n)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    uvs = None
    st = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
    if st and st.HasValue():
        if st.GetInterpolation() not in ("vertex", "varying"):
            raise InputError(
                f"{source}: primvars:st of {prim.GetPath()} is {st.GetInterpolation()}; "
                "only per-vertex UVs are supported"
            )
        uvs = np.array(st.ComputeFlattened(), np.float32)
    labels = prim.GetAttribute("wakeup:partLabels")
    part_labels = np.array(labels.Get(), np.int16) if labels and labels.HasValue() else None
    return Mesh(
        points=back.points(points).astype(np.float32),
        faces=indices.reshape(-1, 3),
        normals=n.astype(np.float32),
        uvs=uvs,
        part_labels=part_labels,
    )


def _skin(
    skinning: UsdSkel.SkinningQuery,
    skel: UsdSkel.Skeleton,
    skeleton: Skeleton,
    vertices: int,
    source: str,
) -> Skin:
    k = skinning.GetNumInfluencesPerComponent()
    result = skinning.ComputeJointInfluences()
    if not result or k <= 0:
        raise InputError(f"{source}: {skinning.GetPrim().GetPath()} has no joint influences")
    idx = np.array(result[0], np.int64).reshape(-1, k)
    w = np.array(result[1], np.float64).reshape(-1, k)
    if len(idx) == 1 and vertices > 1:  # constant interpolation
        idx, w = np.repeat(idx, vertices, 0), np.repeat(w, vertices, 0)
    if len(idx) != vertices:
        raise InputError(f"{source}: {len(idx)} influence rows for {vertices} points")
    local = skinning.GetJointOrder()
    if local:  # mesh-local joint order -> skeleton order
        order = [str(j) for j in skel.GetJointsAttr().Get()]
        try:
            remap = np.array([order.index(str(j)) for j in local])
        except ValueError as exc:
            raise InputError(f"{source}: mesh skel:joints names an unknown joint") from exc
        idx = remap[idx]
    if idx.min() < 0 or idx.max() >= len(skeleton.names):
        raise InputError(f"{source}: joint indices out of range")
    order = np.argsort(-w, axis=1, kind="stable")
    idx = np.take_along_axis(idx, order, 1)
    w = np.take_along_axis(w, order, 1)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-30)
    return Skin(idx.astype(np.int32), w.astype(np.float32))


def _material(prim: Usd.Prim) -> Material:
    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not mat:
        return Material()
    surface = mat.ComputeSurfaceSource()[0]
    if not surface or surface.GetIdAttr().Get() != "UsdPreviewSurface":
        return Material(name=mat.GetPrim().GetName())

    def value(name, default):
        inp = surface.GetInput(name)
        v = inp.Get() if inp else None
        return default if v is None else v

    def texture(name):
        inp = surface.GetInput(name)
        if not inp or not inp.HasConnectedSource():
            return None
        src = inp.GetConnectedSources()[0][0].source
        tex = UsdShade.Shader(src.GetPrim())
        if tex.GetIdAttr().Get() != "UsdUVTexture":
            return None
        asset = tex.GetInput("file").Get()
        return _read_image(asset.resolvedPath, str(asset.path)) if asset else None

    color = value("diffuseColor", (0.8, 0.8, 0.8))
    return Material(
        name=mat.GetPrim().GetName(),
        base_color=tuple(float(c) for c in color),
        base_color_texture=texture("diffuseColor"),
        normal_texture=texture("normal"),
        roughness=float(value("roughness", 0.5)),
        metallic=float(value("metallic", 0.0)),
    )


def _read_image(resolved: str, authored: str) -> np.ndarray:
    if not resolved:
        raise InputError(f"texture {authored} cannot be found")
    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
    if asset is None:
        raise InputError(f"texture {authored} cannot be opened")
    img = cv2.imdecode(np.frombuffer(asset.GetBuffer(), np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"texture {authored} is not an image OpenCV can decode")
    if img.dtype != np.uint8:
        img = (img / np.iinfo(img.dtype).max * 255 + 0.5).astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    code = cv2.COLOR_BGRA2RGBA if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return cv2.cvtColor(img, code)


def _clip(
    anim: UsdSkel.Animation, skeleton: Skeleton, back: WorldConversion, tcps: float, source: str
) -> Clip:
    prim = anim.GetPrim()
    joints = [str(j) for j in anim.GetJointsAttr().Get() or []]
    paths = list(skeleton.paths)
    if joints != paths and not set(joints) <= set(paths):
        raise InputError(f"{source}: animation {prim.GetPath()} names joints not in the skeleton")
    cols = [paths.index(j) for j in joints]
    times = sorted(
        set(anim.GetRotationsAttr().GetTimeSamples())
        | set(anim.GetTranslationsAttr().GetTimeSamples())
    )
    if not times:
        times = [Usd.TimeCode.Default()]
    fps = float(prim.GetCustomDataByKey("wakeup:fps") or 0.0)
    if fps <= 0:
        fps = tcps / (times[1] - times[0]) if len(times) > 1 else tcps
    rest_q = Rotation.from_matrix(skeleton.rest_local[:, :3, :3]).as_quat(scalar_first=True)
    rest_t = skeleton.rest_local[:, :3, 3]
    n, j = len(times), len(paths)
    q = np.repeat(rest_q[None], n, 0)
    t = np.repeat(rest_t[None], n, 0)
    s = np.ones((n, j, 3))
    for f, time in enumerate(times):
        r = anim.GetRotationsAttr().Get(time)
        if r is not None:
            xyzw = np.array(r, np.float64).reshape(-1, 4)
            q[f, cols] = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
        tr = anim.GetTranslationsAttr().Get(time)
        if tr is not None:
            t[f, cols] = back.scale * np.array(tr, np.float64).reshape(-1, 3)
        sc = anim.GetScalesAttr().Get(time)
        if sc is not None:
            s[f, cols] = np.array(sc, np.float64).reshape(-1, 3)
    roots = np.asarray(skeleton.parents) < 0
    if not np.allclose(back.rotation, np.eye(3)):
        root_cols = np.flatnonzero(roots & np.isin(np.arange(j), cols))
        rb = Rotation.from_matrix(back.rotation)
        for c in root_cols:
            q[:, c] = (rb * Rotation.from_quat(q[:, c], scalar_first=True)).as_quat(
                scalar_first=True
            )
            t[:, c] = t[:, c] @ back.rotation.T
    return Clip(
        name=str(prim.GetCustomDataByKey("wakeup:clipName") or prim.GetName()),
        fps=fps,
        rotations=q.astype(np.float32),
        translations=t.astype(np.float32),
        scales=None if np.allclose(s, 1.0) else s.astype(np.float32),
        loop=bool(prim.GetCustomDataByKey("wakeup:loop")),
    )


def _provenance(stage: Usd.Stage) -> Provenance | None:
    data = stage.GetRootLayer().customLayerData.get("wakeup")
    if not data:
        return None
    try:
        options = json.loads(data.get("options", "{}"))
    except ValueError:
        options = {}
    return Provenance(
        tool_version=str(data.get("toolVersion", "")),
        input_sha256=data.get("inputSha256"),
        options=options,
    )
