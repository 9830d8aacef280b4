"""UsdPreviewSurface material for the character: base colour (constant or sRGB texture),
optional tangent-space normal map, roughness and metallic.

Textures are PNG files next to the layer under `textures/`, referenced by relative asset
paths, so the asset folder (or the .usdz package) is self-contained.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Gf, Sdf, Usd, UsdShade

from exporter.character import Material
from exporter.png import encode_png
from exporter.usd.names import prim_name

TEXTURE_DIR = "textures"
ST = "st"  # primvar name of the UVs, read by UsdPrimvarReader_float2
WRAP = "clamp"  # atlas textures: never sample the opposite edge


@dataclass(frozen=True)
class TextureFile:
    """A texture to write: its role ("base_color" or "normal"), its path relative to the
    layer and its PNG bytes."""

    role: str
    relpath: str
    png: bytes


def png_bytes(image: np.ndarray) -> bytes:
    """Encode an RGB(A) uint8 image (row 0 = top) as PNG, deterministically."""
    img = np.asarray(image)
    if (
        img.dtype != np.uint8
        or img.ndim not in (2, 3)
        or (img.ndim == 3 and img.shape[2] not in (3, 4))
    ):
        raise ValueError(f"texture must be (H, W[, 3|4]) uint8, got {img.dtype} {img.shape}")
    return encode_png(img)


def texture_files(material: Material, stem: str) -> list[TextureFile]:
    """The PNG files `material` needs, named after the asset `stem` so assets can share a
    folder without clobbering each other's textures."""
    out = []
    if material.base_color_texture is not None:
        out.append(
            TextureFile(
                "base_color",
                f"{TEXTURE_DIR}/{stem}_base_color.png",
                png_bytes(material.base_color_texture),
            )
        )
    if material.normal_texture is not None:
        out.append(
            TextureFile(
                "normal", f"{TEXTURE_DIR}/{stem}_normal.png", png_bytes(material.normal_texture)
            )
        )
    return out


def _has_alpha(image: np.ndarray | None) -> bool:
    if image is None or image.ndim != 3 or image.shape[2] != 4:
        return False
    return bool(image[..., 3].min() < 255)


def _texture(
    stage: Usd.Stage, path: Sdf.Path, relpath: str, st: UsdShade.Output, color_space: str
) -> UsdShade.Shader:
    tex = UsdShade.Shader.Define(stage, path)
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(f"./{relpath}"))
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(color_space)
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(WRAP)
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(WRAP)
    return tex


def define_material(
    stage: Usd.Stage, scope: Sdf.Path, material: Material, files: list[TextureFile]
) -> UsdShade.Material:
    """Author `material` under `scope`; `files` are the outputs of `texture_files`."""
    name = prim_name(material.name, "Material")
    mat = UsdShade.Material.Define(stage, scope.AppendChild(name))
    mpath = mat.GetPath()
    surf = UsdShade.Shader.Define(stage, mpath.AppendChild("PreviewSurface"))
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(material.roughness))
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(material.metallic))
    diffuse = surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    diffuse.Set(Gf.Vec3f(*(float(c) for c in material.base_color)))
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")

    by_kind = {f.role: f for f in files}
    if by_kind:
        reader = UsdShade.Shader.Define(stage, mpath.AppendChild("STReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set(ST)
        st = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    if "base_color" in by_kind:
        tex = _texture(
            stage, mpath.AppendChild("BaseColorTexture"), by_kind["base_color"].relpath, st, "sRGB"
        )
        diffuse.ConnectToSource(tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        if _has_alpha(material.base_color_texture):
            opacity = surf.CreateInput("opacity", Sdf.ValueTypeNames.Float)
            opacity.ConnectToSource(tex.CreateOutput("a", Sdf.ValueTypeNames.Float))
            surf.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)
    if "normal" in by_kind:
        tex = _texture(
            stage, mpath.AppendChild("NormalTexture"), by_kind["normal"].relpath, st, "raw"
        )
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
        normal = surf.CreateInput("normal", Sdf.ValueTypeNames.Normal3f)
        normal.ConnectToSource(tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    return mat
