"""Engine-specific rules: ARKit / RealityKit, Unreal, Unity, Blender (engine-rules.md P2-P5)."""

from __future__ import annotations

from typing import ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import Rule, register
from exporter.validate.rules_shade import bound_material
from exporter.validate.rules_stage import arr

ARKIT_PRIM_TYPES = {
    "",
    "Scope",
    "Xform",
    "Camera",
    "Shader",
    "Material",
    "Mesh",
    "Sphere",
    "Cube",
    "Cylinder",
    "Cone",
    "Capsule",
    "GeomSubset",
    "Points",
    "SkelRoot",
    "Skeleton",
    "SkelAnimation",
    "BlendShape",
    "SpatialAudio",
    "PhysicsScene",
    "NodeGraph",
}
ARKIT_SHADER_IDS = {
    "UsdPreviewSurface",
    "UsdUVTexture",
    "UsdTransform2d",
    "UsdPrimvarReader_float",
    "UsdPrimvarReader_float2",
    "UsdPrimvarReader_float3",
    "UsdPrimvarReader_float4",
    "UsdPrimvarReader_int",
    "UsdPrimvarReader_string",
    "UsdPrimvarReader_normal",
    "UsdPrimvarReader_point",
    "UsdPrimvarReader_vector",
    "UsdPrimvarReader_matrix",
}


@register
class UpAxisY(Rule):
    id = "arkit.up_axis_y"
    summary = "upAxis is Y (Apple's consumer content convention)."
    doc = """
    AR Quick Look and RealityKit assume +Y up; a Z-up asset lies on its back ("model lying
    flat"). The legacy usdchecker --arkit enforced it; pxr.UsdValidation 26.x only checks that
    upAxis is authored (usdGeomValidators:StageMetadataChecker).
    Source: engine-rules.md P2 arkit.up_axis_y (complianceChecker.py StageMetadataChecker;
    Preflight troubleshooting), §0.3.
    """
    hint = 'Export with upAxis = "Y" (rotate the content, don\'t just change the metadata).'

    def check(self, ctx, params):
        from pxr import UsdGeom

        layer = ctx.stage.GetRootLayer()
        if not ctx.stage.HasAuthoredMetadata("upAxis") and not layer.pseudoRoot.GetInfo("upAxis"):
            return  # usdGeomValidators:StageMetadataChecker reports the missing metadata
        axis = UsdGeom.GetStageUpAxis(ctx.stage)
        if axis != "Y":
            yield Finding(f"upAxis is {axis!r}, ARKit expects 'Y'", hint=self.hint)


@register
class Units(Rule):
    id = "ue.units"
    summary = "metersPerUnit is one the engine converts reliably (Unreal: 0.01 or 1)."
    doc = """
    Unreal's USD stage defaults to 0.01 m per unit (centimetres) and converts from the
    authored metersPerUnit; odd values (0.1, 2.54e-2) are a frequent source of 100× or 10×
    scale errors across importers. Source: engine-rules.md P3 ue.units (FUsdStageOptions
    MetersPerUnit default 0.01), §4 pain point 8.
    """
    hint = "Export in metres (1.0) or centimetres (0.01)."
    params: ClassVar[dict] = {"allowed": [0.01, 1.0]}

    def check(self, ctx, params):
        from pxr import UsdGeom

        if not ctx.stage.HasAuthoredMetadata("metersPerUnit"):
            return  # usdGeomValidators:StageMetadataChecker reports it
        mpu = UsdGeom.GetStageMetersPerUnit(ctx.stage)
        allowed = [float(a) for a in params["allowed"]]
        if not any(abs(mpu - a) <= 1e-9 * max(1.0, a) for a in allowed):
            yield Finding(f"metersPerUnit is {mpu:g}, expected one of {allowed}", hint=self.hint)


@register
class PrimTypes(Rule):
    id = "arkit.prim_types"
    summary = "Only prim types RealityKit supports (Mesh, Xform, Skel*, Material, Shader, …)."
    doc = """
    RealityKit ignores or rejects other prim types (PointInstancer, BasisCurves, NurbsPatch,
    lights, volumes). Allowlist from the legacy ARKitPrimTypeChecker, plus Preliminary_* and
    RealityKit* types. Source: engine-rules.md P2 arkit.prim_types, arkit.no_pointinstancer
    (complianceChecker.py 24.08/26.5).
    """
    hint = "Remove or convert the prim (bake instances and curves into meshes)."

    def check(self, ctx, params):
        for p in ctx.prims:
            t = str(p.GetTypeName())
            if t in ARKIT_PRIM_TYPES or t.startswith(("Preliminary_", "RealityKit")):
                continue
            yield Finding(
                f"prim type {t!r} is not supported by RealityKit",
                prim=str(p.GetPath()),
                hint=self.hint,
            )


