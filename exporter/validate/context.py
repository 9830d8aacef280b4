"""One asset under validation: its raw bytes, its safely opened stage, and query helpers.

Opening is careful because assets come from anywhere: the layer graph is read with Sdf BEFORE
composing, every composition arc and asset path that leaves the asset's folder (or its usdz
package) is recorded, and unless external references are allowed those layers are removed
(sublayers) or muted (references, payloads) so the stage never reads them. A stage that fails
to open is kept as an error message for the ``usd.stage.open`` rule, never raised.
"""

from __future__ import annotations

import os
import posixpath
import re
import struct
import zipfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from exporter.validate.registry import GLTF_FORMATS, USD_FORMATS

FORMATS = {
    ".usda": "usda",
    ".usdc": "usdc",
    ".usd": "usd",
    ".usdz": "usdz",
    ".glb": "glb",
    ".gltf": "gltf",
}
_URL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:(?!\\|/(?!/))")  # scheme: (not a Windows drive)


def asset_format(path: Path) -> str:
    return FORMATS.get(path.suffix.lower(), "unknown")


@dataclass(frozen=True)
class ExternalRef:
    """An asset path that leaves the asset: where it is authored, what it says, where it goes."""

    layer: str
    prim: str | None
    asset_path: str
    resolved: str
    kind: str  # "sublayer" | "reference/payload" | "asset"


