"""Build the validator's fixture corpus under tests/fixtures/validate/.

From one small, good skinned UsdSkel character (authored here directly with the pxr API, so
the validator does not depend on the project's own writer) this makes:

* ``good/``: the good asset as .usda (folder with its texture) and as .usdz, plus a good .glb;
  each passes every shipped profile;
* ``rules/<rule id>/``: for every rule, one small asset that breaks that rule and no other;
* ``malformed/``: files that must give a report, never a crash or a hang (truncated usdc,
  random bytes named .usda, deflated usdz, usdz with ``../`` or absolute entries, huge joint
  counts, NaN points, references outside the package or to /etc/passwd).

Run: ``uv run python tools/make_validate_fixtures.py`` (deterministic: same bytes every run).
"""

from __future__ import annotations

import json
import shutil
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "fixtures" / "validate"

JOINTS = ("root", "root/hips", "root/hips/spine", "root/hips/spine/head")
JOINT_Y = (0.0, 0.9, 1.2, 1.6)  # world height of each joint (all on the y axis)
TEXTURE = "textures/skin.png"


# --------------------------------------------------------------------------------------------
# small helpers


def _png(width: int, height: int, seed: int = 0) -> bytes:
    """A tiny deterministic RGB PNG written by hand (zlib), so bytes never depend on a codec.
    Small images get noise, big ones a gradient (so they compress to a few bytes)."""
    if width * height <= 4096:
        rng = np.random.default_rng(seed)
        pix = rng.integers(0, 255, size=(height, width, 3), dtype=np.uint8)
    else:
        ramp = (np.arange(width) * 255 // max(1, width - 1)).astype(np.uint8)
        pix = np.repeat(np.repeat(ramp[None, :, None], height, 0), 3, 2)
    raw = b"".join(b"\x00" + pix[y].tobytes() for y in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


def _translate(y: float) -> Gf.Matrix4d:
    return Gf.Matrix4d().SetTranslate(Gf.Vec3d(0.0, y, 0.0))


def _tube(rings: int = 3, sides: int = 4, radius: float = 0.2, height: float = 1.8):
    """An open cylinder along +y: points (V,3), counts, indices, normals (V,3), uv (V,2).
    Small enough that no array of the good asset is longer than 64 values (the text-layer
    limit of `stage.text_layer_size`), so the good .usda passes it."""
    ang = np.arange(sides) * (2 * np.pi / sides)
    ys = np.linspace(0.0, height, rings)
    px = np.tile(np.cos(ang) * radius, rings)
    pz = np.tile(np.sin(ang) * radius, rings)
    py = np.repeat(ys, sides)
    points = np.stack([px, py, pz], 1).astype(np.float32)
    normals = np.stack(
        [np.cos(np.tile(ang, rings)), np.zeros(rings * sides), np.sin(np.tile(ang, rings))], 1
    ).astype(np.float32)
    uv = np.stack([np.tile(np.arange(sides) / sides, rings), np.repeat(ys / height, sides)], 1)
    faces = []
    for r in range(rings - 1):
        for s in range(sides):
            a, b = r * sides + s, r * sides + (s + 1) % sides
            c, d = a + sides, b + sides
            # outward-facing winding for a right-handed, counter-clockwise convention
            faces += [(a, c, b), (b, c, d)]
    indices = np.asarray(faces, np.int32).reshape(-1)
    counts = np.full(len(faces), 3, np.int32)
    return points, counts, indices, normals, uv.astype(np.float32)


def _skin(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two influences per vertex from the two nearest joints along y, sorted, summing to 1."""
    jy = np.asarray(JOINT_Y)
    d = np.abs(points[:, 1:2] - jy[None, :]) + 1e-3
    order = np.argsort(d, axis=1, kind="stable")[:, :2]
    w = 1.0 / np.take_along_axis(d, order, 1)
    w = (w / w.sum(1, keepdims=True)).astype(np.float32)
    # sort by weight, descending, and renormalise in float32
    o2 = np.argsort(-w, axis=1, kind="stable")
    w = np.take_along_axis(w, o2, 1)
    idx = np.take_along_axis(order, o2, 1).astype(np.int32)
    w[:, 0] = 1.0 - w[:, 1]
    return idx, w


# --------------------------------------------------------------------------------------------
# the good asset


def good_stage() -> Usd.Stage:
    """A small skinned UsdSkel character that follows every rule of every shipped profile."""
    stage = Usd.Stage.CreateInMemory("character.usda")
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(30)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(2)

    root = UsdSkel.Root.Define(stage, "/Character")
    stage.SetDefaultPrim(root.GetPrim())
    model = Usd.ModelAPI(root.GetPrim())
    model.SetKind(Kind.Tokens.component)
    model.SetAssetName("Character")
    model.SetAssetIdentifier(Sdf.AssetPath("./character.usda"))
    model.SetAssetVersion("1")
    UsdSkel.BindingAPI.Apply(root.GetPrim())

    skel = UsdSkel.Skeleton.Define(stage, "/Character/Skel")
    UsdSkel.BindingAPI.Apply(skel.GetPrim())
    skel.CreateJointsAttr(Vt.TokenArray(JOINTS))
    world = [_translate(y) for y in JOINT_Y]
    local = [world[0]] + [_translate(JOINT_Y[i] - JOINT_Y[i - 1]) for i in range(1, len(JOINTS))]
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(world))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(local))

    anim = UsdSkel.Animation.Define(stage, "/Character/Anim")
    anim.CreateJointsAttr(Vt.TokenArray(JOINTS))
    tr = anim.CreateTranslationsAttr()
    ro = anim.CreateRotationsAttr()
    sc = anim.CreateScalesAttr()
    for t in range(3):
        tr.Set(Vt.Vec3fArray([Gf.Vec3f(m.ExtractTranslation()) for m in local]), t)
        angle = 10.0 * t
        q = Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), angle).GetQuat())
        ro.Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), Gf.Quatf(1, 0, 0, 0), q, q]), t)
        sc.Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(JOINTS)), t)
    UsdSkel.BindingAPI(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    points, counts, indices, normals, uv = _tube()
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Body")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(normals))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    lo, hi = points.min(0), points.max(0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set(Vt.Vec2fArray.FromNumpy(uv))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    idx, w = _skin(points)
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray.FromNumpy(idx.reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray.FromNumpy(w.reshape(-1)))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))

    UsdGeom.Scope.Define(stage, "/Character/Looks")
    mat = UsdShade.Material.Define(stage, "/Character/Looks/Skin")
    surf = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    reader = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/StReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, "/Character/Looks/Skin/Albedo")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./" + TEXTURE))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.ConnectableAPI(), "rgb"
    )
    surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    return stage


def write_folder(
    stage: Usd.Stage, folder: Path, name: str = "asset.usda", texture: bytes | None = None
) -> Path:
    """Write `stage`'s root layer into `folder` with its texture beside it; return the layer."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "textures").mkdir(exist_ok=True)
    (folder / TEXTURE).write_bytes(texture if texture is not None else _png(8, 8))
    path = folder / name
    stage.GetRootLayer().Export(str(path))
    return path


def write_usdz(stage: Usd.Stage, path: Path, texture: bytes | None = None) -> Path:
    """Package `stage` (usdc root + texture) as an ARKit-style usdz with the real packager."""
    tmp = path.parent / f".{path.stem}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    layer = write_folder(stage, tmp, path.stem + ".usdc", texture)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    ok = UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(layer)), str(path))
    shutil.rmtree(tmp, ignore_errors=True)
    if not ok:
        raise RuntimeError(f"packaging {path} failed")
    return path


# --------------------------------------------------------------------------------------------
# a good skinned GLB (pygltflib), for the glTF rules


def good_gltf(
    n_joints: int = 4,
    influences: int = 2,
    bad_bounds: bool = False,
    joint_names: tuple[str, ...] = (),
    animation_names: tuple[str, ...] = ("wave",),
):
    """A skinned, textured, animated GLB of the same tube; returns a pygltflib.GLTF2.
    `joint_names` renames the first joints; each of `animation_names` is the same clip."""
    import pygltflib as g

    points, _counts, indices, normals, uv = _tube()
    idx2, w2 = _skin(points)
    k = max(4, influences)
    sets = (influences + 3) // 4
    joints = np.zeros((len(points), 4 * sets), np.uint16)
    weights = np.zeros((len(points), 4 * sets), np.float32)
    if influences <= 2:
        joints[:, :2], weights[:, :2] = idx2, w2
    else:  # the skin in the first set; the extra slots (a second JOINTS/WEIGHTS set) are
        # authored but unused (zero weights on joint 0), as some exporters write them
        joints[:, :2], weights[:, :2] = idx2, w2
    del k
    jy = list(JOINT_Y) + [JOINT_Y[-1]] * (n_joints - len(JOINT_Y))
    ibm = np.stack([np.linalg.inv(np.array(_translate(y)).T) for y in jy[:n_joints]])
    ibm = ibm.transpose(0, 2, 1).astype(np.float32)  # glTF stores column-major
    times = np.array([0.0, 1 / 30, 2 / 30], np.float32)
    rot = np.zeros((3, 4), np.float32)
    for t in range(3):
        a = np.radians(10.0 * t) / 2
        rot[t] = (0, 0, np.sin(a), np.cos(a))  # glTF quaternions are (x, y, z, w)

    blobs, views, accessors = [], [], []

    def add(data: np.ndarray, ctype: int, atype: str, target=None, minmax=False) -> int:
        raw = data.tobytes()
        offset = sum(len(b) for b in blobs)
        blobs.append(raw + b"\x00" * ((-len(raw)) % 4))
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(raw), target=target))
        acc = g.Accessor(
            bufferView=len(views) - 1, componentType=ctype, count=len(data), type=atype
        )
        if minmax:
            flat = data.reshape(len(data), -1)
            acc.min = [float(x) for x in flat.min(0)]
            acc.max = [
                float(x) + (1.0 if bad_bounds and atype == g.VEC3 else 0.0) for x in flat.max(0)
            ]
        accessors.append(acc)
        return len(accessors) - 1

    pos = add(points, g.FLOAT, g.VEC3, g.ARRAY_BUFFER, minmax=True)
    nor = add(normals, g.FLOAT, g.VEC3, g.ARRAY_BUFFER)
    tex = add(uv, g.FLOAT, g.VEC2, g.ARRAY_BUFFER)
    attrs = g.Attributes(POSITION=pos, NORMAL=nor, TEXCOORD_0=tex)
    for sset in range(sets):
        setattr(
            attrs,
            f"JOINTS_{sset}",
            add(
                np.ascontiguousarray(joints[:, 4 * sset : 4 * sset + 4]),
                g.UNSIGNED_SHORT,
                g.VEC4,
                g.ARRAY_BUFFER,
            ),
        )
        setattr(
            attrs,
            f"WEIGHTS_{sset}",
            add(
                np.ascontiguousarray(weights[:, 4 * sset : 4 * sset + 4]),
                g.FLOAT,
                g.VEC4,
                g.ARRAY_BUFFER,
            ),
        )
    ind = add(indices.astype(np.uint16), g.UNSIGNED_SHORT, g.SCALAR, g.ELEMENT_ARRAY_BUFFER)
    inv = add(ibm.reshape(n_joints, 16), g.FLOAT, g.MAT4)
    tin = add(times, g.FLOAT, g.SCALAR, minmax=True)
    tout = add(rot, g.FLOAT, g.VEC4)
    png = _png(8, 8)
    offset = sum(len(b) for b in blobs)
    blobs.append(png + b"\x00" * ((-len(png)) % 4))
    views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(png)))
    img_view = len(views) - 1

    nodes = [g.Node(name="Body", mesh=0, skin=0)]
    joint_nodes = []
    for j in range(n_joints):
        parent_y = 0.0 if j == 0 else jy[min(j - 1, len(jy) - 1)]
        y = jy[j] if j < 4 else jy[3]
        name = joint_names[j] if j < len(joint_names) else f"joint{j}"
        node = g.Node(name=name, translation=[0.0, float(y - parent_y), 0.0])
        nodes.append(node)
        joint_nodes.append(len(nodes) - 1)
    for j in range(1, n_joints):  # chain for the first 4, then children of the last
        parent = joint_nodes[min(j - 1, 3 - 1)] if j >= 4 else joint_nodes[j - 1]
        nodes[parent].children = [*(nodes[parent].children or []), joint_nodes[j]]
    if n_joints > 4:  # extra joints hang off joint2 with a zero offset to joint3's height
        for j in range(4, n_joints):
            nodes[joint_nodes[j]].translation = [0.0, float(jy[3] - jy[2]), 0.0]
    gl = g.GLTF2(
        asset=g.Asset(version="2.0", generator="wakeup make_validate_fixtures"),
        scene=0,
        scenes=[g.Scene(nodes=[0, joint_nodes[0]])],
        nodes=nodes,
        meshes=[
            g.Mesh(name="Body", primitives=[g.Primitive(attributes=attrs, indices=ind, material=0)])
        ],
        skins=[g.Skin(joints=joint_nodes, inverseBindMatrices=inv, skeleton=joint_nodes[0])],
        materials=[
            g.Material(
                name="Skin",
                pbrMetallicRoughness=g.PbrMetallicRoughness(
                    baseColorTexture=g.TextureInfo(index=0), metallicFactor=0.0, roughnessFactor=0.8
                ),
            )
        ],
        textures=[g.Texture(source=0, sampler=0)],
        samplers=[g.Sampler()],
        images=[g.Image(bufferView=img_view, mimeType="image/png")],
        animations=[
            g.Animation(
                name=name,
                samplers=[g.AnimationSampler(input=tin, output=tout)],
                channels=[
                    g.AnimationChannel(
                        sampler=0,
                        target=g.AnimationChannelTarget(node=joint_nodes[2], path="rotation"),
                    )
                ],
            )
            for name in animation_names
        ],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=sum(len(b) for b in blobs))],
    )
    gl.set_binary_blob(b"".join(blobs))
    return gl