@register
class ShaderIds(Rule):
    id = "arkit.shader_ids"
    summary = "Shaders are UsdPreviewSurface nodes identified by info:id."
    doc = """
    RealityKit only evaluates the UsdPreviewSurface node set (UsdPreviewSurface, UsdUVTexture,
    UsdTransform2d, UsdPrimvarReader_*), identified by `info:id` (implementationSource = id).
    Source: engine-rules.md P2 arkit.shader_ids (ARKitShaderChecker, complianceChecker.py).
    """
    hint = "Rebuild the material from UsdPreviewSurface nodes."

    def check(self, ctx, params):
        from pxr import UsdShade

        for p in ctx.prims:
            if not p.IsA(UsdShade.Shader):
                continue
            sh = UsdShade.Shader(p)
            src = sh.GetImplementationSource()
            sid = sh.GetIdAttr().Get()
            if src != "id":
                yield Finding(
                    f"info:implementationSource is {src!r}, expected 'id'",
                    prim=str(p.GetPath()),
                    hint=self.hint,
                )
            elif sid not in ARKIT_SHADER_IDS and not str(sid or "").startswith("ND_"):
                yield Finding(
                    f"shader id {sid!r} is not a UsdPreviewSurface node",
                    prim=str(p.GetPath()),
                    hint=self.hint,
                )


@register
class PreviewSurface(Rule):
    id = "shade.preview_surface"
    summary = "Every bound material's surface output comes from a UsdPreviewSurface."
    doc = """
    A material whose `outputs:surface` is not connected to a UsdPreviewSurface (unconnected,
    or only a renderer-specific output such as `outputs:mdl:surface`) renders as the default
    grey in AR Quick Look, Unity and Unreal (Apple's usdARKitChecker: ERR_NOT_USDPREVIEWSURFACE).
    Source: engine-rules.md P2 arkit.preview_surface_only (usdzconvert/validateMaterial.py),
    P3 ue.material.
    """
    hint = "Connect outputs:surface to a UsdPreviewSurface shader's outputs:surface."

    def check(self, ctx, params):
        from pxr import UsdShade

        seen = set()
        for m in ctx.meshes:
            mat = bound_material(m.GetPrim())
            if mat is None or mat.GetPath() in seen:
                continue
            seen.add(mat.GetPath())
            src = mat.ComputeSurfaceSource()  # (shader, output name, type) for universal ctx
            shader = src[0] if src else None
            if (
                not shader
                or UsdShade.Shader(shader.GetPrim()).GetIdAttr().Get() != "UsdPreviewSurface"
            ):
                yield Finding(
                    "outputs:surface is not connected to a UsdPreviewSurface",
                    prim=str(mat.GetPath()),
                    hint=self.hint,
                )


@register
class BindEachMesh(Rule):
    id = "arkit.skel.bind_each_mesh"
    summary = "Each skinned mesh authors skel:skeleton itself (not only inherited)."
    doc = """
    UsdSkel lets a mesh inherit `skel:skeleton` from an ancestor, but AR Quick Look and older
    Unity importers only honour a binding authored on the mesh ("Bones do not match bindpose").
    Source: engine-rules.md P2 arkit.skel.bind_each_mesh (pkanyuk/PkUsdUtils README;
    usd-unity-sdk PR #117), §4 pain point 4.
    """
    hint = "Author skel:skeleton on every skinned mesh."

    def check(self, ctx, params):
        for prim, _api in ctx.skinned:
            rel = prim.GetRelationship("skel:skeleton")
            if not rel or not rel.GetTargets():
                yield Finding(
                    "skel:skeleton is not authored on the mesh",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )


@register
class SingleSkeleton(Rule):
    id = "arkit.skel.single_skeleton"
    summary = "The asset has one Skeleton."
    doc = """
    AR Quick Look plays one skeleton per asset; extra skeletons stay in their rest pose.
    Source: engine-rules.md P2 arkit.skel.single_skeleton (google/usd_from_gltf README).
    """
    hint = "Merge the skeletons into one (single root) skeleton."

    def check(self, ctx, params):
        if len(ctx.skeletons) > 1:
            yield Finding(
                f"{len(ctx.skeletons)} Skeleton prims: "
                f"{[str(s.GetPath()) for s in ctx.skeletons][:4]}",
                prim=str(ctx.skeletons[1].GetPath()),
                hint=self.hint,
            )


