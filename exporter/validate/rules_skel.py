"""UsdSkel data rules, written on the UsdSkel query API (custom: Pixar ships two skel
validators, none on weights, joints or animation; engine-rules.md §0.4, §1.3, P1c)."""

from __future__ import annotations

from typing import ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import Rule, register
from exporter.validate.rules_stage import arr


def influences(prim):
    """(indices (V,k) int, weights (V,k) float, k, interpolations) of a skinned prim, or None."""
    import numpy as np
    from pxr import UsdSkel

    api = UsdSkel.BindingAPI(prim)
    ip, wp = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
    if not ip or not wp or ip.Get() is None or wp.Get() is None:
        return None
    k = ip.GetElementSize()
    if k < 1 or wp.GetElementSize() != k:
        return None
    idx, w = arr(ip.Get(), np.int64), arr(wp.Get(), np.float64)
    if len(idx) != len(w) or len(idx) % k:
        return None
    return idx.reshape(-1, k), w.reshape(-1, k), k


def _shape_ok(ctx, prim) -> bool:
    return not list(InfluenceShape().check_prim(ctx, prim))


@register
class SkelUnderRoot(Rule):
    id = "skel.root.encapsulation"
    summary = "Every Skeleton is inside a SkelRoot."
    doc = """
    UsdSkel only evaluates skeletons and skinned meshes encapsulated under a SkelRoot; a
    Skeleton outside one is ignored by usdview, Unity, Blender and RealityKit. (Skinned prims
    outside a SkelRoot are reported by usdSkelValidators:SkelBindingApiValidator.)
    Source: engine-rules.md P1c skel.root.encapsulation (UsdSkel schema overview; maya-usd #3041).
    """
    hint = "Move the Skeleton (and its meshes) under the character's SkelRoot prim."

    def check(self, ctx, params):
        from pxr import UsdSkel

        for s in ctx.skeletons:
            p = s.GetPrim().GetParent()
            while p and not p.IsPseudoRoot() and not p.IsA(UsdSkel.Root):
                p = p.GetParent()
            if not p or p.IsPseudoRoot():
                yield Finding(
                    "Skeleton is not under a SkelRoot", prim=str(s.GetPath()), hint=self.hint
                )


@register
class JointsUnique(Rule):
    id = "skel.joints.unique"
    summary = "Skeleton joint paths are non-empty, relative and unique."
    doc = """
    Joints are identified by their path tokens; a duplicate makes the joint map ambiguous and
    every importer builds a different bone tree. Source: engine-rules.md P1c
    skel.joints.unique_paths (UsdSkel schemas).
    """
    hint = "Rename the duplicate joints so each path appears once."

    def check(self, ctx, params):
        for s in ctx.skeletons:
            joints = ctx.skeleton_joints(s)
            if not joints:
                yield Finding("Skeleton has no joints", prim=str(s.GetPath()), hint=self.hint)
                continue
            seen, dup, bad = set(), [], []
            for j in joints:
                if j in seen:
                    dup.append(j)
                seen.add(j)
                if not j or j.startswith("/") or "//" in j:
                    bad.append(j)
            if dup:
                yield Finding(
                    f"duplicate joint paths: {sorted(set(dup))[:5]}",
                    prim=str(s.GetPath()),
                    hint=self.hint,
                )
            if bad:
                yield Finding(
                    f"joint paths must be relative and non-empty: {bad[:5]}",
                    prim=str(s.GetPath()),
                    hint=self.hint,
                )


@register
class JointsOrder(Rule):
    id = "skel.joints.order"
    summary = "Joints are ordered parents first (UsdSkel.Topology validates)."
    doc = """
    UsdSkel requires every joint's parent to come before it; engines build the bone array in
    this order and skinning queries refuse mis-ordered skeletons.
    Source: engine-rules.md P1c skel.joints.order, §1.3 (UsdSkel.Topology.Validate, verified).
    """
    hint = "Sort the joints so parents precede children (and reorder the bind/rest arrays)."

    def check(self, ctx, params):
        from pxr import UsdSkel

        for s in ctx.skeletons:
            joints = ctx.skeleton_joints(s)
            if not joints or len(set(joints)) != len(joints):
                continue
            ok, why = UsdSkel.Topology(joints).Validate()
            if not ok:
                yield Finding(why, prim=str(s.GetPath()), hint=self.hint)