def write_glb(gl, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"".join(gl.save_to_bytes()))
    return path


# --------------------------------------------------------------------------------------------
# one fixture per rule: a mutation of the good asset that breaks that rule only


def _body(s):
    return UsdGeom.Mesh(s.GetPrimAtPath("/Character/Body"))


def _skel(s):
    return UsdSkel.Skeleton(s.GetPrimAtPath("/Character/Skel"))


def _anim(s):
    return UsdSkel.Animation(s.GetPrimAtPath("/Character/Anim"))


def _weights(s):
    api = UsdSkel.BindingAPI(_body(s).GetPrim())
    k = api.GetJointIndicesPrimvar().GetElementSize()
    idx = np.asarray(api.GetJointIndicesPrimvar().Get()).reshape(-1, k)
    w = np.asarray(api.GetJointWeightsPrimvar().Get()).reshape(-1, k)
    return api, idx.copy(), w.copy()


def _set_weights(api, idx, w):
    k = idx.shape[1]
    ip, wp = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
    ip.Set(Vt.IntArray.FromNumpy(np.ascontiguousarray(idx.reshape(-1), np.int32)))
    wp.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(w.reshape(-1), np.float32)))
    ip.SetElementSize(k)
    wp.SetElementSize(k)


def _set_skeleton(s, joints, world, local=None, anim_joints=None):
    """Replace the skeleton's joints and matrices (and the animation's joint list/values)."""
    sk = _skel(s)
    sk.GetJointsAttr().Set(Vt.TokenArray(joints))
    sk.GetBindTransformsAttr().Set(Vt.Matrix4dArray(world))
    if local is not None:
        sk.GetRestTransformsAttr().Set(Vt.Matrix4dArray(local))


