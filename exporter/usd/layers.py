"""The `.usda` asset as an interface layer over binary payload layers.

USD pipelines expect an asset's root layer to be its small, readable *interface*, with the
heavy data behind a payload they can defer (NVIDIA, "Principles of Scalable Asset Structure
in OpenUSD"; Learn OpenUSD, "Asset Structure" and "Reference/Payload Pattern"; the
usd-exchange SDK's asset-structure functions). The character's flat stage (`build_stage`) is
cut into three layers:

    character.usda            interface: layer metadata, /Character (SkelRoot, defaultPrim,
                              kind, assetInfo, extentsHint), Materials, the `clip` variant
                              set lofted (its variants and selection, no opinions), and
                              payloads to the two layers below
    character.geometry.usdc   the Skeleton, the skinned Body (bound to the interface's
                              material) and the PhotoCamera
    character.animation.usdc  the SkelAnimations and the `clip` variants' opinions: the
                              animation bindings and the SkelRoot's time-sampled extent

Opened with `Usd.Stage.LoadNone` the interface alone gives the asset's name, kind, clips,
materials and bounds; loaded, it composes to the same stage as the flat `.usdz`.
"""

from __future__ import annotations

from pxr import Sdf

from exporter.usd.stage import ANIMATIONS, CLIP_VARIANT_SET, MATERIALS, ROOT

GEOMETRY_LAYER = "geometry"
ANIMATION_LAYER = "animation"
_NOT_GEOMETRY = {ANIMATIONS.name, MATERIALS.name}


def payload_names(stem: str) -> dict[str, str]:
    """Payload role -> file name of its layer beside the interface `<stem>.usda`."""
    return {role: f"{stem}.{role}.usdc" for role in (GEOMETRY_LAYER, ANIMATION_LAYER)}


def split_layers(flat: Sdf.Layer, stem: str) -> tuple[Sdf.Layer, dict[str, Sdf.Layer]]:
    """(interface layer, {payload file name: layer}) of the flat character layer `flat`."""
    names = payload_names(stem)
    interface = _copy(flat, ".usda")
    geometry = _copy(flat, ".usdc")
    animation = _copy(flat, ".usdc")

    root = interface.GetPrimAtPath(ROOT)
    _keep_children(root, {MATERIALS.name})
    _keep_properties(root, {"extentsHint"})
    if CLIP_VARIANT_SET in root.variantSets:
        for variant in root.variantSets[CLIP_VARIANT_SET].variants:
            spec = variant.primSpec
            _keep_children(spec, set())
            _keep_properties(spec, set())
    root.payloadList.prependedItems = [Sdf.Payload(f"./{names[r]}") for r in names]

    for layer in (geometry, animation):
        spec = layer.GetPrimAtPath(ROOT)
        for key in ("kind", "assetInfo", "primOrder", "variantSelection"):
            spec.ClearInfo(key)
        layer.customLayerData = {}
    geo_root = geometry.GetPrimAtPath(ROOT)
    _keep_children(geo_root, {c.name for c in geo_root.nameChildren} - _NOT_GEOMETRY)
    _keep_properties(geo_root, {p.name for p in geo_root.properties} - {"extentsHint"})
    for name in list(geo_root.variantSets.keys()):
        del geo_root.variantSets[name]
    geo_root.ClearInfo("variantSetNames")
    anim_root = animation.GetPrimAtPath(ROOT)
    _keep_children(anim_root, {ANIMATIONS.name})
    _keep_properties(anim_root, set())
    return interface, {names[GEOMETRY_LAYER]: geometry, names[ANIMATION_LAYER]: animation}


def _copy(flat: Sdf.Layer, ext: str) -> Sdf.Layer:
    layer = Sdf.Layer.CreateAnonymous(ext)
    layer.TransferContent(flat)
    return layer


def _keep_children(spec: Sdf.PrimSpec, names: set[str]) -> None:
    for child in list(spec.nameChildren):
        if child.name not in names:
            del spec.nameChildren[child.name]


def _keep_properties(spec: Sdf.PrimSpec, names: set[str]) -> None:
    for prop in list(spec.properties):
        if prop.name not in names:
            spec.RemoveProperty(prop)
