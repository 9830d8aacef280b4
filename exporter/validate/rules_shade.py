"""Material and texture rules (custom: no texture checks in pxr.UsdValidation 26.11)."""

from __future__ import annotations

import posixpath
import struct
from dataclasses import dataclass
from typing import ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import Rule, register


@dataclass(frozen=True)
class Texture:
    shader: str  # prim path of the UsdUVTexture
    authored: str
    resolved: str
    ext: str
    magic: str | None  # format from the bytes: png, jpeg, exr, tga?, None (unreadable)
    size: tuple[int, int] | None


def _image_info(head: bytes) -> tuple[str | None, tuple[int, int] | None]:
    """Format and (width, height) from an image's first bytes (PNG, JPEG, EXR magic)."""
    if head.startswith(b"\x89PNG\r\n\x1a\n") and len(head) >= 24:
        w, h = struct.unpack(">II", head[16:24])
        return "png", (w, h)
    if head.startswith(b"\xff\xd8"):
        i = 2
        while i + 9 < len(head):
            if head[i] != 0xFF:
                i += 1
                continue
            marker = head[i + 1]
            seg = struct.unpack(">H", head[i + 2 : i + 4])[0]
            if marker in (
                0xC0,
                0xC1,
                0xC2,
                0xC3,
                0xC5,
                0xC6,
                0xC7,
                0xC9,
                0xCA,
                0xCB,
                0xCD,
                0xCE,
                0xCF,
            ):
                h, w = struct.unpack(">HH", head[i + 5 : i + 9])
                return "jpeg", (w, h)
            i += 2 + seg
        return "jpeg", None
    if head.startswith(b"\x76\x2f\x31\x01"):
        return "exr", None
    return None, None


def textures(ctx) -> list[Texture]:
    """Every UsdUVTexture file inside the asset, read with Ar (works inside usdz packages)."""
    cached = getattr(ctx, "_textures", None)
    if cached is not None:
        return cached
    from pxr import Ar, UsdShade

    out = []
    for p in ctx.prims:
        if not p.IsA(UsdShade.Shader):
            continue
        sh = UsdShade.Shader(p)
        if sh.GetIdAttr().Get() != "UsdUVTexture":
            continue
        inp = sh.GetInput("file")
        value = inp.Get() if inp else None
        if value is None or not value.path:
            continue
        resolved = value.resolvedPath
        ext = posixpath.splitext(value.path.lower())[1].lstrip(".")
        magic = size = None
        if resolved and ctx.inside(resolved):
            try:
                asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
                head = bytes(asset.GetBuffer()[: 1 << 16]) if asset else b""
                magic, size = _image_info(head)
                if magic is None and head:
                    magic = "unknown"
            except Exception:
                magic = None
        out.append(Texture(str(p.GetPath()), value.path, resolved or "", ext, magic, size))
    ctx._textures = out
    return out


@register
class TextureReadable(Rule):
    id = "shade.texture.readable"
    summary = "Every texture file is a PNG, JPEG or EXR whose bytes match its extension."
    doc = """
    A texture whose bytes are not the image its name says (a TGA renamed .png, a truncated
    file) renders black or magenta and fails usdz packaging. Missing files are reported by
    usdUtilsValidators:MissingReferenceValidator. Source: engine-rules.md P1a usd.texture.format
    (TextureChecker: texture asset inputs must be readable).
    """
    hint = "Re-save the texture as PNG or JPEG under its own extension."

    def check(self, ctx, params):
        names = {"png": "png", "jpg": "jpeg", "jpeg": "jpeg", "exr": "exr"}
        compressed = getattr(ctx, "compressed_entries", set())
        for t in textures(ctx):
            want = names.get(t.ext)
            if want is None or not t.resolved or not ctx.inside(t.resolved):
                continue  # other formats: shade.texture.format; missing: MissingReference
            if t.resolved.endswith("]") and t.resolved.rsplit("[", 1)[1][:-1] in compressed:
                continue  # usdz.zip.stored reports it
            if t.magic in (None, "unknown") or t.magic != want:
                yield Finding(
                    f"{t.authored}: bytes are "
                    f"{'not a known image' if t.magic in (None, 'unknown') else t.magic}"
                    + f", extension says {want}",
                    prim=t.shader,
                    hint=self.hint,
                )


@register
class TextureFormat(Rule):
    id = "shade.texture.format"
    summary = "Textures use the profile's formats (ARKit: png/jpg only)."
    doc = """
    AR Quick Look/RealityKit read only PNG and JPEG (EXR in newer versions) inside usdz;
    TGA, BMP, TIFF, HDR and .tx are non-portable. Unity and Unreal read more formats but glTF
    only PNG/JPEG. Source: engine-rules.md P1a usd.texture.format (TextureChecker), P2 arkit.zip.*.
    """
    hint = "Convert the texture to PNG (or JPEG) and update the asset path."
    params: ClassVar[dict] = {"formats": ["png", "jpg", "jpeg"]}

    def check(self, ctx, params):
        allowed = {f.lower() for f in params["formats"]}
        for t in textures(ctx):
            if t.ext not in allowed:
                what = f".{t.ext}" if t.ext else "a file without extension"
                yield Finding(
                    f"{t.authored}: {what} is not one of {sorted(allowed)}",
                    prim=t.shader,
                    hint=self.hint,
                )