def m_no_up_axis(s):
    s.GetRootLayer().pseudoRoot.ClearInfo("upAxis")


def m_z_up(s):
    UsdGeom.SetStageUpAxis(s, UsdGeom.Tokens.z)


def m_mpu(s):
    UsdGeom.SetStageMetersPerUnit(s, 0.1)


def m_no_default_prim(s):
    s.GetRootLayer().ClearDefaultPrim()


def m_no_kind(s):
    Usd.ModelAPI(s.GetPrimAtPath("/Character")).SetKind("")
    s.GetPrimAtPath("/Character").ClearMetadata("kind")


def m_no_asset_info(s):
    s.GetPrimAtPath("/Character").ClearMetadata("assetInfo")


def m_no_tcps(s):
    s.GetRootLayer().ClearTimeCodesPerSecond()


def m_nan_point(s):
    p = np.asarray(_body(s).GetPointsAttr().Get()).copy()
    p[5, 0] = np.nan
    _body(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p))


def m_bad_topology(s):
    ind = np.asarray(_body(s).GetFaceVertexIndicesAttr().Get()).copy()
    ind[7] = 999
    _body(s).GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(ind))


def m_no_extent(s):
    _body(s).GetExtentAttr().Clear()


def m_bad_normals(s):
    n = np.asarray(_body(s).GetNormalsAttr().Get()) * 2.0
    _body(s).GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(n.astype(np.float32)))


def m_bad_primvar(s):
    pv = UsdGeom.PrimvarsAPI(_body(s)).CreatePrimvar(
        "displayOpacity", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex
    )
    pv.Set(Vt.FloatArray([1.0, 1.0, 1.0]))


def m_no_st(s):
    UsdGeom.PrimvarsAPI(_body(s)).RemovePrimvar("st")


def m_subdiv(s):
    _body(s).GetSubdivisionSchemeAttr().Clear()


def m_many_vertices(s):
    """A second, plain mesh with 65,600 integer-valued points (crate compresses them)."""
    n = 65600
    i = np.arange(n)
    pts = np.stack([i % 256, i // 256, np.zeros(n)], 1).astype(np.float32) * 0.001
    pts = np.round(pts * 1000) / 1000
    m = UsdGeom.Mesh.Define(s, "/Character/Cloud")
    m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    m.CreateFaceVertexCountsAttr(Vt.IntArray([3]))
    m.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 256]))
    m.CreateSubdivisionSchemeAttr("none")
    m.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 1)]))  # one for its one face
    m.SetNormalsInterpolation(UsdGeom.Tokens.uniform)
    m.CreateExtentAttr(
        Vt.Vec3fArray([Gf.Vec3f(*map(float, pts.min(0))), Gf.Vec3f(*map(float, pts.max(0)))])
    )
    mat = UsdShade.Material.Define(s, "/Character/Looks/Plain")
    surf = UsdShade.Shader.Define(s, "/Character/Looks/Plain/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(mat)


def m_unbound(s):
    _body(s).GetPrim().RemoveProperty("material:binding")
    _body(s).GetPrim().RemoveAPI(UsdShade.MaterialBindingAPI)


def m_no_preview_surface(s):
    mat = UsdShade.Material(s.GetPrimAtPath("/Character/Looks/Skin"))
    mat.GetSurfaceOutput().ClearSources()


def m_texture_path(new: str):
    def f(s):
        tex = s.GetPrimAtPath("/Character/Looks/Skin/Albedo")
        tex.GetAttribute("inputs:file").Set(Sdf.AssetPath(new))

    return f


def m_stray_shader(s):
    mat = UsdShade.Material.Define(s, "/Character/Looks/Custom")
    sh = UsdShade.Shader.Define(s, "/Character/Looks/Custom/Surface")
    sh.CreateIdAttr("SphereLight")  # a node Sdr knows (a UsdLux light), not a RealityKit one
    sh.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")


def m_curves(s):
    """A light: Unity imports it, RealityKit does not (not in the ARKit prim types)."""
    from pxr import UsdLux

    UsdLux.DistantLight.Define(s, "/Character/Sun")


def m_skel_outside(s):
    """Skeleton moved out of the SkelRoot (binding kept; clip bound from the SkelRoot)."""
    Sdf.CopySpec(s.GetRootLayer(), "/Character/Skel", s.GetRootLayer(), "/Rig")
    s.RemovePrim("/Character/Skel")
    rig = s.GetPrimAtPath("/Rig")
    rig.RemoveAPI(UsdSkel.BindingAPI)
    rig.RemoveProperty("skel:animationSource")
    UsdSkel.BindingAPI(s.GetPrimAtPath("/Character")).CreateAnimationSourceRel().SetTargets(
        ["/Character/Anim"]
    )
    UsdSkel.BindingAPI(_body(s).GetPrim()).GetSkeletonRel().SetTargets(["/Rig"])


def m_small_root_extent(s):
    root = UsdGeom.Boundable(s.GetPrimAtPath("/Character"))
    attr = root.CreateExtentAttr()
    for t in range(3):  # sampled at every animated time, but too small
        attr.Set(Vt.Vec3fArray([Gf.Vec3f(-0.1, 0.0, -0.1), Gf.Vec3f(0.1, 1.0, 0.1)]), t)


def m_static_root_extent(s):
    root = UsdGeom.Boundable(s.GetPrimAtPath("/Character"))
    box = UsdGeom.Boundable.ComputeExtentFromPlugins(root, Usd.TimeCode.Default())
    root.CreateExtentAttr(box)  # right at rest, never sampled while the clip moves


def m_no_normals(s):
    _body(s).GetNormalsAttr().Clear()


def m_bowtie(s):
    body = _body(s)
    counts = list(body.GetFaceVertexCountsAttr().Get())
    indices = list(body.GetFaceVertexIndicesAttr().Get())
    body.GetFaceVertexCountsAttr().Set(Vt.IntArray([*counts, 3]))
    body.GetFaceVertexIndicesAttr().Set(Vt.IntArray([*indices, *indices[:3]]))  # face 0 twice


def m_text_bulk(s):
    attr = s.GetPrimAtPath("/Character").CreateAttribute(
        "userProperties:samples", Sdf.ValueTypeNames.FloatArray
    )
    attr.Set(Vt.FloatArray([0.5] * 100))  # 100 floats in a text layer


def m_sphere(s):
    sp = UsdGeom.Sphere.Define(s, "/Character/Bead")
    sp.CreateRadiusAttr(0.02)
    sp.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-0.02), Gf.Vec3f(0.02)]))