class AssetContext:
    """The asset being checked. Rules read from it; only `open_stage` composes anything."""

    def __init__(self, path: Path, allow_external: bool = False, timeout: float | None = None):
        self.path = Path(path)
        self.format = asset_format(self.path)
        self.allow_external = allow_external
        self.timeout = timeout
        self.real = os.path.realpath(self.path)
        self.folder = os.path.dirname(self.real)
        self.stage = None
        self.open_error: str | None = None
        self.externals: list[ExternalRef] = []
        self.skip_stage: str | None = None  # set by a fatal raw rule: why not to open
        self._keep: list = []  # layer handles kept alive while the stage is composed

    # ---------------------------------------------------------------- raw file
    @cached_property
    def head(self) -> bytes:
        with open(self.path, "rb") as f:
            return f.read(64)

    @cached_property
    def size(self) -> int:
        return os.path.getsize(self.path)

    @cached_property
    def zip_infos(self) -> list[zipfile.ZipInfo] | None:
        """Entries of a usdz in file order, or None when it is not a readable zip."""
        try:
            with zipfile.ZipFile(self.path) as z:
                return sorted(z.infolist(), key=lambda i: i.header_offset)
        except (zipfile.BadZipFile, OSError, ValueError, EOFError):
            return None

    def zip_data_offset(self, info: zipfile.ZipInfo) -> int:
        """Offset of an entry's data: after its local header, name and extra field."""
        with open(self.path, "rb") as f:
            f.seek(info.header_offset)
            local = f.read(30)
        if len(local) < 30 or local[:4] != b"PK\x03\x04":
            return -1
        name_len = int.from_bytes(local[26:28], "little")
        extra_len = int.from_bytes(local[28:30], "little")
        return info.header_offset + 30 + name_len + extra_len

    # ---------------------------------------------------------------- containment
    def inside(self, resolved: str) -> bool:
        """Whether a resolved asset path stays inside the asset's folder or package."""
        if not resolved:
            return True
        if self.format == "usdz" or "[" in resolved:
            pkg = self.real if self.format == "usdz" else None
            m = re.match(r"^(.*?)\[(.*)\]$", resolved)
            if m is None:
                return False
            outer, inner = m.group(1), m.group(2)
            if pkg is not None and os.path.realpath(outer) != pkg:
                return False
            norm = posixpath.normpath(inner.replace("\\", "/"))
            if norm.startswith("../") or norm == ".." or norm.startswith("/"):
                return False
            if pkg is None:
                return self.inside(outer)
            return True
        if _URL.match(resolved):
            return False
        real = os.path.realpath(resolved)
        try:
            return os.path.commonpath([real, self.folder]) == self.folder
        except ValueError:
            return False

    # ---------------------------------------------------------------- USD
    def scan_dependencies(self):
        """Walk the layer graph with Sdf (no composition); record assets that leave the asset.

        Returns the root layer. Internal layers are opened (and kept alive) so the stage reuses
        them; external sublayers are dropped from their (in-memory, never saved) layers.
        """
        from pxr import Sdf

        root = _fresh(Sdf.Layer.FindOrOpen(str(self.path)))
        if root is None:
            raise RuntimeError(f"could not open layer {self.path}")
        self._keep.append(root)
        todo, seen = [root], {root.identifier}
        while todo:
            layer = todo.pop()
            subs = list(layer.subLayerPaths)
            for dep in layer.GetCompositionAssetDependencies():
                if not dep:
                    continue
                resolved = _anchor(layer, dep, Sdf.ComputeAssetPathRelativeToLayer(layer, dep))
                kind = "sublayer" if dep in subs else "reference/payload"
                if dep in subs and self._is_external(dep, resolved):
                    # the same path may also be referenced: report both uses
                    self.externals.append(
                        ExternalRef(layer.identifier, None, dep, resolved, "sublayer")
                    )
                    kind = "reference/payload"
                    if not self.allow_external:
                        layer.subLayerPaths.remove(dep)
                    if not _used_as_arc(layer, dep):
                        continue
                if self._is_external(dep, resolved):
                    for prim in _arc_prims(layer, dep) or [None]:
                        self.externals.append(
                            ExternalRef(layer.identifier, prim, dep, resolved, kind)
                        )
                    continue
                if resolved in seen:
                    continue
                seen.add(resolved)
                try:
                    sub = _fresh(Sdf.Layer.FindOrOpen(resolved))
                except Exception:  # reported later by composition / missing-reference rules
                    sub = None
                if sub is not None:
                    self._keep.append(sub)
                    todo.append(sub)
            self._scan_asset_values(layer)
        return root

    def _is_external(self, dep: str, resolved: str) -> bool:
        if os.path.isabs(dep) or _URL.match(dep) or re.match(r"^[a-zA-Z]:[\\/]", dep):
            return True
        return not self.inside(resolved)

    def _scan_asset_values(self, layer) -> None:
        from pxr import Sdf

        asset_types = {Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray}

        def visit(path):
            if not path.IsPropertyPath():
                return
            spec = layer.GetAttributeAtPath(path)
            if spec is None or spec.typeName not in asset_types:
                return
            values = [spec.default] if spec.HasDefaultValue() else []
            values += [layer.QueryTimeSample(path, t) for t in layer.ListTimeSamplesForPath(path)]
            for v in values:
                items = [v] if isinstance(v, Sdf.AssetPath) else list(v or [])
                for a in items:
                    p = a.path if isinstance(a, Sdf.AssetPath) else str(a or "")
                    if not p or "<UDIM>" in p:
                        continue
                    resolved = _anchor(layer, p, Sdf.ComputeAssetPathRelativeToLayer(layer, p))
                    if self._is_external(p, resolved):
                        self.externals.append(
                            ExternalRef(
                                layer.identifier, str(path.GetPrimPath()), p, resolved, "asset"
                            )
                        )

        layer.Traverse(Sdf.Path.absoluteRootPath, visit)

    def open_stage(self) -> None:
        """Compose the stage without ever reading an external layer (unless allowed)."""
        from pxr import Usd

        try:
            root = self.scan_dependencies()
            if self.allow_external or not self.externals:
                self.stage = Usd.Stage.Open(root, Usd.Stage.LoadAll)
            else:
                stage = Usd.Stage.OpenMasked(root, Usd.StagePopulationMask(), Usd.Stage.LoadAll)
                for ext in self.externals:
                    if ext.kind != "asset":  # a layer: references, payloads (and sublayers)
                        stage.MuteLayer(ext.resolved)
                        stage.MuteLayer(ext.asset_path)
                stage.SetPopulationMask(Usd.StagePopulationMask.All())
                self.stage = stage
        except Exception as exc:  # Tf.ErrorException and friends: a reported failure
            self.stage = None
            self.open_error = _short(exc)

    def fork(self) -> AssetContext:
        """A context on the same composed stage with fresh query caches (after the stage
        changed, e.g. another variant selection)."""
        other = AssetContext(self.path, self.allow_external, self.timeout)
        other.stage, other.externals, other._keep = self.stage, self.externals, self._keep
        other.pixar_selected = getattr(self, "pixar_selected", None)
        return other

    @property
    def blocked_externals(self) -> bool:
        return bool(self.externals) and not self.allow_external

    # ---------------------------------------------------------------- USD queries
    @cached_property
    def prims(self) -> list:
        from pxr import Usd

        if self.stage is None:
            return []
        return list(self.stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))

    def of_type(self, type_name: str) -> list:
        return [p for p in self.prims if p.GetTypeName() == type_name]

    @cached_property
    def meshes(self) -> list:
        from pxr import UsdGeom

        return [UsdGeom.Mesh(p) for p in self.prims if p.IsA(UsdGeom.Mesh)]

    @cached_property
    def skinned(self) -> list:
        """(prim, SkelBindingAPI) of every prim with authored joint influences."""
        from pxr import UsdSkel

        out = []
        for p in self.prims:
            ji = p.GetAttribute("primvars:skel:jointIndices")
            jw = p.GetAttribute("primvars:skel:jointWeights")
            if (ji and ji.HasAuthoredValue()) or (jw and jw.HasAuthoredValue()):
                out.append((p, UsdSkel.BindingAPI(p)))
        return out

    @cached_property
    def skeletons(self) -> list:
        from pxr import UsdSkel

        return [UsdSkel.Skeleton(p) for p in self.prims if p.IsA(UsdSkel.Skeleton)]

    @cached_property
    def animations(self) -> list:
        from pxr import UsdSkel

        return [UsdSkel.Animation(p) for p in self.prims if p.IsA(UsdSkel.Animation)]

    @cached_property
    def skel_cache(self):
        from pxr import Usd, UsdSkel

        cache = UsdSkel.Cache()
        for p in self.prims:
            if p.IsA(UsdSkel.Root):
                cache.Populate(UsdSkel.Root(p), Usd.PrimDefaultPredicate)
        return cache

    @cached_property
    def bindings(self) -> list:
        """UsdSkel.Binding objects (skeleton + skinning targets) under every SkelRoot."""
        from pxr import Usd, UsdSkel

        out = []
        for p in self.prims:
            if p.IsA(UsdSkel.Root):
                out += self.skel_cache.ComputeSkelBindings(
                    UsdSkel.Root(p), Usd.PrimDefaultPredicate
                )
        return out

    def skeleton_joints(self, skel) -> list[str]:
        return [str(j) for j in (skel.GetJointsAttr().Get() or [])]

    def bound_skeleton(self, prim):
        """The Skeleton a skinned prim binds to (inherited binding included), or None."""
        from pxr import UsdSkel

        p = prim
        while p and p.IsValid() and not p.IsPseudoRoot():
            rel = p.GetRelationship("skel:skeleton")
            if rel and rel.GetTargets():
                target = self.stage.GetPrimAtPath(rel.GetTargets()[0])
                return UsdSkel.Skeleton(target) if target and target.IsA(UsdSkel.Skeleton) else None
            p = p.GetParent()
        return None

    def mesh_joint_order(self, prim) -> list[str] | None:
        """The joints a skinned prim's indices refer to: its `skel:joints`, else its skeleton's."""
        attr = prim.GetAttribute("skel:joints")
        if attr and attr.HasAuthoredValue():
            return [str(j) for j in attr.Get() or []]
        skel = self.bound_skeleton(prim)
        return self.skeleton_joints(skel) if skel else None

    # ---------------------------------------------------------------- glTF
    @cached_property
    def gltf(self) -> GltfView | None:
        """The glTF document (`GltfView`), or None when it does not parse (`gltf.parses`
        says why)."""
        import json

        from exporter.gltf.container import unpack_glb

        try:
            data = self.path.read_bytes()
            if self.format == "glb":
                doc, blob = unpack_glb(data)
            else:
                doc, blob = json.loads(data), b""
        except (OSError, ValueError, struct.error):  # JSON and UTF-8 errors are ValueErrors
            return None
        return GltfView(doc, blob or None) if isinstance(doc, dict) else None


