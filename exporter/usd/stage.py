"""Assemble a `Character` into an in-memory UsdSkel stage.

Layout (DESIGN.md):

    /Character          SkelRoot, kind=component, assetInfo, SkelBindingAPI, variantSet "clip"
        Skeleton        UsdSkel.Skeleton (bind + rest for every joint)
        Body            Mesh, skinned, skel:skeleton and skel:animationSource authored here too
        Materials/<m>   UsdPreviewSurface material
        Animations/<c>  one SkelAnimation per clip
        PhotoCamera     UsdGeom.Camera of the photo, when the character has one

The variant set `clip` has one variant per clip; each binds `skel:animationSource` (on the
SkelRoot, which UsdSkel inherits down to the Skeleton, and on the mesh, for Apple and Unity
which ignore inherited bindings). The default variant is the first clip.
"""

from __future__ import annotations

import json

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from exporter import __version__
from exporter.character import Character
from exporter.geometry import bounds
from exporter.usd.camera import define_camera
from exporter.usd.material import TextureFile, define_material
from exporter.usd.names import unique_prim_names
from exporter.usd.options import ExportOptions, WorldConversion
from exporter.usd.skel import define_animation, define_body, define_skeleton

ROOT = Sdf.Path("/Character")
SKELETON = ROOT.AppendChild("Skeleton")
BODY = ROOT.AppendChild("Body")
MATERIALS = ROOT.AppendChild("Materials")
ANIMATIONS = ROOT.AppendChild("Animations")
CAMERA = ROOT.AppendChild("PhotoCamera")
CLIP_VARIANT_SET = "clip"


def time_codes_per_second(character: Character) -> float:
    """The stage rate: the first clip's fps (other clips are sampled at their own rate on
    fractional time codes), 30 without clips."""
    return float(character.clips[0].fps) if character.clips else 30.0


def asset_version(character: Character) -> str:
    """assetInfo version: the tool version that made the character."""
    return character.provenance.tool_version if character.provenance else __version__


def clip_prim_names(character: Character) -> list[str]:
    return unique_prim_names([c.name for c in character.clips], "Clip")


def build_stage(
    character: Character,
    options: ExportOptions,
    identifier: str,
    textures: list[TextureFile],
) -> Usd.Stage:
    """The character's stage, in memory; `identifier` is the asset's file name (assetInfo)."""
    _check(character)
    conv = WorldConversion.from_options(options)
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if options.up_axis == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, options.meters_per_unit)
    tcps = time_codes_per_second(character)
    stage.SetTimeCodesPerSecond(tcps)
    stage.SetFramesPerSecond(tcps)
    if character.clips:
        first = character.clips[0]
        stage.SetStartTimeCode(0.0)
        stage.SetEndTimeCode((first.frame_count - 1) * tcps / first.fps)
    stage.GetRootLayer().customLayerData = _provenance(character, options)

    root = UsdSkel.Root.Define(stage, ROOT)
    prim = root.GetPrim()
    stage.SetDefaultPrim(prim)
    Usd.ModelAPI(prim).SetKind(Kind.Tokens.component)
    Usd.ModelAPI(prim).SetAssetInfo(
        {
            "name": character.name,
            "identifier": Sdf.AssetPath(identifier),
            "version": asset_version(character),
        }
    )
    root_binding = UsdSkel.BindingAPI.Apply(prim)

    skel = define_skeleton(stage, SKELETON, character.skeleton, conv)
    body = define_body(stage, BODY, character.mesh, character.skin, options.max_influences, conv)
    body_binding = UsdSkel.BindingAPI(body.GetPrim())
    root_binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    body_binding.CreateSkeletonRel().SetTargets([skel.GetPath()])

    UsdGeom.Scope.Define(stage, MATERIALS)
    mat = define_material(stage, MATERIALS, character.material, textures)
    UsdShade.MaterialBindingAPI.Apply(body.GetPrim()).Bind(mat)

    if character.clips:
        UsdGeom.Scope.Define(stage, ANIMATIONS)
        names = clip_prim_names(character)
        anims = [
            define_animation(stage, ANIMATIONS.AppendChild(n), c, character.skeleton, conv, tcps)
            for n, c in zip(names, character.clips, strict=True)
        ]
        vset = prim.GetVariantSets().AddVariantSet(CLIP_VARIANT_SET)
        for n, anim in zip(names, anims, strict=True):
            vset.AddVariant(n)
            vset.SetVariantSelection(n)
            with vset.GetVariantEditContext():
                root_binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
                body_binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        vset.SetVariantSelection(names[0])

    if character.camera is not None:
        define_camera(stage, CAMERA, character.camera, conv)
    author_root_extent(stage)
    # variant opinions (over "Body") would otherwise put Body first in the composed order
    spec = stage.GetRootLayer().GetPrimAtPath(ROOT)
    spec.nameChildrenOrder = [c.name for c in spec.nameChildren]
    return stage


def _provenance(character: Character, options: ExportOptions) -> dict:
    p = character.provenance
    data = {
        "toolVersion": p.tool_version if p else __version__,
        "exportOptions": json.dumps(
            {
                "up_axis": options.up_axis,
                "meters_per_unit": options.meters_per_unit,
                "max_influences": options.max_influences,
            },
            sort_keys=True,
        ),
    }
    if p is not None:
        if p.input_sha256:
            data["inputSha256"] = p.input_sha256
        data["options"] = json.dumps(p.options, sort_keys=True, default=str)
    return {"wakeup": data}