def m_long_clip(s):
    anim = _anim(s)
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        attr.Set(attr.Get(2), 330)  # 11 s at 30 fps
    s.SetEndTimeCode(330)


def r_udim(folder: Path) -> Path:
    s = good_stage()
    m_texture_path("./textures/skin.<UDIM>.png")(s)
    path = write_folder(s, folder)
    (folder / TEXTURE).rename(folder / "textures" / "skin.1001.png")
    return path


def r_truncated_glb(folder: Path) -> Path:
    """The good GLB cut short: its header promises more bytes than the file holds."""
    path = write_glb(good_gltf(), folder / "asset.glb")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def m_dup_joint(s):
    joints = list(JOINTS)
    joints[3] = joints[2]
    _skel(s).GetJointsAttr().Set(Vt.TokenArray(joints))
    _anim(s).GetJointsAttr().Set(Vt.TokenArray(joints))


def m_misordered(s):
    order = [1, 0, 2, 3]  # hips before root
    joints = [JOINTS[i] for i in order]
    world = list(_skel(s).GetBindTransformsAttr().Get())
    local = list(_skel(s).GetRestTransformsAttr().Get())
    _set_skeleton(s, joints, [world[i] for i in order], [local[i] for i in order])
    api, idx, w = _weights(s)
    inverse = np.argsort(order)
    _set_weights(api, inverse[idx], w)


def m_short_bind(s):
    _skel(s).GetBindTransformsAttr().Set(
        Vt.Matrix4dArray(list(_skel(s).GetBindTransformsAttr().Get())[:3])
    )


def m_no_rest(s):
    _skel(s).GetRestTransformsAttr().Clear()


def m_mirror(s):
    world = list(_skel(s).GetBindTransformsAttr().Get())
    local = list(_skel(s).GetRestTransformsAttr().Get())
    mirror = Gf.Matrix4d().SetScale(Gf.Vec3d(-1, 1, 1))
    world[3] = mirror * world[3]
    local[3] = world[3] * world[2].GetInverse()
    _set_skeleton(s, list(JOINTS), world, local)


def m_bad_binding(s):
    UsdSkel.BindingAPI(_body(s).GetPrim()).GetSkeletonRel().SetTargets(["/Character/Looks"])


def m_facevarying_weights(s):
    UsdSkel.BindingAPI(_body(s).GetPrim()).GetJointWeightsPrimvar().SetInterpolation("faceVarying")


def m_oob_index(s):
    api, idx, w = _weights(s)
    idx[3, 1] = 7
    _set_weights(api, idx, w)


def m_unnormalized(s):
    api, idx, w = _weights(s)
    w[4] *= 0.5
    _set_weights(api, idx, w)


def m_unsorted(s):
    api, idx, w = _weights(s)
    _set_weights(api, idx[:, ::-1], w[:, ::-1])


def m_negative(s):
    api, idx, w = _weights(s)
    w[2] = (1.25, -0.25)
    _set_weights(api, idx, w)


def m_five_influences(s):
    api, idx, w = _weights(s)
    pad = np.zeros((len(w), 3))
    _set_weights(api, np.concatenate([idx, pad.astype(int)], 1), np.concatenate([w, pad], 1))


def m_no_geom_bind(s):
    UsdSkel.BindingAPI(_body(s).GetPrim()).GetGeomBindTransformAttr().Clear()


def m_many_joints(s):
    n = 257
    joints = list(JOINTS) + [f"root/extra{i:03d}" for i in range(n - len(JOINTS))]
    world = list(_skel(s).GetBindTransformsAttr().Get()) + [Gf.Matrix4d(1.0)] * (n - 4)
    local = list(_skel(s).GetRestTransformsAttr().Get()) + [Gf.Matrix4d(1.0)] * (n - 4)
    _set_skeleton(s, joints, world, local)


def m_anim_prefix(s):
    _anim(s).GetJointsAttr().Set(Vt.TokenArray(["Armature/" + j for j in JOINTS]))


def m_no_scales(s):
    _anim(s).GetScalesAttr().Clear()


def m_short_sample(s):
    tr = _anim(s).GetTranslationsAttr()
    tr.Set(Vt.Vec3fArray(list(tr.Get(1))[:3]), 1)


def m_bad_anim_source(s):
    UsdSkel.BindingAPI(_skel(s).GetPrim()).GetAnimationSourceRel().SetTargets(["/Character/Body"])


def m_second_skeleton(s):
    Sdf.CopySpec(s.GetRootLayer(), "/Character/Skel", s.GetRootLayer(), "/Character/Skel2")
    s.GetPrimAtPath("/Character/Skel2").RemoveProperty("skel:animationSource")


def m_second_anim(s):
    Sdf.CopySpec(s.GetRootLayer(), "/Character/Anim", s.GetRootLayer(), "/Character/Anim2")


def m_blendshape(s):
    bs = UsdSkel.BlendShape.Define(s, "/Character/Body/Smile")
    bs.CreateOffsetsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0.01, 0)]))
    bs.CreatePointIndicesAttr(Vt.IntArray([0]))


def m_two_roots(s):
    joints = [*JOINTS, "prop"]
    world = [*_skel(s).GetBindTransformsAttr().Get(), Gf.Matrix4d(1.0)]
    local = [*_skel(s).GetRestTransformsAttr().Get(), Gf.Matrix4d(1.0)]
    _set_skeleton(s, joints, world, local)


def m_rest_differs(s):
    local = list(_skel(s).GetRestTransformsAttr().Get())
    local[2] = _translate(0.4)
    _skel(s).GetRestTransformsAttr().Set(Vt.Matrix4dArray(local))


def m_leaf_dup(s):
    joints = ["root", "root/hips", "root/hips/spine", "root/hips/spine/hips"]
    _skel(s).GetJointsAttr().Set(Vt.TokenArray(joints))
    _anim(s).GetJointsAttr().Set(Vt.TokenArray(joints))


def m_inherited_binding(s):
    body = _body(s).GetPrim()
    body.RemoveProperty("skel:skeleton")
    UsdSkel.BindingAPI(s.GetPrimAtPath("/Character")).CreateSkeletonRel().SetTargets(
        ["/Character/Skel"]
    )