class _MatrixCount(Rule):
    attr = ""

    def check(self, ctx, params):
        for s in ctx.skeletons:
            n = len(ctx.skeleton_joints(s))
            a = s.GetPrim().GetAttribute(self.attr)
            value = a.Get() if a else None
            if value is None:
                yield Finding(f"{self.attr} is not authored", prim=str(s.GetPath()), hint=self.hint)
            elif len(value) != n:
                yield Finding(
                    f"{self.attr} has {len(value)} matrices for {n} joints",
                    prim=str(s.GetPath()),
                    hint=self.hint,
                )


@register
class BindCount(_MatrixCount):
    id = "skel.bind.count"
    attr = "bindTransforms"
    summary = "bindTransforms is authored with one world matrix per joint."
    doc = """
    Blender and Unity build the bind pose (inverse bind matrices) from bindTransforms; without
    them skinning is undefined. Source: engine-rules.md P1c skel.bind.count (blender
    usd_skel_convert.cc; Unity SkeletonImporter.cs), P4 unity.skel.bind_transforms.
    """
    hint = "Author bindTransforms: the world-space matrix of every joint at bind time."


@register
class RestCount(_MatrixCount):
    id = "skel.rest.count"
    attr = "restTransforms"
    summary = "restTransforms is authored with one local matrix per joint."
    doc = """
    Without restTransforms a skeleton cannot be evaluated unless an animation drives every
    joint: `ComputeJointLocalTransforms(atRest=True)` returns [] (verified usd-core 26.11) and
    importers put the joints at the origin (maya-usd #603).
    Source: engine-rules.md §0.5, P1c skel.rest.count, §4 pain point 1.
    """
    hint = "Author restTransforms: the parent-relative matrix of every joint at rest."


@register
class BindNoMirror(Rule):
    id = "skel.bind.no_mirror"
    summary = "Bind matrices are rigid: orthonormal rotation, positive determinant."
    doc = """
    A mirrored (negative-determinant) or sheared bind matrix makes Blender import the
    armature but skip its animation ("negative determinants"), and breaks quaternion skinning
    in engines. Source: engine-rules.md P1c skel.xform.orthonormal, P5 blender.skel.no_negative_det
    (blender usd_skel_convert.cc; Blender issue 82930), §4 pain point 11.
    """
    hint = "Bake scale/mirroring into the mesh; keep joint matrices rotation + translation."
    params: ClassVar[dict] = {"tolerance": 1e-3}

    def check(self, ctx, params):
        import numpy as np

        tol = float(params["tolerance"])
        for s in ctx.skeletons:
            bind = s.GetBindTransformsAttr().Get()
            if not bind:
                continue
            m = arr(bind).reshape(-1, 4, 4)[:, :3, :3]  # row-vector convention: rows = axes
            det = np.linalg.det(m)
            ortho = np.abs(m @ np.swapaxes(m, 1, 2) - np.eye(3)).max(axis=(1, 2))
            joints = ctx.skeleton_joints(s)
            for i in np.flatnonzero((det <= 0) | (ortho > tol))[:10]:
                name = joints[i] if i < len(joints) else f"#{i}"
                why = "negative determinant (mirrored)" if det[i] <= 0 else "not orthonormal"
                yield Finding(
                    f"bind matrix of joint {name!r} is {why}", prim=str(s.GetPath()), hint=self.hint
                )