@register
class SingleAnimation(Rule):
    id = "arkit.anim.single"
    severity = Severity.WARNING
    summary = "At most one SkelAnimation per asset (Quick Look plays one)."
    doc = """
    AR Quick Look plays only the one bound animation, and Blender imports only the bound one;
    further clips belong in separate files. Source: engine-rules.md P2 arkit.anim.single
    (google/usd_from_gltf README; OpenUSD #2246), P5 blender.anim.single_source.
    """
    hint = "Ship one clip per file."

    def check(self, ctx, params):
        if len(ctx.animations) > 1:
            yield Finding(
                f"{len(ctx.animations)} SkelAnimation prims; only the bound one plays",
                prim=str(ctx.animations[1].GetPath()),
                hint=self.hint,
            )


@register
class BlendShapes(Rule):
    id = "arkit.blendshapes"
    severity = Severity.WARNING
    summary = "No blend shapes (RealityKit did not play them)."
    doc = """
    RealityKit has not supported UsdSkel blend shapes (Apple forum answer, 2024), so facial
    shapes are silently lost. Source: engine-rules.md P2 arkit.blendshapes
    (developer.apple.com/forums/thread/746232).
    """
    hint = "Bake the shapes into joint animation or drop them for ARKit."

    def check(self, ctx, params):
        for p in ctx.of_type("BlendShape"):
            yield Finding(
                "BlendShape will be ignored by RealityKit", prim=str(p.GetPath()), hint=self.hint
            )


def _roots(joints: list[str]) -> list[str]:
    have = set(joints)
    return [j for j in joints if j.rpartition("/")[0] not in have]


@register
class SingleRoot(Rule):
    id = "ue.skel.single_root"
    summary = "The skeleton has exactly one root joint."
    doc = """
    UsdSkel allows several root joints; Unreal's reference skeleton has a single root ("Multiple
    roots are found in the bone hierarchy. We only support single root bone."), and Godot/Unity
    retargeting expect one. Source: engine-rules.md P3 ue.skel.single_root (UE
    FbxSkeletalMeshImport.cpp copies; Blender-For-UnrealEngine-Addons #102), §4 pain point 9.
    """
    hint = "Add a single root joint above the current roots."

    def check(self, ctx, params):
        for s in ctx.skeletons:
            joints = ctx.skeleton_joints(s)
            roots = _roots(joints)
            if joints and len(roots) != 1:
                yield Finding(
                    f"{len(roots)} root joints: {roots[:5]}", prim=str(s.GetPath()), hint=self.hint
                )


@register
class RestMatchesBind(Rule):
    id = "ue.skel.rest_matches_bind"
    severity = Severity.WARNING
    summary = "The rest pose (restTransforms) composes to the bind pose (bindTransforms)."
    doc = """
    Unreal builds the reference pose from the rest/bind data (Interchange has a
    `use_t0_as_ref_pose` option); when rest and bind disagree, the imported skeleton's
    reference pose differs from the skinned pose and retargeting is off. Keeping rest == bind
    makes every engine agree. Source: engine-rules.md P3 ue.skel.ref_pose; maya-usd PR #3820.
    """
    hint = "Author restTransforms as the local (parent-relative) form of bindTransforms."
    params: ClassVar[dict] = {"tolerance": 1e-4}

    def check(self, ctx, params):
        import numpy as np
        from pxr import UsdSkel

        tol = float(params["tolerance"])
        for s in ctx.skeletons:
            joints = ctx.skeleton_joints(s)
            rest, bind = s.GetRestTransformsAttr().Get(), s.GetBindTransformsAttr().Get()
            if (
                not joints
                or rest is None
                or bind is None
                or len(set(joints)) != len(joints)
                or not (len(rest) == len(bind) == len(joints))
            ):
                continue
            topo = UsdSkel.Topology(joints)
            if not topo.Validate()[0]:
                continue
            world = UsdSkel.ConcatJointTransforms(topo, rest)
            if world is None:
                continue
            diff = np.abs(arr(world).reshape(-1, 4, 4) - arr(bind).reshape(-1, 4, 4))
            bad = np.flatnonzero(diff.max(axis=(1, 2)) > tol)
            if len(bad):
                yield Finding(
                    f"{len(bad)} joints' rest pose differs from the bind pose "
                    f"(first {joints[bad[0]]!r}, max {diff.max():.3g})",
                    prim=str(s.GetPath()),
                    hint=self.hint,
                )