# pxr.UsdValidation validators ----------------------------------------------------------------


def m_nested_gprim(s):
    pts = UsdGeom.Points.Define(s, "/Character/Body/Freckles")
    pts.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(0.2, 1.5, 0.0)]))
    pts.CreateWidthsAttr(Vt.FloatArray([0.01]))
    pts.CreateExtentAttr(
        Vt.Vec3fArray([Gf.Vec3f(0.195, 1.495, -0.005), Gf.Vec3f(0.205, 1.505, 0.005)])
    )


def _faces(s) -> int:
    return len(_body(s).GetFaceVertexCountsAttr().Get())


def m_subset_family(s):
    sub = UsdGeom.Subset.Define(s, "/Character/Body/Front")
    sub.CreateElementTypeAttr("face")
    sub.CreateIndicesAttr(Vt.IntArray([0, 1, 2]))
    sub.CreateFamilyNameAttr("parts")
    UsdGeom.Subset.SetFamilyType(_body(s), "parts", UsdGeom.Tokens.partition)


def m_subset_parent(s):
    s.DefinePrim("/Character/Group")
    sub = UsdGeom.Subset.Define(s, "/Character/Group/Orphan")
    sub.CreateElementTypeAttr("face")
    sub.CreateIndicesAttr(Vt.IntArray([0]))
    sub.CreateFamilyNameAttr("parts")


def m_subset_bind_name(s):
    sub = UsdGeom.Subset.Define(s, "/Character/Body/Head")
    sub.CreateElementTypeAttr("face")
    sub.CreateIndicesAttr(Vt.IntArray([0, 1]))  # no familyName
    UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(
        UsdShade.Material(s.GetPrimAtPath("/Character/Looks/Skin"))
    )


def m_subset_bind_family(s):
    sub = UsdGeom.Subset.Define(s, "/Character/Body/Head")
    sub.CreateElementTypeAttr("face")
    sub.CreateIndicesAttr(Vt.IntArray([0, 1]))
    sub.CreateFamilyNameAttr("materialBind")
    UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(
        UsdShade.Material(s.GetPrimAtPath("/Character/Looks/Skin"))
    )
    UsdGeom.Subset.SetFamilyType(_body(s), "materialBind", UsdGeom.Tokens.unrestricted)


def m_shader_in_shader(s):
    sh = UsdShade.Shader.Define(s, "/Character/Looks/Skin/Surface/Inner")
    sh.CreateIdAttr("UsdPrimvarReader_float2")
    sh.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")


def m_material_in_material(s):
    UsdShade.Material.Define(s, "/Character/Looks/Skin/Nested")


def m_binding_without_api(s):
    body = _body(s).GetPrim()
    body.RemoveAPI(UsdShade.MaterialBindingAPI)


def m_binding_attribute(s):
    _body(s).GetPrim().CreateAttribute("material:binding:preview", Sdf.ValueTypeNames.Token).Set(
        "x"
    )


def m_bad_collection_binding(s):
    root = s.GetPrimAtPath("/Character")
    UsdShade.MaterialBindingAPI.Apply(root)
    rel = root.CreateRelationship("material:binding:collection:skin")
    rel.SetTargets(["/Character/Looks/Skin"])  # needs (collection, material) target pair


def m_normal_map_srgb(s):
    surf = UsdShade.Shader(s.GetPrimAtPath("/Character/Looks/Skin/Surface"))
    reader = UsdShade.Shader(s.GetPrimAtPath("/Character/Looks/Skin/StReader"))
    nm = UsdShade.Shader.Define(s, "/Character/Looks/Skin/Normal")
    nm.CreateIdAttr("UsdUVTexture")
    nm.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./" + TEXTURE))
    nm.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    nm.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.ConnectableAPI(), "result"
    )
    nm.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
        nm.ConnectableAPI(), "rgb"
    )


def m_sdr_type(s):
    surf = s.GetPrimAtPath("/Character/Looks/Skin/Surface")
    surf.RemoveProperty("inputs:roughness")
    surf.CreateAttribute("inputs:roughness", Sdf.ValueTypeNames.Int).Set(1)


def m_skel_api_missing(s):
    _body(s).GetPrim().RemoveAPI(UsdSkel.BindingAPI)


def m_skel_api_outside(s):
    x = UsdGeom.Xform.Define(s, "/Props")
    UsdSkel.BindingAPI.Apply(x.GetPrim())


def m_attr_type(s):
    spec = s.GetRootLayer().GetPrimAtPath("/Character/Body")
    Sdf.AttributeSpec(spec, "purpose", Sdf.ValueTypeNames.String).default = "default"


def m_authorship_inputs(s):
    prim = s.GetPrimAtPath("/Character")
    prim.AddAppliedSchema("AuthorshipAPI:export")
    prim.CreateAttribute(
        "authorship:export:inputs",
        Sdf.ValueTypeNames.StringArray,
        variability=Sdf.VariabilityUniform,
    ).Set(["prompt"])


def m_physics_joint(s):
    from pxr import UsdPhysics

    j = UsdPhysics.RevoluteJoint.Define(s, "/Character/Hinge")
    j.CreateBody0Rel().SetTargets(["/Character/Nothing"])
    j.CreateBody1Rel().SetTargets(["/Character/Nothing2"])


def m_rigid_nested(s):
    from pxr import UsdPhysics

    UsdPhysics.RigidBodyAPI.Apply(s.GetPrimAtPath("/Character/Looks"))  # a Scope: not xformable


def m_collider(s):
    from pxr import UsdPhysics

    sphere = UsdGeom.Sphere.Define(s, "/Character/Ball")
    sphere.AddScaleOp().Set(Gf.Vec3f(1, 2, 3))
    UsdPhysics.CollisionAPI.Apply(sphere.GetPrim())


def m_articulation(s):
    from pxr import UsdPhysics

    UsdPhysics.ArticulationRootAPI.Apply(s.GetPrimAtPath("/Character"))
    UsdPhysics.ArticulationRootAPI.Apply(_body(s).GetPrim())
    UsdPhysics.RigidBodyAPI.Apply(_body(s).GetPrim())


def m_light_in_shader(s):
    from pxr import UsdLux

    fx = UsdShade.Shader.Define(s, "/Character/Fx")  # a shader outside any material
    fx.CreateIdAttr("UsdPreviewSurface")
    UsdLux.SphereLight.Define(s, "/Character/Fx/Glow")


# --------------------------------------------------------------------------------------------
# raw builders (files that cannot be made by editing a stage)


def _good_usdc_bytes() -> bytes:
    tmp = OUT / ".tmp.usdc"
    stage = good_stage()  # keep the stage alive while its layer is exported
    stage.GetRootLayer().Export(str(tmp))
    data = tmp.read_bytes()
    tmp.unlink()
    return data