@register
class BindingResolves(Rule):
    id = "skel.binding_resolves"
    summary = (
        "Every skinned prim binds to a Skeleton, and its skel:joints name that skeleton's joints."
    )
    doc = """
    A mesh with joint influences whose `skel:skeleton` is missing or targets something that
    is not a Skeleton imports as a static mesh; a `skel:joints` entry that the skeleton lacks
    silently drops influences. Source: engine-rules.md P1c; P4 unity.skel.joint_subset
    (usd-unity-sdk PR #335); UsdSkel BindingAPI docs.
    """
    hint = "Point skel:skeleton at the character's Skeleton; use joint names from it."

    def check(self, ctx, params):
        for prim, _api in ctx.skinned:
            skel = ctx.bound_skeleton(prim)
            if skel is None:
                yield Finding(
                    "skinned prim does not resolve a Skeleton (skel:skeleton)",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )
                continue
            attr = prim.GetAttribute("skel:joints")
            if attr and attr.HasAuthoredValue():
                have = set(ctx.skeleton_joints(skel))
                missing = [str(j) for j in attr.Get() or [] if str(j) not in have]
                if missing:
                    yield Finding(
                        f"skel:joints names joints the skeleton lacks: {missing[:5]}",
                        prim=str(prim.GetPath()),
                        hint=self.hint,
                    )


@register
class InfluenceShape(Rule):
    id = "skel.influence.primvar_shape"
    summary = (
        "jointIndices/jointWeights share elementSize and vertex interpolation, one tuple per point."
    )
    doc = """
    Both influence primvars must have the same elementSize and interpolation (`vertex`, or
    `constant` for rigid binding) and exactly points × elementSize values. Blender rejects
    faceVarying influences and Unity throws on mismatched sizes.
    Source: engine-rules.md P1c skel.influence.primvar_shape; P5 blender.skel.weights_shape
    (usd_skel_convert.cc); P4 unity.skel.influences_present (SkeletonImporter.cs).
    """
    hint = "Author both primvars with interpolation 'vertex' and the same elementSize."

    def check(self, ctx, params):
        for prim, _api in ctx.skinned:
            yield from self.check_prim(ctx, prim)

    def check_prim(self, ctx, prim):
        from pxr import UsdGeom, UsdSkel

        api = UsdSkel.BindingAPI(prim)
        ip, wp = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
        path = str(prim.GetPath())
        if not (ip and ip.HasAuthoredValue()) or not (wp and wp.HasAuthoredValue()):
            yield Finding(
                "jointIndices and jointWeights must both be authored", prim=path, hint=self.hint
            )
            return
        ki, kw = ip.GetElementSize(), wp.GetElementSize()
        ii, iw = ip.GetInterpolation(), wp.GetInterpolation()
        if ki != kw or ki < 1:
            yield Finding(
                f"elementSize differs or is < 1: indices {ki}, weights {kw}",
                prim=path,
                hint=self.hint,
            )
            return
        if ii != iw or ii not in ("vertex", "constant"):
            yield Finding(
                f"interpolation must be vertex (or constant), same on both: indices "
                f"{ii}, weights {iw}",
                prim=path,
                hint=self.hint,
            )
            return
        ni, nw = len(ip.Get()), len(wp.Get())
        npts = (
            len(UsdGeom.PointBased(prim).GetPointsAttr().Get() or [])
            if prim.IsA(UsdGeom.PointBased)
            else None
        )
        want = ki if ii == "constant" else (npts * ki if npts is not None else ni)
        if ni != want or nw != want:
            yield Finding(
                f"{ni} indices / {nw} weights, expected {want} "
                f"({'1' if ii == 'constant' else npts} × elementSize {ki})",
                prim=path,
                hint=self.hint,
            )