@register
class LeafNamesUnique(Rule):
    id = "blender.skel.leaf_names_unique"
    summary = "Joint leaf names are unique (Blender names bones by the last path element)."
    doc = """
    Blender's USD importer names bones and vertex groups after the joint's leaf name
    (`SdfPath(joint).GetName()`), so `arm_l/hand` and `arm_r/hand` collide and one side's
    weights land on the other's bone. Source: engine-rules.md P5 blender.skel.leaf_names_unique
    (blender source/blender/io/usd/intern/usd_skel_convert.cc).
    """
    hint = "Give every joint a unique name (e.g. hand_l, hand_r)."

    def check(self, ctx, params):
        for s in ctx.skeletons:
            leaves = [j.rpartition("/")[2] for j in ctx.skeleton_joints(s)]
            dup = sorted({n for n in leaves if leaves.count(n) > 1})
            if dup and len(set(ctx.skeleton_joints(s))) == len(leaves):
                yield Finding(
                    f"leaf names used by several joints: {dup[:5]}",
                    prim=str(s.GetPath()),
                    hint=self.hint,
                )


UNITY_UNSUPPORTED = {
    "Sphere",
    "Cube",
    "Cylinder",
    "Capsule",
    "Cone",
    "Plane",
    "PointInstancer",
    "BasisCurves",
    "NurbsCurves",
    "NurbsPatch",
    "HermiteCurves",
    "TetMesh",
    "Volume",
}


@register
class UnityUnsupported(Rule):
    id = "unity.unsupported_prims"
    summary = "No prim types Unity's USD importer drops (intrinsic shapes, instancers, curves)."
    doc = """
    Unity's USD importer does not import UsdGeom intrinsic shapes (Sphere, Cube, Cylinder,
    Capsule, Cone), PointInstancers, curves or volumes; they vanish silently on import.
    Source: engine-rules.md P4 unity.unsupported (docs.unity3d.com/Packages/
    com.unity.importer.usd@1.0/manual/NotesLimitationsIssues.html).
    """
    hint = "Convert the prim to a Mesh (bake instances and shapes) before export."

    def check(self, ctx, params):
        for p in ctx.prims:
            if str(p.GetTypeName()) in UNITY_UNSUPPORTED:
                yield Finding(
                    f"{p.GetTypeName()} is not imported by Unity",
                    prim=str(p.GetPath()),
                    hint=self.hint,
                )


@register
class Budget(Rule):
    id = "arkit.budget"
    severity = Severity.WARNING
    summary = "Within AR Quick Look's rule-of-thumb budget (≈100k triangles, ≤10 s of animation)."
    doc = """
    Apple's guidance for AR Quick Look content is about 100,000 polygons, one 2048² texture
    set and animations of at most about 10 seconds; larger assets load slowly or are cut on
    older devices. Counts triangles after fan triangulation; clip length from the bound
    SkelAnimations' time samples and timeCodesPerSecond.
    Source: engine-rules.md P2 arkit.budget (developer.apple.com/forums/thread/693867;
    google/usd_from_gltf README).
    """
    hint = "Decimate the mesh / shorten or split the clip for AR Quick Look."
    params: ClassVar[dict] = {"max_triangles": 100000, "max_clip_seconds": 10.0}

    def check(self, ctx, params):
        import numpy as np

        tris = 0
        for m in ctx.meshes:
            counts = arr(m.GetFaceVertexCountsAttr().Get(), np.int64)
            tris += int(np.maximum(counts - 2, 0).sum())
        if tris > int(params["max_triangles"]):
            yield Finding(f"{tris} triangles > {int(params['max_triangles'])}", hint=self.hint)
        fps = ctx.stage.GetTimeCodesPerSecond() or 24.0
        for a in ctx.animations:
            times = set()
            for attr in (a.GetTranslationsAttr(), a.GetRotationsAttr(), a.GetScalesAttr()):
                times.update(attr.GetTimeSamples())
            if len(times) > 1:
                seconds = (max(times) - min(times)) / fps
                if seconds > float(params["max_clip_seconds"]):
                    yield Finding(
                        f"clip is {seconds:.1f} s long (> {params['max_clip_seconds']} s)",
                        prim=str(a.GetPath()),
                        hint=self.hint,
                    )