def _usdz_entries(stage: Usd.Stage | None = None) -> list[tuple[str, bytes]]:
    """(name, bytes) of a usdz of `stage` (root usdc first, then the texture)."""
    tmp = OUT / ".tmp"
    tmp.mkdir(parents=True, exist_ok=True)
    layer = write_folder(stage or good_stage(), tmp, "asset.usdc")
    entries = [("asset.usdc", layer.read_bytes()), (TEXTURE, (tmp / TEXTURE).read_bytes())]
    shutil.rmtree(tmp)
    return entries


def _zip(entries, path: Path, deflate=frozenset(), align: int = 64) -> Path:
    sys.path.insert(0, str(ROOT))
    from exporter.validate.rules_raw import write_usdz as _write

    path.parent.mkdir(parents=True, exist_ok=True)
    _write(list(entries), path, frozenset(deflate), align)
    return path


def r_signature(folder: Path) -> Path:
    write_folder(good_stage(), folder)
    (folder / "asset.usda").write_bytes(_good_usdc_bytes())  # crate bytes, text name
    return folder / "asset.usda"


def r_syntax_error(folder: Path) -> Path:
    path = write_folder(good_stage(), folder)
    path.write_text(path.read_text() + '\ndef Xform "Broken" {\n    float3 x = (1, 2\n')
    return path


def r_truncated_usdz(folder: Path) -> Path:
    path = _zip(_usdz_entries(), folder / "asset.usdz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 6 // 10])
    return path


def r_deflated_usdz(folder: Path) -> Path:
    entries = _usdz_entries()
    return _zip(entries, folder / "asset.usdz", deflate={n for n, _ in entries})


def r_misaligned_usdz(folder: Path) -> Path:
    return _zip(_usdz_entries(), folder / "asset.usdz", align=1)


def r_texture_first(folder: Path) -> Path:
    return _zip(_usdz_entries()[::-1], folder / "asset.usdz")


def r_bad_entry_name(folder: Path) -> Path:
    return _zip([*_usdz_entries(), ("../evil.png", _png(2, 2, 1))], folder / "asset.usdz")


def r_txt_in_usdz(folder: Path) -> Path:
    return _zip(
        [*_usdz_entries(), ("notes.txt", b"not allowed in a usdz\n")], folder / "asset.usdz"
    )


def r_nested_misaligned(folder: Path) -> Path:
    inner_layer = b'#usda 1.0\n(\n    defaultPrim = "Prop"\n)\n\ndef Xform "Prop"\n{\n}\n'
    tmp = folder / ".inner.usdz"
    _zip([("prop.usda", inner_layer)], tmp, align=1)
    inner = tmp.read_bytes()
    tmp.unlink()
    s = good_stage()
    prop = s.DefinePrim("/Character/Prop")
    prop.GetReferences().AddReference("./inner.usdz")
    return _zip([*_usdz_entries(s), ("inner.usdz", inner)], folder / "asset.usdz")


def r_outside_layer_usdz(folder: Path) -> Path:
    s = good_stage()
    # an absolute path (machine-specific, so this fixture is built by the tests, not committed)
    s.DefinePrim("/Character/Prop").GetReferences().AddReference(
        str((folder / "outside.usda").resolve())
    )
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "outside.usda").write_text(
        '#usda 1.0\n(\n    defaultPrim = "Prop"\n)\n\ndef Xform "Prop"\n{\n}\n'
    )
    return _zip(_usdz_entries(s), folder / "asset.usdz")


def r_composition_error(folder: Path) -> Path:
    s = good_stage()
    s.DefinePrim("/Character/Prop").GetReferences().AddReference("./part.usda", "/Nope")
    path = write_folder(s, folder)
    (folder / "part.usda").write_text('#usda 1.0\n\ndef Xform "Part"\n{\n}\n')
    return path


def r_duplicate_authorship(folder: Path) -> Path:
    s = good_stage()
    s.GetRootLayer().subLayerPaths.append("./base.usda")
    s.GetPrimAtPath("/Character").AddAppliedSchema("AuthorshipAPI:export")
    path = write_folder(s, folder)
    (folder / "base.usda").write_text(
        '#usda 1.0\n\nover "Character" (\n    prepend apiSchemas = ["AuthorshipAPI:export"]\n)\n'
        '{\n    uniform string authorship:export:softwarePackage = "org.example.tool"\n}\n'
    )
    return path


LETTERED = tuple(f"joint_{a}{b}" for a in "abcdefghijklmnopqrstuvwxyz" for b in "abcdefghij")

