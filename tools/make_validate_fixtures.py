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

import io
import json
import shutil
import struct
import sys
import zipfile
import zlib
from collections.abc import Callable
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
    """A tiny deterministic RGB PNG written by hand (zlib), so bytes never depend on a codec."""
    rng = np.random.default_rng(seed)
    pix = rng.integers(0, 255, size=(height, width, 3), dtype=np.uint8)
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


def _tube(rings: int = 5, sides: int = 6, radius: float = 0.2, height: float = 1.8):
    """An open cylinder along +y: points (V,3), counts, indices, normals (V,3), uv (V,2)."""
    ang = np.arange(sides) * (2 * np.pi / sides)
    ys = np.linspace(0.0, height, rings)
    px = np.tile(np.cos(ang) * radius, rings)
    pz = np.tile(np.sin(ang) * radius, rings)
    py = np.repeat(ys, sides)
    points = np.stack([px, py, pz], 1).astype(np.float32)
    normals = np.stack([np.cos(np.tile(ang, rings)), np.zeros(rings * sides),
                        np.sin(np.tile(ang, rings))], 1).astype(np.float32)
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
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        tex.ConnectableAPI(), "rgb"
    )
    surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    return stage


def write_folder(stage: Usd.Stage, folder: Path, name: str = "asset.usda",
                 texture: bytes | None = None) -> Path:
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
