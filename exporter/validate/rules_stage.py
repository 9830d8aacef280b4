"""Stage metadata and mesh geometry rules (custom: not in pxr.UsdValidation 26.11)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import Rule, register

if TYPE_CHECKING:
    import numpy as np


def arr(value, dtype=None) -> np.ndarray:
    """A Vt array (or None) as numpy (float64 unless `dtype`)."""
    import numpy as np

    dtype = np.float64 if dtype is None else dtype
    if value is None:
        return np.zeros(0, dtype)
    return np.asarray(value, dtype=dtype)


def topology_ok(mesh) -> bool:
    from pxr import UsdGeom

    counts = mesh.GetFaceVertexCountsAttr().Get()
    indices = mesh.GetFaceVertexIndicesAttr().Get()
    points = mesh.GetPointsAttr().Get()
    if counts is None or indices is None or points is None:
        return False
    return bool(UsdGeom.Mesh.ValidateTopology(indices, counts, len(points))[0])


def expected_count(mesh, interpolation: str) -> int | None:
    """How many values a primvar of `interpolation` needs on `mesh` (None: any)."""
    points = mesh.GetPointsAttr().Get() or []
    counts = mesh.GetFaceVertexCountsAttr().Get() or []
    indices = mesh.GetFaceVertexIndicesAttr().Get() or []
    return {
        "constant": 1,
        "uniform": len(counts),
        "vertex": len(points),
        "varying": len(points),
        "faceVarying": len(indices),
    }.get(interpolation)


@register
class KindComponent(Rule):
    id = "stage.kind_component"
    severity = Severity.WARNING
    summary = "The default prim is a model: kind = component."
    doc = """
    Pipelines find assets through the model hierarchy: an asset's root prim should have
    `kind = "component"` (NVIDIA KindChecker; DESIGN.md "USD pipeline manners").
    Source: engine-rules.md P6 ov.kind.
    """
    hint = 'Set kind = "component" on the default prim (Usd.ModelAPI(prim).SetKind).'

    def check(self, ctx, params):
        from pxr import Usd

        prim = ctx.stage.GetDefaultPrim()
        if not prim:
            return  # usdValidation:StageMetadataChecker reports the missing defaultPrim
        kind = Usd.ModelAPI(prim).GetKind()
        if kind != "component":
            yield Finding(
                f"default prim kind is {kind or 'not set'!r}, expected 'component'",
                prim=str(prim.GetPath()),
                hint=self.hint,
            )

    def fix(self, stage, params):
        from pxr import Usd

        prim = stage.GetDefaultPrim()
        if prim:
            Usd.ModelAPI(prim).SetKind("component")
            return 1
        return 0


@register
class AssetInfo(Rule):
    id = "stage.asset_info"
    severity = Severity.WARNING
    summary = "The default prim carries assetInfo name and identifier."
    doc = """
    `assetInfo` (name, identifier, version) on the root prim lets asset-management tools and
    Omniverse track where an asset came from. Source: DESIGN.md "USD pipeline manners";
    OpenUSD UsdModelAPI asset info.
    """
    hint = "Author assetInfo with Usd.ModelAPI(prim).SetAssetName / SetAssetIdentifier."

    def check(self, ctx, params):
        from pxr import Usd

        prim = ctx.stage.GetDefaultPrim()
        if not prim:
            return
        model = Usd.ModelAPI(prim)
        missing = [
            k
            for k, v in (("name", model.GetAssetName()), ("identifier", model.GetAssetIdentifier()))
            if not v
        ]
        if missing:
            yield Finding(
                f"assetInfo lacks {', '.join(missing)}", prim=str(prim.GetPath()), hint=self.hint
            )


@register
class TimeCodes(Rule):
    id = "stage.time_codes_per_second"
    severity = Severity.WARNING
    summary = "A stage with time samples authors timeCodesPerSecond on its root layer."
    doc = """
    Animation plays at `timeCodesPerSecond` frames per second; left unset it defaults to 24,
    so a 30 fps clip plays 20 % slow in engines that honour it. NVIDIA requirement UN.005.
    Source: engine-rules.md P6 ov.units (UN.005).
    """
    hint = "Set the root layer's timeCodesPerSecond (stage.SetTimeCodesPerSecond(fps))."

    def check(self, ctx, params):
        if ctx.stage.GetRootLayer().HasTimeCodesPerSecond():
            return
        for p in ctx.prims:
            for a in p.GetAttributes():
                if a.GetNumTimeSamples() > 1:
                    yield Finding(
                        "time samples are authored but timeCodesPerSecond is not",
                        prim=str(p.GetPath()),
                        hint=self.hint,
                    )
                    return


@register
class PointsFinite(Rule):
    id = "geom.points_finite"
    summary = "Mesh points are finite (no NaN or infinity)."
    doc = """
    A single NaN point poisons bounds, BVHs and skinning in every engine (the mesh vanishes
    or the importer rejects it). Source: NVIDIA PointsPrecision checks (engine-rules.md P6
    ov.precision); glTF spec (accessor values must be finite).
    """
    hint = "Re-export; the source tool wrote NaN/inf vertex positions."

    def check(self, ctx, params):
        import numpy as np

        for m in ctx.meshes:
            p = arr(m.GetPointsAttr().Get()).reshape(-1, 3) if m.GetPointsAttr().Get() else None
            if p is not None and not np.isfinite(p).all():
                bad = int((~np.isfinite(p).all(1)).sum())
                yield Finding(
                    f"{bad} point(s) are NaN or infinite", prim=str(m.GetPath()), hint=self.hint
                )


@register
class Extent(Rule):
    id = "geom.extent"
    severity = Severity.WARNING
    summary = "Meshes author an extent that contains their points."
    doc = """
    Engines cull and frame with `extent`; a missing or stale extent makes a character vanish
    at some camera angles. NVIDIA ExtentsChecker (VG.002) fails meshes without one.
    Source: engine-rules.md P1c geom.extent, P6 ov.extents.
    """
    hint = "Compute it with UsdGeom.Boundable.ComputeExtentFromPlugins and author it."
    params: ClassVar[dict] = {"tolerance": 1e-4}

    def check(self, ctx, params):
        import numpy as np

        tol = float(params["tolerance"])
        for m in ctx.meshes:
            ext = m.GetExtentAttr().Get()
            pts = m.GetPointsAttr().Get()
            if not pts:
                continue
            p = arr(pts).reshape(-1, 3)
            p = p[np.isfinite(p).all(1)]
            if ext is None or len(ext) != 2:
                yield Finding("extent is not authored", prim=str(m.GetPath()), hint=self.hint)
                continue
            lo, hi = arr(ext).reshape(2, 3)
            if len(p) and ((p.min(0) < lo - tol).any() or (p.max(0) > hi + tol).any()):
                yield Finding(
                    f"extent {lo.tolist()}..{hi.tolist()} does not contain the points "
                    f"({p.min(0).round(4).tolist()}..{p.max(0).round(4).tolist()})",
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        from pxr import Usd, UsdGeom

        n = 0
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.Mesh):
                m = UsdGeom.Mesh(prim)
                ext = UsdGeom.Boundable.ComputeExtentFromPlugins(m, Usd.TimeCode.Default())
                if ext is not None:
                    m.CreateExtentAttr().Set(ext)
                    n += 1
        return n


@register
class Topology(Rule):
    id = "geom.topology"
    summary = "Mesh topology is valid: face counts match indices, indices address points."
    doc = """
    faceVertexCounts must sum to len(faceVertexIndices), every count must be ≥ 3 and every
    index must address a point (UsdGeom.Mesh.ValidateTopology). Importers crash or drop the
    mesh otherwise. Source: NVIDIA ValidateTopologyChecker (engine-rules.md P6 ov.topology).
    """
    hint = "Re-export the mesh; its index buffer is corrupt."

    def check(self, ctx, params):
        import numpy as np
        from pxr import UsdGeom

        for m in ctx.meshes:
            counts = m.GetFaceVertexCountsAttr().Get()
            indices = m.GetFaceVertexIndicesAttr().Get()
            points = m.GetPointsAttr().Get()
            if points is None or counts is None or indices is None:
                yield Finding(
                    "points, faceVertexCounts or faceVertexIndices is not authored",
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )
                continue
            ok, why = UsdGeom.Mesh.ValidateTopology(indices, counts, len(points))
            if not ok:
                yield Finding(why, prim=str(m.GetPath()), hint=self.hint)
            elif len(counts) and int(np.min(arr(counts, np.int64))) < 3:
                yield Finding(
                    "a face has fewer than 3 vertices", prim=str(m.GetPath()), hint=self.hint
                )


@register
class Normals(Rule):
    id = "geom.normals"
    severity = Severity.WARNING
    summary = "Authored normals are finite, unit length and as many as their interpolation needs."
    doc = """
    Wrong-sized normal arrays are rejected by Unity's and Blender's importers; non-unit or
    NaN normals shade black. Source: engine-rules.md P1c geom.normals (NVIDIA NormalsExist /
    NormalsValid checkers), P2 arkit.mesh_primvar_counts.
    """
    hint = "Recompute normals (unit length, vertex or faceVarying interpolation)."
    params: ClassVar[dict] = {"unit_tolerance": 1e-3}

    def check(self, ctx, params):
        import numpy as np
        from pxr import UsdGeom

        for m in ctx.meshes:
            pv = UsdGeom.PrimvarsAPI(m).GetPrimvar("normals")
            if pv and pv.HasAuthoredValue():
                values, interp, indexed = pv.Get(), pv.GetInterpolation(), pv.IsIndexed()
                count = len(pv.GetIndices()) if indexed else len(values or [])
            else:
                values = m.GetNormalsAttr().Get()
                if values is None:
                    continue
                interp, count = m.GetNormalsInterpolation(), len(values)
            if not topology_ok(m):
                continue
            want = expected_count(m, interp)
            if want is not None and count != want:
                yield Finding(
                    f"{count} normals for {interp} interpolation, expected {want}",
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )
                continue
            n = arr(values).reshape(-1, 3)
            length = np.linalg.norm(n, axis=1)
            bad = ~np.isfinite(length) | (np.abs(length - 1) > float(params["unit_tolerance"]))
            if bad.any():
                yield Finding(
                    f"{int(bad.sum())} normal(s) are not finite unit vectors",
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )


@register
class PrimvarSizes(Rule):
    id = "geom.primvar_sizes"
    summary = "Every primvar has as many values (or indices) as its interpolation needs."
    doc = """
    A primvar with the wrong number of elements (e.g. 10 uvs on a 40-vertex mesh with vertex
    interpolation) is dropped or crashes importers; Apple's usdARKitChecker warns on it.
    Normals are checked by geom.normals and skin primvars by skel.influence.primvar_shape.
    Source: engine-rules.md P2 arkit.mesh_primvar_counts (usdzconvert/validateMesh.py).
    """
    hint = "Re-export the primvar with one value per point/face/face-vertex as interpolated."

    def check(self, ctx, params):
        import numpy as np
        from pxr import UsdGeom

        for m in ctx.meshes:
            if not topology_ok(m):
                continue
            for pv in UsdGeom.PrimvarsAPI(m).GetPrimvarsWithAuthoredValues():
                name = str(pv.GetPrimvarName())
                if name.startswith("skel:") or name == "normals":
                    continue
                interp = str(pv.GetInterpolation())
                want = expected_count(m, interp)
                if want is None or interp == "constant":
                    continue
                esize = max(1, pv.GetElementSize())
                if pv.IsIndexed():
                    count = len(pv.GetIndices())
                    nvals = len(pv.Get() or [])
                    idx = arr(pv.GetIndices(), np.int64)
                    if len(idx) and (idx.min() < 0 or idx.max() >= nvals):
                        yield Finding(
                            f"primvar {name}: index out of range [0,{nvals})",
                            prim=str(m.GetPath()),
                            hint=self.hint,
                        )
                        continue
                else:
                    val = pv.Get()
                    count = len(val) if val is not None and hasattr(val, "__len__") else 1
                if count != want * esize:
                    yield Finding(
                        f"primvar {name}: {count} values for {interp} interpolation "
                        f"(elementSize {esize}), expected {want * esize}",
                        prim=str(m.GetPath()),
                        hint=self.hint,
                    )


@register
class SubdivisionNone(Rule):
    id = "geom.subdivision_none"
    severity = Severity.WARNING
    summary = 'Game meshes author subdivisionScheme = "none".'
    doc = """
    USD's default subdivisionScheme is catmullClark: usdview and Omniverse then smooth a game
    mesh (and ignore its authored normals), while Unity's importer does not support subdivision
    surfaces. Author "none" on polygonal meshes. Source: engine-rules.md P6 ov.subdiv_explicit
    (SubdivisionSchemeChecker, VG.010), P4 unity.unsupported.
    """
    hint = 'mesh.CreateSubdivisionSchemeAttr("none").'

    def check(self, ctx, params):
        for m in ctx.meshes:
            attr = m.GetSubdivisionSchemeAttr()
            if not attr.HasAuthoredValue() or attr.Get() != "none":
                yield Finding(
                    f"subdivisionScheme is {attr.Get()!r}"
                    + ("" if attr.HasAuthoredValue() else " (not authored)"),
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )

    def fix(self, stage, params):
        from pxr import UsdGeom

        n = 0
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.Mesh):
                UsdGeom.Mesh(prim).CreateSubdivisionSchemeAttr().Set("none")
                n += 1
        return n


@register
class MaxVertices(Rule):
    id = "geom.max_vertices"
    summary = "Each mesh has at most the profile's vertex count (e.g. 65535 for 16-bit indices)."
    doc = """
    Unity builds 16-bit index buffers unless told otherwise, so a mesh with more than 65535
    vertices needs UInt32 indices; mobile budgets are similar (Scene Viewer ~30k).
    Source: engine-rules.md P4 unity.mesh.index_format (docs.unity3d.com IndexFormat.UInt16);
    P7 sceneviewer.limits.
    """
    hint = "Decimate the mesh or split it into several meshes."
    params: ClassVar[dict] = {"max": 65535}

    def check(self, ctx, params):
        limit = int(params["max"])
        for m in ctx.meshes:
            n = len(m.GetPointsAttr().Get() or [])
            if n > limit:
                yield Finding(f"{n} vertices > {limit}", prim=str(m.GetPath()), hint=self.hint)


@register
class Manifold(Rule):
    id = "geom.manifold"
    severity = Severity.WARNING
    summary = "Meshes are manifold: no edge has 3+ faces, no vertex joins two separate fans."
    doc = """
    A non-manifold edge (three or more faces) or vertex (two fans of faces touching at one
    point, a "bowtie") breaks tangent generation, mesh simplification, physics cooking and
    the half-edge structures engines and DCCs build on import; Blender's and Omniverse's
    tools repair or reject them. Borders are fine: an open mesh is manifold when each border
    vertex has one fan. NVIDIA's ManifoldChecker (VG.007) warns on the same definition.
    Source: NVIDIA asset validator VG.007 (engine-rules.md P6 ov.topology).
    """
    hint = (
        "Split each bowtie vertex into one vertex per fan (or give the fans separate UV "
        "charts) and remove duplicated or folded faces."
    )

    def check(self, ctx, params):
        import numpy as np

        from exporter.topology import manifold_defects

        for m in ctx.meshes:
            if not topology_ok(m):
                continue
            counts = arr(m.GetFaceVertexCountsAttr().Get(), np.int64)
            indices = arr(m.GetFaceVertexIndicesAttr().Get(), np.int64)
            defects = manifold_defects(counts, indices, len(m.GetPointsAttr().Get()))
            if not defects.ok:
                yield Finding(
                    f"{len(defects.vertices)} non-manifold vertices, {len(defects.edges)} "
                    f"non-manifold edges (first vertices {defects.vertices[:5].tolist()})",
                    prim=str(m.GetPath()),
                    hint=self.hint,
                )


@register
class NormalsExist(Rule):
    id = "geom.normals_exist"
    severity = Severity.WARNING
    summary = "Polygonal meshes (subdivisionScheme none) author normals."
    doc = """
    A mesh that is not subdivided has no smooth surface to derive normals from: each
    consumer makes up its own (flat facets in Hydra and AR Quick Look, smoothed by an angle
    in Blender and Unity), so one asset shades differently everywhere. Subdivision surfaces
    (catmullClark, loop) need none. NVIDIA's NormalsExistChecker fails such meshes.
    Source: NVIDIA asset validator NormalsExistChecker (engine-rules.md P6 ov.normals).
    """
    hint = "Author vertex normals (wakeup validate --fix computes area-weighted ones)."

    @staticmethod
    def _missing(mesh) -> bool:
        from pxr import UsdGeom

        if mesh.GetSubdivisionSchemeAttr().Get() != UsdGeom.Tokens.none:
            return False
        pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
        return not (pv and pv.HasAuthoredValue()) and not mesh.GetNormalsAttr().HasValue()

    def check(self, ctx, params):
        for m in ctx.meshes:
            if self._missing(m):
                yield Finding("no normals authored", prim=str(m.GetPath()), hint=self.hint)

    def fix(self, stage, params):
        import numpy as np
        from pxr import UsdGeom, Vt

        from exporter.geometry import vertex_normals

        n = 0
        for prim in stage.Traverse():
            m = UsdGeom.Mesh(prim)
            if not m or not self._missing(m) or not topology_ok(m):
                continue
            counts = arr(m.GetFaceVertexCountsAttr().Get(), np.int64)
            indices = arr(m.GetFaceVertexIndicesAttr().Get(), np.int64)
            start = np.repeat(np.cumsum(counts) - counts, np.maximum(counts - 2, 0))
            k = np.concatenate([np.arange(1, c - 1) for c in counts]) if len(counts) else []
            tris = np.stack([indices[start], indices[start + k], indices[start + k + 1]], 1)
            if m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
                tris = tris[:, ::-1]
            normals = vertex_normals(arr(m.GetPointsAttr().Get()), tris)
            m.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(normals))
            m.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
            n += 1
        return n


@register
class TextLayerSize(Rule):
    id = "stage.text_layer_size"
    severity = Severity.WARNING
    summary = "Text (.usda) layers hold no long arrays and no long time-sample series."
    doc = """
    USD parses a text layer completely when it opens it, while a binary crate layer maps
    its arrays and reads them on demand; a .usda with the mesh, skin and animation in it is
    many times slower to open and to compose, and holds every sample in memory. Big data
    belongs in .usdc layers (payloaded or referenced from a small text interface layer).
    The thresholds are NVIDIA's: arrays longer than `max_array` values, attributes with more
    than `max_time_samples` samples. Source: NVIDIA asset validator UsdAsciiPerformanceChecker
    (engine-rules.md P6, Layer rules).
    """
    hint = (
        "Move the arrays and animation into binary .usdc layers (usdcat -o data.usdc) "
        "and payload or reference them from the text layer."
    )
    formats = frozenset({"usda", "usd", "usdz"})
    params: ClassVar[dict] = {"max_array": 64, "max_time_samples": 4}

    def check(self, ctx, params):
        from pxr import Sdf

        max_array, max_samples = int(params["max_array"]), int(params["max_time_samples"])
        for layer in ctx.stage.GetUsedLayers():
            if layer.anonymous or not _is_text(layer):
                continue
            long_arrays, long_series = [], []

            def visit(path, layer=layer, long_arrays=long_arrays, long_series=long_series):
                if not path.IsPropertyPath():
                    return
                spec = layer.GetAttributeAtPath(path)
                if spec is None:
                    return
                times = layer.ListTimeSamplesForPath(path)
                if len(times) > max_samples:
                    long_series.append(path)
                elif spec.typeName.isArray:
                    values = [spec.default] if spec.HasDefaultValue() else []
                    values += [layer.QueryTimeSample(path, t) for t in times]
                    if any(_length(v) > max_array for v in values):
                        long_arrays.append(path)

            layer.Traverse(Sdf.Path.absoluteRootPath, visit)
            if long_arrays or long_series:
                first = [str(p) for p in (long_series + long_arrays)[:3]]
                yield Finding(
                    f"text layer {layer.GetDisplayName()} has {len(long_arrays)} array(s) "
                    f"longer than {max_array} and {len(long_series)} attribute(s) with more "
                    f"than {max_samples} time samples (e.g. {', '.join(first)})",
                    hint=self.hint,
                )


def _is_text(layer) -> bool:
    """Whether `layer` is stored as USD text (.usda, or a .usd whose bytes are text)."""
    fmt = layer.GetFileFormat().formatId
    if fmt == "usda":
        return True
    if fmt != "usd" or not layer.realPath:
        return False
    try:
        with open(layer.realPath, "rb") as f:
            return f.read(5) == b"#usda"
    except OSError:
        return False


def _length(value) -> int:
    try:
        return len(value)
    except TypeError:  # a value block or a scalar
        return 0