# rule id -> (kind, builder, options). kind: usda | usdc | usdz | raw | glb
ONLY_OMNIVERSE = {
    "profiles": ["omniverse"],
    "note": "physics/lux/media prims are not ARKit prim types; checked with the "
    "profile that selects the rule",
}
FIXTURES: dict[str, tuple] = {
    "file.signature": ("raw", r_signature, {}),
    "usd.stage.open": ("raw", r_syntax_error, {}),
    "package.external_refs": ("usda", m_texture_path("../../outside/skin.png"), {}),
    "usdz.zip.valid": ("raw", r_truncated_usdz, {}),
    "usdz.zip.stored": ("raw", r_deflated_usdz, {}),
    "usdz.zip.alignment": ("raw", r_misaligned_usdz, {}),
    "usdz.first_entry_layer": ("raw", r_texture_first, {}),
    "usdz.entry_names": ("raw", r_bad_entry_name, {}),
    "stage.kind_component": ("usda", m_no_kind, {}),
    "stage.asset_info": ("usda", m_no_asset_info, {}),
    "stage.time_codes_per_second": ("usda", m_no_tcps, {}),
    "geom.points_finite": ("usda", m_nan_point, {}),
    "geom.topology": ("usda", m_bad_topology, {}),
    "geom.extent": ("usda", m_no_extent, {}),
    "geom.normals": ("usda", m_bad_normals, {}),
    "geom.primvar_sizes": ("usda", m_bad_primvar, {}),
    "geom.uv.st": ("usda", m_no_st, {}),
    "geom.subdivision_none": ("usda", m_subdiv, {}),
    "geom.max_vertices": ("usdc", m_many_vertices, {"generated": True}),
    "shade.texture.readable": ("raw", None, {"texture": b"this is not an image\n"}),
    "shade.texture.format": ("usda", m_texture_path("./textures/skin.tga"), {"tga": True}),
    "shade.texture.max_size": ("raw", None, {"texture_size": (4096, 2)}),
    "shade.mesh_bound": ("usda", m_unbound, {}),
    "shade.preview_surface": ("usda", m_no_preview_surface, {}),
    "arkit.up_axis_y": ("usda", m_z_up, {}),
    "ue.units": ("usda", m_mpu, {}),
    "arkit.prim_types": ("usda", m_curves, {}),
    "arkit.shader_ids": ("usda", m_stray_shader, {}),
    "arkit.skel.bind_each_mesh": ("usda", m_inherited_binding, {}),
    "arkit.skel.single_skeleton": ("usda", m_second_skeleton, {}),
    "arkit.anim.single": ("usda", m_second_anim, {}),
    "arkit.blendshapes": ("usda", m_blendshape, {}),
    "ue.skel.single_root": ("usda", m_two_roots, {}),
    "ue.skel.rest_matches_bind": ("usda", m_rest_differs, {}),
    "blender.skel.leaf_names_unique": ("usda", m_leaf_dup, {}),
    "skel.root.encapsulation": ("usda", m_skel_outside, {}),
    "skel.root.extent": ("usda", m_small_root_extent, {}),
    "skel.root.extent_samples": ("usda", m_static_root_extent, {}),
    "geom.normals_exist": ("usda", m_no_normals, {}),
    "geom.manifold": ("usda", m_bowtie, {}),
    "stage.text_layer_size": ("usda", m_text_bulk, {}),
    "skel.joints.unique": ("usda", m_dup_joint, {}),
    "unity.unsupported_prims": ("usda", m_sphere, {}),
    "arkit.budget": ("usda", m_long_clip, {}),
    "shade.texture.udim": ("raw", r_udim, {}),
    "skel.joints.order": ("usda", m_misordered, {}),
    "skel.bind.count": ("usda", m_short_bind, {}),
    "skel.rest.count": ("usda", m_no_rest, {}),
    "skel.bind.no_mirror": ("usda", m_mirror, {}),
    "skel.binding_resolves": ("usda", m_bad_binding, {}),
    "skel.influence.primvar_shape": ("usda", m_facevarying_weights, {}),
    "skel.influence.indices_in_range": ("usda", m_oob_index, {}),
    "skel.influence.normalized": ("usda", m_unnormalized, {}),
    "skel.influence.sorted": ("usda", m_unsorted, {}),
    "skel.influence.nonneg": ("usda", m_negative, {}),
    "skel.influence.max": ("usda", m_five_influences, {}),
    "skel.geom_bind": ("usda", m_no_geom_bind, {}),
    "skel.max_joints": ("usdc", m_many_joints, {}),
    "skel.anim.joints_match": ("usda", m_anim_prefix, {}),
    "skel.anim.all_components": ("usda", m_no_scales, {}),
    "skel.anim.values": ("usda", m_short_sample, {}),
    "skel.anim.binding": ("usda", m_bad_anim_source, {}),
    "gltf.khronos": ("glb", {"bad_bounds": True}, {}),
    "gltf.parses": ("raw", r_truncated_glb, {}),
    "gltf.skin.max_influences": ("glb", {"influences": 5}, {}),
    # lettered joint names: Godot 3 would merge joint100 and joint10 (godot.skel.bone_names)
    "gltf.skin.max_joints": ("glb", {"n_joints": 255, "joint_names": LETTERED[:255]}, {}),
    "godot.anim.names": ("glb", {"animation_names": ("wave", "wave.")}, {}),
    "godot.skel.bone_names": ("glb", {"joint_names": ("Root", "spine01", "spine_1")}, {}),
    # pxr.UsdValidation validators
    "usdGeomValidators:EncapsulationChecker": ("usda", m_nested_gprim, {}),
    "usdGeomValidators:StageMetadataChecker": ("usda", m_no_up_axis, {}),
    "usdGeomValidators:SubsetFamilies": ("usda", m_subset_family, {}),
    "usdGeomValidators:SubsetParentIsImageable": ("usda", m_subset_parent, {}),
    "usdShadeValidators:EncapsulationRulesValidator": ("usda", m_shader_in_shader, {}),
    "usdShadeValidators:EncapsulationMaterialValidator": ("usda", m_material_in_material, {}),
    "usdShadeValidators:MaterialBindingApiAppliedValidator": ("usda", m_binding_without_api, {}),
    "usdShadeValidators:MaterialBindingRelationships": ("usda", m_binding_attribute, {}),
    "usdShadeValidators:MaterialBindingCollectionValidator": ("usda", m_bad_collection_binding, {}),
    "usdShadeValidators:NormalMapTextureValidator": ("usda", m_normal_map_srgb, {}),
    "usdShadeValidators:ShaderSdrCompliance": ("usda", m_sdr_type, {}),
    "usdShadeValidators:SubsetMaterialBindFamilyName": ("usda", m_subset_bind_name, {}),
    "usdShadeValidators:SubsetsMaterialBindFamily": ("usda", m_subset_bind_family, {}),
    "usdSkelValidators:SkelBindingApiAppliedValidator": ("usda", m_skel_api_missing, {}),
    "usdSkelValidators:SkelBindingApiValidator": ("usda", m_skel_api_outside, {}),
    "usdUtilsValidators:FileExtensionValidator": ("raw", r_txt_in_usdz, {}),
    "usdUtilsValidators:MissingReferenceValidator": (
        "usda",
        m_texture_path("./textures/missing.png"),
        {},
    ),
    "usdUtilsValidators:UsdzPackageValidator": ("raw", r_nested_misaligned, {}),
    "usdUtilsValidators:RootPackageValidator": ("raw", r_misaligned_usdz, {}),
    "usdUtilsValidators:PackageEncapsulationValidator": (
        "raw",
        r_outside_layer_usdz,
        {"allow_external": True, "generated": True},
    ),
    "usdValidation:AttributeTypeMismatch": ("usda", m_attr_type, {}),
    "usdValidation:CompositionErrorTest": ("raw", r_composition_error, {}),
    "usdValidation:StageMetadataChecker": ("usda", m_no_default_prim, {}),
    "usdMediaValidators:AuthorshipInputsPaired": ("usda", m_authorship_inputs, ONLY_OMNIVERSE),
    "usdMediaValidators:ShadowedOrDuplicateAuthorship": (
        "raw",
        r_duplicate_authorship,
        ONLY_OMNIVERSE,
    ),
    "usdPhysicsValidators:PhysicsJointChecker": ("usda", m_physics_joint, ONLY_OMNIVERSE),
    "usdPhysicsValidators:RigidBodyChecker": ("usda", m_rigid_nested, ONLY_OMNIVERSE),
    "usdPhysicsValidators:ColliderChecker": ("usda", m_collider, ONLY_OMNIVERSE),
    "usdPhysicsValidators:ArticulationChecker": ("usda", m_articulation, ONLY_OMNIVERSE),
    "usdLuxValidators:EncapsulationRulesValidator": ("usda", m_light_in_shader, ONLY_OMNIVERSE),
}
# rules the runner itself produces; tested by forcing the condition, not with a file
SPECIAL = {
    "validator.time_limit": "tests set a tiny --timeout on the good asset",
    "validator.internal_error": "tests make a rule raise (monkeypatched) in-process",
}


def fixture_dir(rule_id: str) -> str:
    return "rules/" + rule_id.replace(":", "__")


def build_rule_fixture(rule_id: str, out: Path = OUT) -> Path:
    kind, builder, opts = FIXTURES[rule_id]
    folder = out / fixture_dir(rule_id)
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    if kind == "glb":
        return write_glb(good_gltf(**builder), folder / "asset.glb")
    if kind == "raw" and builder is not None:
        return builder(folder)
    stage = good_stage()
    texture = None
    if kind == "raw":  # texture-only mutations
        if "texture" in opts:
            texture = opts["texture"]
        if "texture_size" in opts:
            texture = _png(*opts["texture_size"])
        return write_folder(stage, folder, texture=texture)
    builder(stage)
    path = write_folder(stage, folder, "asset.usdc" if kind == "usdc" else "asset.usda")
    if opts.get("tga"):
        (folder / TEXTURE).rename(folder / "textures" / "skin.tga")
    return path