def _check(character: Character) -> None:
    """Consistency of the data handed to the writer (programming errors, not user errors)."""
    v = len(character.mesh.points)
    j = len(character.skeleton.names)
    parents = character.skeleton.parents
    if character.skin.indices.shape[0] != v or character.skin.weights.shape != (
        character.skin.indices.shape
    ):
        raise ValueError("skin indices/weights must be (V, K) with V = number of mesh points")
    if character.skin.indices.size and (
        character.skin.indices.min() < 0 or character.skin.indices.max() >= j
    ):
        raise ValueError(f"skin joint indices must be in [0, {j})")
    if len(character.mesh.normals) != v:
        raise ValueError("mesh normals must be one per point")
    if character.mesh.uvs is not None and len(character.mesh.uvs) != v:
        raise ValueError("mesh uvs must be one per point (split vertices at UV seams)")
    if character.mesh.faces.size and (
        character.mesh.faces.min() < 0 or character.mesh.faces.max() >= v
    ):
        raise ValueError(f"mesh faces must index points in [0, {v})")
    if len(parents) != j or any(not (-1 <= int(p) < i) for i, p in enumerate(parents)):
        raise ValueError("skeleton parents must come before their children (parents[j] < j)")
    if len(set(character.skeleton.names)) != j:
        raise ValueError("skeleton joint names must be unique")
    if len({c.name for c in character.clips}) != len(character.clips):
        raise ValueError("clip names must be unique")


def author_root_extent(stage: Usd.Stage) -> None:
    """The SkelRoot's extent as UsdSkel computes it (`ComputeExtentFromPlugins`: the joints'
    extent padded by the skinned points' reach), time-sampled at every frame of the bound
    clip inside each variant of `clip` (so the extent is right whichever clip is selected,
    as NVIDIA's ExtentsChecker and `skel.root.extent_samples` require), and, as the model's
    static `extentsHint`, the union of all of them and of the body as UsdSkel skins it at
    every frame (the padded joint box can miss a limb): a consumer frames and culls the asset
    with it, even with the payload unloaded. Without clips: one extent at the default time."""
    prim = stage.GetPrimAtPath(ROOT)
    root = UsdSkel.Root(prim)
    boxes = []
    vsets = prim.GetVariantSets()
    if vsets.HasVariantSet(CLIP_VARIANT_SET):
        vset = vsets.GetVariantSet(CLIP_VARIANT_SET)
        selected = vset.GetVariantSelection()
        for name in vset.GetVariantNames():
            vset.SetVariantSelection(name)
            times = _anim_times(root)
            samples = {t: _computed_extent(root, Usd.TimeCode(t)) for t in times}
            boxes += [np.asarray(b, float) for b in samples.values()]
            boxes.append(_skinned_bounds(root, times))
            with vset.GetVariantEditContext():
                attr = root.CreateExtentAttr()
                for t, box in samples.items():
                    attr.Set(box, Usd.TimeCode(t))
        vset.SetVariantSelection(selected)
    else:
        box = _computed_extent(root, Usd.TimeCode.Default())
        root.CreateExtentAttr(box)
        boxes += [np.asarray(box, float), _skinned_bounds(root, [])]
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    hint = Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())])
    UsdGeom.ModelAPI.Apply(prim).SetExtentsHint(hint)


def _skinned_bounds(root: UsdSkel.Root, times: list[float]) -> np.ndarray:
    """(2, 3) box of every mesh under `root`: at rest, and skinned at `times`."""
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimAllPrimsPredicate)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for binding in cache.ComputeSkelBindings(root, Usd.PrimAllPrimsPredicate):
        query = cache.GetSkelQuery(binding.GetSkeleton())
        for skinning in binding.GetSkinningTargets():
            rest = UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get()
            box = bounds(np.asarray(rest))
            lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
            if not skinning.HasJointInfluences():  # a prop under the root (the backdrop)
                continue
            for t in [Usd.TimeCode(t) for t in times]:
                points = Vt.Vec3fArray(rest)
                skinning.ComputeSkinnedPoints(query.ComputeSkinningTransforms(t), points, t)
                box = bounds(np.asarray(points))
                lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
    return np.array([lo, hi])


def _computed_extent(root: UsdSkel.Root, time: Usd.TimeCode) -> Vt.Vec3fArray:
    box = UsdGeom.Boundable.ComputeExtentFromPlugins(root, time)
    if box is None:
        raise ValueError(f"UsdSkel computes no extent for {root.GetPath()} at {time}")
    return box


def _anim_times(root: UsdSkel.Root) -> list[float]:
    """Time codes of the joint animation bound under `root` (the current variant)."""
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimAllPrimsPredicate)
    times: set[float] = set()
    for p in Usd.PrimRange(root.GetPrim()):
        if p.IsA(UsdSkel.Skeleton):
            anim = cache.GetSkelQuery(UsdSkel.Skeleton(p)).GetAnimQuery()
            if anim:
                times.update(anim.GetJointTransformTimeSamples())
    return sorted(times)