@register
class TextureSize(Rule):
    id = "shade.texture.max_size"
    severity = Severity.WARNING
    summary = "Textures are at most the profile's size per side (e.g. 2048)."
    doc = """
    AR Quick Look budgets one 2048² texture set per asset and Google Scene Viewer recommends
    2048² maximum; larger textures are downsampled or exhaust memory on phones.
    Source: engine-rules.md P2 arkit.budget (developer.apple.com/forums/thread/693867),
    P7 sceneviewer.limits.
    """
    hint = "Downscale the texture."
    params: ClassVar[dict] = {"max": 2048}

    def check(self, ctx, params):
        limit = int(params["max"])
        for t in textures(ctx):
            if t.size and max(t.size) > limit:
                yield Finding(
                    f"{t.authored}: {t.size[0]}×{t.size[1]} > {limit}",
                    prim=t.shader,
                    hint=self.hint,
                )


def bound_material(prim):
    from pxr import UsdShade

    mat, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    return mat if mat and mat.GetPrim().IsValid() else None


@register
class MeshBound(Rule):
    id = "shade.mesh_bound"
    severity = Severity.WARNING
    summary = "Every mesh has a material bound."
    doc = """
    A mesh without a bound material imports with the engine's default (grey in Unity/UE,
    magenta or white elsewhere), so the character looks untextured.
    Source: engine-rules.md P2 arkit.material_binding_targets, P3 ue.material.
    """
    hint = "Bind a UsdPreviewSurface material to the mesh (MaterialBindingAPI)."

    def check(self, ctx, params):
        for m in ctx.meshes:
            if bound_material(m.GetPrim()) is None:
                yield Finding("no material is bound", prim=str(m.GetPath()), hint=self.hint)


def material_shaders(material) -> list:
    from pxr import Usd, UsdShade

    return [UsdShade.Shader(p) for p in Usd.PrimRange(material.GetPrim()) if p.IsA(UsdShade.Shader)]


@register
class UvPrimvar(Rule):
    id = "geom.uv.st"
    summary = "A mesh has the texture-coordinate primvar its material's primvar reader reads."
    doc = """
    UsdPrimvarReader_float2 reads the primvar named by its `varname` (usually "st"); if the
    bound mesh lacks it, or it is not a float2/texCoord2f array with vertex or faceVarying
    interpolation, the texture is sampled at (0,0) everywhere. Unity and Apple check this.
    Source: engine-rules.md P1c geom.uv.st (Unity PrimvarReaderImportSample docs; Apple
    usdzconvert validateMaterial.py ERR_NO_ST).
    """
    hint = "Author primvars:st (texCoord2f[], vertex or faceVarying) on the mesh."

    def check(self, ctx, params):
        from pxr import Sdf, UsdGeom

        ok_types = {Sdf.ValueTypeNames.TexCoord2fArray, Sdf.ValueTypeNames.Float2Array}
        for m in ctx.meshes:
            mat = bound_material(m.GetPrim())
            if mat is None:
                continue
            for sh in material_shaders(mat):
                if sh.GetIdAttr().Get() != "UsdPrimvarReader_float2":
                    continue
                inp = sh.GetInput("varname")
                name = str(inp.Get()) if inp and inp.Get() else ""
                if not name:
                    continue
                pv = UsdGeom.PrimvarsAPI(m).GetPrimvar(name)
                if not pv or not pv.HasAuthoredValue():
                    yield Finding(
                        f"primvar {name!r} read by {sh.GetPath()} is missing",
                        prim=str(m.GetPath()),
                        hint=self.hint,
                    )
                elif pv.GetTypeName() not in ok_types or pv.GetInterpolation() not in (
                    "vertex",
                    "faceVarying",
                    "varying",
                ):
                    yield Finding(
                        f"primvar {name!r} is {pv.GetTypeName()} "
                        f"{pv.GetInterpolation()}, expected texCoord2f[] vertex or "
                        "faceVarying",
                        prim=str(m.GetPath()),
                        hint=self.hint,
                    )


@register
class Udim(Rule):
    id = "shade.texture.udim"
    summary = "No UDIM texture sets (<UDIM> paths): AR Quick Look and Unity do not read them."
    doc = """
    UDIM tiles (`skin.<UDIM>.png`) are a film-pipeline convention; RealityKit/AR Quick Look
    and Unity's USD importer do not support them (NVIDIA AA.OV.001 also forbids UDIM inside
    usdz). Bake the tiles into one 0-1 texture. Source: engine-rules.md P2 arkit.no_udim,
    P4 unity.unsupported, P6 ov.files (AA.OV.001).
    """
    hint = "Bake the UDIM tiles into a single texture in the 0-1 UV range."

    def check(self, ctx, params):
        from pxr import UsdShade

        for p in ctx.prims:
            if not p.IsA(UsdShade.Shader):
                continue
            inp = UsdShade.Shader(p).GetInput("file")
            value = inp.Get() if inp else None
            if value is not None and "<UDIM>" in (value.path or ""):
                yield Finding(
                    f"{value.path} is a UDIM texture set", prim=str(p.GetPath()), hint=self.hint
                )