def _tga(width: int, height: int) -> bytes:
    """A tiny uncompressed 24-bit TGA (a format ARKit does not read)."""
    header = struct.pack("<BBBHHBHHHHBB", 0, 0, 2, 0, 0, 0, 0, 0, width, height, 24, 0)
    return header + bytes(width * height * 3)


# --------------------------------------------------------------------------------------------
# malformed corpus: must give reports, never crashes or hangs


def build_malformed() -> list[str]:
    folder = OUT / "malformed"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    rng = np.random.default_rng(7)
    made = []

    def put(name: str, data: bytes) -> None:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        made.append(name)

    crate = _good_usdc_bytes()
    put("truncated.usdc", crate[: len(crate) // 2])
    put("random_bytes.usda", rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    put("random_bytes.usdz", b"PK\x03\x04" + rng.integers(0, 256, 2048, dtype=np.uint8).tobytes())
    put("empty.usda", b"")
    put("empty.usdz", b"")
    put("header_only.usdc", b"PXR-USDC" + b"\x00" * 8)
    entries = _usdz_entries()
    _zip(entries, folder / "deflated.usdz", deflate={n for n, _ in entries})
    made.append("deflated.usdz")
    _zip([*entries, ("../../escape.png", _png(2, 2))], folder / "dotdot_entry.usdz")
    made.append("dotdot_entry.usdz")
    _zip([*entries, ("/etc/cron.d/evil.png", _png(2, 2))], folder / "absolute_entry.usdz")
    made.append("absolute_entry.usdz")

    s = good_stage()
    m_nan_point(s)
    pts = np.asarray(_body(s).GetPointsAttr().Get()).copy()
    pts[:, 1] = np.inf
    _body(s).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts))
    write_folder(s, folder / "nan_points", "asset.usda")
    made.append("nan_points/asset.usda")

    s = good_stage()
    n = 1000  # a huge skeleton (flat, identity matrices)
    joints = ["root"] + [f"root/j{i}" for i in range(n - 1)]
    _set_skeleton(s, joints, [Gf.Matrix4d(1.0)] * n, [Gf.Matrix4d(1.0)] * n)
    write_folder(s, folder / "huge_joints", "asset.usdc")
    made.append("huge_joints/asset.usdc")

    s = good_stage()
    api = UsdSkel.BindingAPI(_body(s).GetPrim())
    api.GetJointIndicesPrimvar().SetElementSize(1_000_000)  # claims a million influences
    api.GetJointWeightsPrimvar().SetElementSize(1_000_000)
    idx = np.asarray(api.GetJointIndicesPrimvar().Get()).copy()
    idx[::3] = 2_000_000_000
    api.GetJointIndicesPrimvar().Set(Vt.IntArray.FromNumpy(idx))
    write_folder(s, folder / "huge_influences", "asset.usda")
    made.append("huge_influences/asset.usda")

    (folder / "outside_layer.usda").write_text(
        '#usda 1.0\n\ndef Xform "Evil"\n{\n    def Xform "Payload"\n    {\n    }\n}\n'
    )
    s = good_stage()
    s.DefinePrim("/Character/Stolen").GetReferences().AddReference("../outside_layer.usda", "/Evil")
    s.GetRootLayer().subLayerPaths.append("../outside_layer.usda")
    write_folder(s, folder / "outside_ref", "asset.usda")
    made.append("outside_ref/asset.usda")

    s = good_stage()
    s.DefinePrim("/Character/Passwd").GetReferences().AddReference("/etc/passwd")
    s.DefinePrim("/Character/Payload").GetPayloads().AddPayload("/etc/passwd")
    s.GetRootLayer().subLayerPaths.append("/etc/passwd")
    m_texture_path("/etc/passwd")(s)
    write_folder(s, folder / "etc_passwd", "asset.usda")
    made.append("etc_passwd/asset.usda")

    s = good_stage()
    m_texture_path("../../../../../../etc/hostname")(s)
    entries_out = _usdz_entries(s)
    _zip(entries_out, folder / "usdz_outside_texture.usdz")
    made.append("usdz_outside_texture.usdz")

    s = good_stage()
    s.GetRootLayer().subLayerPaths.append("./asset.usda")  # a layer that sublayers itself
    write_folder(s, folder / "cycle", "asset.usda")
    made.append("cycle/asset.usda")

    glb = b"".join(good_gltf().save_to_bytes())
    put("truncated.glb", glb[: len(glb) // 3])
    put("random_bytes.glb", b"glTF" + rng.integers(0, 256, 1024, dtype=np.uint8).tobytes())
    put("not_json.gltf", b"{ this is not json")
    return sorted(made)


def build_variants() -> str:
    """A good asset whose non-default variant ("lod=broken") breaks geom.primvar_sizes."""
    s = good_stage()
    vs = s.GetPrimAtPath("/Character").GetVariantSets().AddVariantSet("lod")
    vs.AddVariant("high")
    vs.AddVariant("broken")
    vs.SetVariantSelection("broken")
    with vs.GetVariantEditContext():
        m_bad_primvar(s)
    vs.SetVariantSelection("high")
    folder = OUT / "variants"
    shutil.rmtree(folder, ignore_errors=True)
    write_folder(s, folder)
    return "variants/asset.usda"


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    good = OUT / "good"
    shutil.rmtree(good, ignore_errors=True)
    write_folder(good_stage(), good, "character.usda")
    _zip(_usdz_entries(), good / "character.usdz")
    write_glb(good_gltf(), good / "character.glb")
    manifest = {
        "good": ["good/character.usda", "good/character.usdz", "good/character.glb"],
        "rules": {},
        "special": SPECIAL,
    }
    shutil.rmtree(OUT / "rules", ignore_errors=True)
    for rule_id in sorted(FIXTURES):
        if FIXTURES[rule_id][2].get("generated"):  # too big to commit: tests build it
            opts = FIXTURES[rule_id][2]
            ext = "usdz" if FIXTURES[rule_id][0] == "raw" else FIXTURES[rule_id][0]
            manifest["rules"][rule_id] = {
                "path": f"{fixture_dir(rule_id)}/asset.{ext}",
                **{
                    k: v
                    for k, v in opts.items()
                    if k in ("profiles", "note", "allow_external", "generated")
                },
            }
            continue
        path = build_rule_fixture(rule_id)
        if FIXTURES[rule_id][2].get("tga"):
            (path.parent / "textures" / "skin.tga").write_bytes(_tga(8, 8))
        _kind, _b, opts = FIXTURES[rule_id]
        manifest["rules"][rule_id] = {
            "path": path.relative_to(OUT).as_posix(),
            **{k: v for k, v in opts.items() if k in ("profiles", "note", "allow_external")},
        }
    manifest["malformed"] = build_malformed()
    manifest["variants"] = build_variants()
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(
        f"wrote {len(manifest['rules'])} rule fixtures, {len(manifest['malformed'])} malformed "
        f"files, 3 good assets into {OUT} ({total / 1024:.0f} KiB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