@register
class IndicesInRange(Rule):
    id = "skel.influence.indices_in_range"
    summary = "Every joint index addresses a joint of the mesh's joint order."
    doc = """
    Indices index `skel:joints` if authored, else the skeleton's joints. Any out-of-range
    index aborts skinning for the whole mesh in Blender and reads garbage on GPUs.
    Source: engine-rules.md P1c skel.influence.indices_in_range (UsdSkel.BindingAPI.
    ValidateJointIndices, verified), P5 blender.skel.indices_oob.
    """
    hint = "Re-export the influences against the skeleton's joint order."

    def check(self, ctx, params):
        from pxr import UsdSkel

        for prim, api in ctx.skinned:
            order = ctx.mesh_joint_order(prim)
            ind = api.GetJointIndicesPrimvar().Get() if api.GetJointIndicesPrimvar() else None
            if order is None or ind is None:
                continue
            ok, why = UsdSkel.BindingAPI.ValidateJointIndices(ind, len(order))
            if not ok:
                yield Finding(why, prim=str(prim.GetPath()), hint=self.hint)


def _influence_primvars(stage):
    """(indices, weights) primvars of every prim authoring both, for the weight fixers."""
    from pxr import UsdSkel

    for prim in stage.Traverse():
        api = UsdSkel.BindingAPI(prim)
        ip, wp = api.GetJointIndicesPrimvar(), api.GetJointWeightsPrimvar()
        if ip and wp and ip.HasAuthoredValue() and wp.HasAuthoredValue():
            yield ip, wp


class _WeightRule(Rule):
    """Base for rules reading well-shaped influences."""

    def each(self, ctx):
        for prim, _api in ctx.skinned:
            if not _shape_ok(ctx, prim):
                continue
            inf = influences(prim)
            if inf is not None:
                yield prim, *inf