class GltfView:
    """A glTF JSON object read by attribute, as the glTF rules read it: a property that is
    missing (or null) is None, objects are views and arrays lists of them. Parsing the
    document into typed objects (pygltflib) took longer than all the glTF rules together."""

    __slots__ = ("_blob", "_data")

    def __init__(self, data: dict, blob: bytes | None = None) -> None:
        self._data = data
        self._blob = blob

    def __getattr__(self, name: str):
        return _viewed(self._data.get(name))

    def binary_blob(self) -> bytes | None:
        """The .glb's binary chunk; None for a .gltf file or a .glb without one."""
        return self._blob


def _viewed(value):
    if isinstance(value, dict):
        return GltfView(value)
    if isinstance(value, list):
        return [_viewed(v) for v in value]
    return value


def _anchor(layer, dep: str, resolved: str) -> str:
    """A search-path style asset path ("tex.png", not "./tex.png") that does not exist comes
    back unanchored; anchor it to its layer, where the default resolver looks first."""
    if not resolved or os.path.isabs(resolved) or "[" in resolved or _URL.match(resolved):
        return resolved
    base = layer.realPath or ""
    if base.endswith("]"):  # a layer inside a package: keep the package form
        return (
            base.rsplit("[", 1)[0]
            + "["
            + posixpath.join(posixpath.dirname(base.rsplit("[", 1)[1][:-1]), dep)
            + "]"
        )
    return os.path.join(os.path.dirname(base), dep) if base else resolved


def _fresh(layer):
    """The layer as on disk: an earlier check in this process may have edited it in memory."""
    if layer is not None and layer.dirty:
        layer.Reload(force=True)
    return layer


def _arc_prims(layer, dep: str) -> list[str]:
    """Prim paths in `layer` whose references or payloads name `dep`."""
    out = []

    def visit(path):
        if not path.IsPrimPath():
            return
        spec = layer.GetPrimAtPath(path)
        if spec is None:
            return
        items = []
        for lst in (spec.referenceList, spec.payloadList):
            for op in ("explicitItems", "addedItems", "prependedItems", "appendedItems"):
                items += list(getattr(lst, op))
        if any(getattr(i, "assetPath", "") == dep for i in items):
            out.append(str(path))

    layer.Traverse(layer.pseudoRoot.path, visit)
    return out


def _used_as_arc(layer, dep: str) -> bool:
    return bool(_arc_prims(layer, dep))


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:500] if text else type(exc).__name__


def is_usd(fmt: str) -> bool:
    return fmt in USD_FORMATS


def is_gltf(fmt: str) -> bool:
    return fmt in GLTF_FORMATS