@register
class Normalized(_WeightRule):
    id = "skel.influence.normalized"
    summary = "Each vertex's joint weights sum to 1."
    doc = """
    Unity's importer passes weights through unnormalised ("TODO: investigate normalization"),
    UE and three.js renormalise differently, so a mesh whose weights do not sum to 1 deforms
    differently per engine. glTF requires a sum of 1 within 2e-7 per non-zero weight.
    Source: engine-rules.md P1c skel.influence.normalized, P4 unity.skel.weights_sorted_normalized.
    """
    hint = "Normalise the weights (wakeup validate --fix uses UsdSkel.NormalizeWeights)."
    params: ClassVar[dict] = {"tolerance": 1e-5}

    def check(self, ctx, params):
        import numpy as np

        tol = float(params["tolerance"])
        for prim, _idx, w, _k in self.each(ctx):
            err = np.abs(w.sum(1) - 1.0)
            bad = int((err > tol).sum())
            if bad:
                yield Finding(
                    f"{bad} of {len(w)} vertices' weights do not sum to 1 (worst {err.max():.3g})",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        from pxr import UsdSkel, Vt

        n = 0
        for _ip, wp in _influence_primvars(stage):
            w = Vt.FloatArray(wp.Get())
            if UsdSkel.NormalizeWeights(w, wp.GetElementSize()):
                wp.Set(w)
                n += 1
        return n


@register
class Sorted(_WeightRule):
    id = "skel.influence.sorted"
    summary = "Each vertex's influences are sorted by weight, largest first."
    doc = """
    Unity's Mesh.SetBoneWeights requires the influences of each vertex sorted most-significant
    first, and engines that keep only the first N slots drop the wrong ones otherwise.
    Source: engine-rules.md P1c skel.influence.sorted, P4 unity.skel.weights_sorted_normalized
    (docs.unity3d.com Mesh.SetBoneWeights).
    """
    hint = "Sort influences (wakeup validate --fix uses UsdSkel.SortInfluences)."

    def check(self, ctx, params):
        import numpy as np

        for prim, _idx, w, k in self.each(ctx):
            if k < 2:
                continue
            bad = int((np.diff(w, axis=1) > 1e-7).any(1).sum())
            if bad:
                yield Finding(
                    f"{bad} vertices have influences not sorted by descending weight",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        from pxr import UsdSkel, Vt

        n = 0
        for ip, wp in _influence_primvars(stage):
            i, w = Vt.IntArray(ip.Get()), Vt.FloatArray(wp.Get())
            if UsdSkel.SortInfluences(i, w, ip.GetElementSize()):
                ip.Set(i)
                wp.Set(w)
                n += 1
        return n


@register
class NonNegative(_WeightRule):
    id = "skel.influence.nonneg"
    summary = "No joint weight is negative."
    doc = """
    Negative weights invert a bone's pull; glTF forbids them (ACCESSOR_WEIGHTS_NEGATIVE) and
    the conversion to GLB fails. Source: engine-rules.md P1c skel.influence.nonneg,
    P7 gltf.skin.weights_nonneg.
    """
    hint = "Clamp negative weights to 0 and renormalise."

    def check(self, ctx, params):
        for prim, _idx, w, _k in self.each(ctx):
            bad = int((w < 0).any(1).sum())
            if bad:
                yield Finding(
                    f"{bad} vertices have negative weights (min {w.min():.3g})",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )


@register
class MaxInfluences(_WeightRule):
    id = "skel.influence.max"
    summary = "At most the profile's number of influences per vertex (elementSize)."
    doc = """
    Engines cap bone influences per vertex: three.js, Scene Viewer and Cesium 4, Unity's
    default quality 4, Godot 4 8, UE4 8 (UE5 12). USD stores a uniform count per mesh
    (elementSize); importers with a lower cap drop the extra slots without renormalising.
    Source: engine-rules.md P7 cross.max_influences, three.influences, sceneviewer.limits,
    P3 ue.skel.influences, P4 unity.skel.max_bones_per_vertex.
    """
    hint = "Keep the strongest N, renormalised (--fix uses UsdSkel.ResizeInfluences)."
    params: ClassVar[dict] = {"max": 4}

    def check(self, ctx, params):
        limit = int(params["max"])
        for prim, _idx, w, k in self.each(ctx):
            if k > limit:
                used = int((w > 0).sum(1).max()) if len(w) else 0
                yield Finding(
                    f"{k} influences per vertex (up to {used} non-zero) > {limit}",
                    prim=str(prim.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        from pxr import UsdSkel, Vt

        limit, n = int(params["max"]), 0
        for ip, wp in _influence_primvars(stage):
            k = ip.GetElementSize()
            if k <= limit:
                continue
            i, w = Vt.IntArray(ip.Get()), Vt.FloatArray(wp.Get())
            UsdSkel.SortInfluences(i, w, k)
            UsdSkel.ResizeInfluences(i, k, limit)
            UsdSkel.ResizeInfluences(w, k, limit)  # resizing weights renormalises
            ip.Set(i)
            wp.Set(w)
            ip.SetElementSize(limit)
            wp.SetElementSize(limit)
            n += 1
        return n


@register
class GeomBind(Rule):
    id = "skel.geom_bind"
    severity = Severity.WARNING
    summary = "Skinned meshes author primvars:skel:geomBindTransform (identity is fine)."
    doc = """
    geomBindTransform says in which space the mesh was bound; when it is missing importers
    guess (identity in UsdSkel, the mesh's world transform in some DCC round trips) and
    characters come in offset. Source: engine-rules.md P1c skel.geom_bind (maya-usd PR #2277),
    §4 pain point 10.
    """
    hint = "Author primvars:skel:geomBindTransform (identity when points are in skeleton space)."

    def check(self, ctx, params):
        for prim, api in ctx.skinned:
            if not api.GetGeomBindTransformAttr().HasAuthoredValue():
                yield Finding(
                    "geomBindTransform is not authored", prim=str(prim.GetPath()), hint=self.hint
                )

    def fix(self, stage, params):
        from pxr import Gf, UsdSkel

        n = 0
        for prim in stage.Traverse():
            api = UsdSkel.BindingAPI(prim)
            if prim.HasAttribute("primvars:skel:jointIndices") and not (
                api.GetGeomBindTransformAttr().HasAuthoredValue()
            ):
                api.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
                n += 1
        return n


@register
class MaxJoints(Rule):
    id = "skel.max_joints"
    summary = "A skeleton has at most the profile's number of joints."
    doc = """
    Bone indices are 8-bit in many runtimes: Unreal renders at most 256 bones per mesh section
    without "16-bit bone index", Google Scene Viewer allows 254 joints including unweighted
    ones. Source: engine-rules.md P3 ue.skel.bones_per_section, P7 sceneviewer.limits.
    """
    hint = "Remove helper/unweighted joints or split the mesh into sections."
    params: ClassVar[dict] = {"max": 256}

    def check(self, ctx, params):
        limit = int(params["max"])
        for s in ctx.skeletons:
            n = len(ctx.skeleton_joints(s))
            if n > limit:
                yield Finding(f"{n} joints > {limit}", prim=str(s.GetPath()), hint=self.hint)


@register
class AnimJointsMatch(Rule):
    id = "skel.anim.joints_match"
    summary = "A bound SkelAnimation's joints are joints of the skeleton (same path tokens)."
    doc = """
    Animation channels map to skeleton joints by their path tokens; an extra prefix such as
    `Armature/` or `mixamorig:` maps nothing and RealityKit shows a T-pose.
    Source: engine-rules.md P1c skel.anim.joints_match (preflight.reality2713
    "skeleton-path-mismatch"), §4 pain point 5.
    """
    hint = "Rename the animation's joints to the skeleton's joint paths."

    def check(self, ctx, params):
        from pxr import UsdSkel

        for s in ctx.skeletons:
            src = UsdSkel.BindingAPI(s.GetPrim()).GetAnimationSourceRel()
            for target in src.GetTargets() if src else []:
                prim = ctx.stage.GetPrimAtPath(target)
                if not prim or not prim.IsA(UsdSkel.Animation):
                    continue
                have = set(ctx.skeleton_joints(s))
                joints = [str(j) for j in UsdSkel.Animation(prim).GetJointsAttr().Get() or []]
                missing = [j for j in joints if j not in have]
                if missing or not joints:
                    yield Finding(
                        f"{len(missing)} of {len(joints)} animation joints are not in "
                        f"{s.GetPath()}: {missing[:3]}",
                        prim=str(target),
                        hint=self.hint,
                    )


@register
class AnimComponents(Rule):
    id = "skel.anim.all_components"
    severity = Severity.WARNING
    summary = "A SkelAnimation authors translations, rotations and scales."
    doc = """
    A joint transform is composed from all three channels; when one is missing, importers
    fill it differently (identity, rest pose, or drop the clip). UsdSkel best practice is to
    author all three. Source: engine-rules.md P1c skel.anim.all_components.
    """
    hint = "Author translations, rotations and scales on the SkelAnimation."

    def check(self, ctx, params):
        for a in ctx.animations:
            missing = [
                n
                for n, attr in (
                    ("translations", a.GetTranslationsAttr()),
                    ("rotations", a.GetRotationsAttr()),
                    ("scales", a.GetScalesAttr()),
                )
                if not attr.HasAuthoredValue()
            ]
            if missing:
                yield Finding(
                    f"missing {', '.join(missing)}", prim=str(a.GetPath()), hint=self.hint
                )


@register
class AnimValues(Rule):
    id = "skel.anim.values"
    summary = "SkelAnimation samples are finite, unit quaternions, one per animated joint."
    doc = """
    Each time sample of translations/rotations/scales needs exactly one value per animation
    joint; a short array or a NaN makes UsdSkel refuse the sample and engines import a
    broken clip. Rotations must be unit quaternions. Source: UsdSkel SkelAnimation schema;
    engine-rules.md §1.3 (SkeletonQuery evaluation).
    """
    hint = "Re-bake the clip with one finite value per joint per frame."

    def check(self, ctx, params):
        import numpy as np

        for a in ctx.animations:
            n = len(a.GetJointsAttr().Get() or [])
            for name, attr, width in (
                ("translations", a.GetTranslationsAttr(), 3),
                ("rotations", a.GetRotationsAttr(), 4),
                ("scales", a.GetScalesAttr(), 3),
            ):
                times = attr.GetTimeSamples() or ([None] if attr.HasAuthoredValue() else [])
                for t in times:
                    v = attr.Get(t) if t is not None else attr.Get()
                    if v is None:
                        continue
                    if len(v) != n:
                        yield Finding(
                            f"{name} at time {t}: {len(v)} values for {n} joints",
                            prim=str(a.GetPath()),
                            hint=self.hint,
                        )
                        break
                    # quaternions read as (i, j, k, real) rows, straight from the buffer:
                    # finiteness and length do not depend on the order
                    x = arr(v).reshape(-1, width)
                    if not np.isfinite(x).all():
                        yield Finding(
                            f"{name} at time {t}: non-finite values",
                            prim=str(a.GetPath()),
                            hint=self.hint,
                        )
                        break
                    if width == 4 and len(x) and np.abs(np.linalg.norm(x, axis=1) - 1).max() > 1e-3:
                        yield Finding(
                            f"rotations at time {t}: not unit quaternions",
                            prim=str(a.GetPath()),
                            hint=self.hint,
                        )
                        break


@register
class AnimBinding(Rule):
    id = "skel.anim.binding"
    summary = "A SkelAnimation is bound (skel:animationSource) and the source is a SkelAnimation."
    doc = """
    Importers only play the animation bound through `skel:animationSource` (Blender imports
    only that one; UE and Unity likewise); an asset whose clip is not bound imports in its rest
    pose, and a source that is not a SkelAnimation is an error. Source: engine-rules.md P1c
    skel.anim.binding (OpenUSD #2621, #3532), P5 blender.anim.single_source, §4 pain point 3.
    """
    hint = (
        "Bind the clip: UsdSkel.BindingAPI(skeleton).CreateAnimationSourceRel().SetTargets([anim])."
    )

    def check(self, ctx, params):
        from pxr import UsdSkel

        bound = False
        for p in ctx.prims:
            rel = p.GetRelationship("skel:animationSource")
            if not rel or not rel.GetTargets():
                continue
            for t in rel.GetTargets():
                target = ctx.stage.GetPrimAtPath(t)
                if not target or not target.IsA(UsdSkel.Animation):
                    yield Finding(
                        f"skel:animationSource targets {t}, which is not a SkelAnimation",
                        prim=str(p.GetPath()),
                        hint=self.hint,
                    )
                else:
                    bound = True
        if ctx.animations and not bound and ctx.skeletons:
            yield Finding(
                f"{len(ctx.animations)} SkelAnimation(s) but none is bound",
                prim=str(ctx.animations[0].GetPath()),
                hint=self.hint,
            )


@register
class RootExtent(Rule):
    id = "skel.root.extent"
    severity = Severity.WARNING
    summary = "An authored SkelRoot extent is the one UsdSkel computes, at every authored time."
    doc = """
    Renderers and engines cull and frame a skinned character by its SkelRoot's extent. One
    authored from the bind pose (or stale) is too small once the clip moves the limbs, and
    the character pops out of view at some camera angles; one too big frames it badly. The
    reference is UsdSkel's own extent computation for the SkelRoot
    (UsdGeom.Boundable.ComputeExtentFromPlugins), compared at each authored time sample (at
    the default time for a static extent; whether an animated root is sampled at all is
    skel.root.extent_samples). NVIDIA's ExtentsChecker (VG.002) compares the same values.
    Source: engine-rules.md P1c geom.extent, P6 ov.extents.
    """
    hint = "Author UsdSkel's computed extent at every frame of the clip (wakeup validate --fix)."
    params: ClassVar[dict] = {"tolerance": 1e-3, "max_samples": 48}

    def check(self, ctx, params):
        import numpy as np
        from pxr import Usd, UsdGeom, UsdSkel

        tol, most = float(params["tolerance"]), int(params["max_samples"])
        for p in ctx.prims:
            if not p.IsA(UsdSkel.Root):
                continue
            attr = UsdGeom.Boundable(p).GetExtentAttr()
            if not attr.HasAuthoredValue():
                continue
            samples = attr.GetTimeSamples()
            times = [Usd.TimeCode(t) for t in samples[:: max(1, len(samples) // most)]]
            for t in times or [Usd.TimeCode.Default()]:
                have = attr.Get(t)
                want = UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(p), t)
                if have is None or want is None or len(have) != 2 or len(want) != 2:
                    continue
                h, w = arr(have).reshape(2, 3), arr(want).reshape(2, 3)
                off = float(np.abs(h - w).max())
                if off > tol:
                    when = "default time" if t.IsDefault() else f"time {t.GetValue():g}"
                    yield Finding(
                        f"at {when} the authored extent is {off:.3g} off the one UsdSkel "
                        f"computes ({w.round(4).tolist()})",
                        prim=str(p.GetPath()),
                        hint=self.hint,
                    )
                    break

    def fix(self, stage, params):
        return author_computed_root_extents(stage)


@register
class RootExtentSamples(Rule):
    id = "skel.root.extent_samples"
    severity = Severity.WARNING
    summary = "An animated SkelRoot's authored extent is sampled at every time its animation is."
    doc = """
    A skinned character's bounds change every frame. A static extent on an animated
    SkelRoot is right for one pose at most: engines and renderers that trust it cull the
    character while a limb is still in view, and NVIDIA's ExtentsChecker (VG.002) fails the
    asset ("Incorrect extent value for prim at multiple times"). The extent must be authored
    at each time sample of the bound animation (in the clip's variant when the clip is a
    variant); the model's extentsHint can carry the union for consumers that want one box.
    Source: NVIDIA asset validator ExtentsChecker (engine-rules.md P6 ov.extents).
    """
    hint = (
        "Author UsdSkel's computed extent at every time sample of the bound animation "
        "(wakeup validate --fix)."
    )

    def check(self, ctx, params):
        from pxr import UsdGeom, UsdSkel

        for p in ctx.prims:
            if not p.IsA(UsdSkel.Root):
                continue
            attr = UsdGeom.Boundable(p).GetExtentAttr()
            if not attr.HasAuthoredValue():
                continue
            anim = animation_times(p)
            if len(anim) < 2:
                continue
            missing = sorted(set(anim) - set(attr.GetTimeSamples()))
            if missing:
                yield Finding(
                    f"the bound animation has {len(anim)} time samples; the extent is not "
                    f"authored at {len(missing)} of them (first {missing[0]:g})",
                    prim=str(p.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        return author_computed_root_extents(stage)


def animation_times(root_prim) -> list[float]:
    """Time samples of the joint animations bound to the skeletons under `root_prim`."""
    from pxr import Usd, UsdSkel

    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(root_prim), Usd.PrimAllPrimsPredicate)
    times: set[float] = set()
    for p in Usd.PrimRange(root_prim):
        if p.IsA(UsdSkel.Skeleton):
            query = cache.GetSkelQuery(UsdSkel.Skeleton(p))
            anim = query.GetAnimQuery() if query else None
            if anim:
                times.update(anim.GetJointTransformTimeSamples())
    return sorted(times)


def author_computed_root_extents(stage) -> int:
    """Replace every authored SkelRoot extent by UsdSkel's computed one, at each time sample
    of its animation (at the default time without one); returns how many roots changed."""
    from pxr import Usd, UsdGeom, UsdSkel

    n = 0
    for p in stage.Traverse():
        if not p.IsA(UsdSkel.Root):
            continue
        attr = UsdGeom.Boundable(p).GetExtentAttr()
        if not attr.HasAuthoredValue():
            continue
        times = [Usd.TimeCode(t) for t in animation_times(p)] or [Usd.TimeCode.Default()]
        boxes = [
            (t, UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(p), t)) for t in times
        ]
        attr.Clear()
        for t, box in boxes:
            if box is not None:
                attr.Set(box, t)
        n += 1
    return n
