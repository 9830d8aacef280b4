"""glTF/GLB rules: the Khronos glTF-Validator (npm, driven through node) and our skin limits."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import GLTF_FORMATS, Rule, register

if TYPE_CHECKING:
    import numpy as np

SCRIPT = Path(__file__).with_name("gltf_validator.mjs")
KHRONOS_SEVERITY = {0: Severity.ERROR, 1: Severity.WARNING, 2: Severity.INFO, 3: Severity.INFO}


def node_modules() -> Path | None:
    """Where `gltf-validator` is installed: $WAKEUP_NODE_MODULES when it is set (and only
    there), else a node_modules folder beside the package (the root of a checkout)."""
    env = os.environ.get("WAKEUP_NODE_MODULES")
    here = Path(__file__).resolve()
    candidates = [Path(env)] if env else [p / "node_modules" for p in here.parents]
    for c in candidates:
        if (c / "gltf-validator" / "package.json").is_file():
            return c
    return None


def in_ci() -> bool:
    """True on a CI machine (env CI=true/1/yes): there a missing tool is a failure."""
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def enable_hint() -> str:
    """The command that installs the Khronos validator for this copy of wakeup."""
    root = Path(__file__).resolve().parents[2]
    if (root / "package.json").is_file():
        return f"run `npm ci` in {root}"
    return (
        "install Node.js, run `npm install gltf-validator@2.0.0-dev.3.10` in a folder and "
        "set WAKEUP_NODE_MODULES to its node_modules"
    )


def khronos_missing() -> str | None:
    """Why the Khronos validator cannot run here, with how to enable it; None when it can."""
    if shutil.which("node") is None:
        why = "node is not on PATH"
    elif node_modules() is None:
        why = "the gltf-validator npm package is not installed"
    else:
        return None
    return f"the Khronos glTF-Validator needs Node.js: {why}; to enable it, {enable_hint()}"


#: Khronos runs started ahead of their check (`start_khronos`), by (path, allow_external).
_STARTED: dict[tuple[str, bool], subprocess.Popen] = {}


def _khronos_command(path: Path, allow_external: bool) -> list[str]:
    return [
        shutil.which("node"),
        str(SCRIPT),
        str(node_modules()),
        str(path),
        "0",
        "1" if allow_external else "0",
    ]


@contextlib.contextmanager
def khronos_started(path: str | os.PathLike, allow_external: bool = False):
    """Start the Khronos validator on the file `path` now, so node's start-up and the
    validation overlap the caller's other work; the gltf.khronos check of that file in this
    process (an in-process `validate`) collects the report. A run nobody collected by the
    end of the block is stopped. Does nothing without node."""
    if khronos_missing() is not None:
        yield
        return
    key = (str(Path(path).resolve()), allow_external)
    _STARTED[key] = subprocess.Popen(
        _khronos_command(Path(path), allow_external),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        yield
    finally:
        left = _STARTED.pop(key, None)
        if left is not None:
            left.kill()
            left.communicate()


def _run_khronos(path: Path, allow_external: bool, timeout: float) -> dict:
    proc = _STARTED.pop((str(path.resolve()), allow_external), None)
    if proc is None:
        proc = subprocess.Popen(
            _khronos_command(path, allow_external), stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"fatal": "the Khronos validator ran out of time"}
    try:
        report = json.loads(out.decode("utf-8") or "{}")
    except json.JSONDecodeError:
        return {"fatal": "the Khronos validator printed no JSON"}
    return report or {"fatal": err.decode("utf-8", "replace")[-400:]}


def khronos_report(ctx, timeout: float | None = None) -> dict:
    cached = getattr(ctx, "_khronos", None)
    if cached is not None:
        return cached
    missing = khronos_missing()
    if missing is not None:
        report = {"fatal": missing, "missing": True}
    else:
        report = _run_khronos(Path(ctx.path), ctx.allow_external, timeout or ctx.timeout or 60)
    ctx._khronos = report
    return report


@register
class Khronos(Rule):
    id = "gltf.khronos"
    summary = "The Khronos glTF-Validator reports no errors."
    doc = """
    The official glTF 2.0 validator (npm `gltf-validator`, run through node) checks the
    whole file against the spec: accessors, skins (weights normalised within 2e-7 per
    weight, joint indices in range, inverse bind matrices), animations, buffers, images.
    Each message keeps its Khronos code (e.g. ACCESSOR_WEIGHTS_NON_NORMALIZED) and severity.
    External resources are read only from the asset's folder unless --allow-external.
    Without node or the npm package the check is skipped (reported as skipped, with the
    command that enables it), except in CI (env CI=true), where that is an error.
    Source: engine-rules.md §1.6, P7 (KhronosGroup/glTF-Validator ISSUES.md).
    """
    hint = "See the Khronos code's description in glTF-Validator ISSUES.md."
    formats = GLTF_FORMATS
    phase = "gltf"

    def check(self, ctx, params):
        report = khronos_report(ctx)
        if report.get("missing") and not in_ci():
            ctx.skip_reason = report["fatal"]
            return
        if "fatal" in report:
            yield Finding(
                f"glTF-Validator could not run: {report['fatal']}",
                code="FATAL",
                severity=Severity.ERROR,
            )
            return
        for m in report.get("issues", {}).get("messages", []):
            yield Finding(
                m.get("message", ""),
                prim=m.get("pointer"),
                code=m.get("code"),
                severity=KHRONOS_SEVERITY.get(int(m.get("severity", 0)), Severity.ERROR),
                hint=f"Khronos {m.get('code')}",
            )


@register
class GltfParses(Rule):
    id = "gltf.parses"
    summary = "The file is a readable glTF 2.0 document (GLB container, JSON, asset.version)."
    doc = """
    Checked in Python, so a broken file fails where the Khronos validator is not installed:
    the GLB header (magic, container version 2, a length the file holds), a JSON chunk (or
    a .gltf file) that parses as an object, and an `asset.version` of 2.x. When this fails
    the Khronos messages about the same breakage are dropped.
    Source: glTF 2.0 specification, "GLB File Format Specification" and "asset".
    """
    hint = "Re-export the file; it is cut short or not glTF 2.0."
    formats = GLTF_FORMATS
    phase = "gltf"
    supersedes: ClassVar[tuple[str, ...]] = ("gltf.khronos",)

    def check(self, ctx, params):
        from exporter.gltf.container import unpack_glb

        try:
            data = ctx.path.read_bytes()
            doc = unpack_glb(data)[0] if ctx.format == "glb" else json.loads(data)
        except (ValueError, struct.error) as exc:  # JSON and UTF-8 errors are ValueErrors
            yield Finding(f"not a readable glTF file: {exc}")
            return
        asset = doc.get("asset") if isinstance(doc, dict) else None
        version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
        if not version.startswith("2."):
            yield Finding(f"asset.version is {version or 'missing'}, not 2.x", prim="/asset")


def _accessor(gltf, index: int) -> np.ndarray | None:
    """Read an accessor from the document's binary blob (GLB) as a (count, n) array."""
    import numpy as np

    try:
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        blob = gltf.binary_blob()
        if blob is None:
            return None
        dtype = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}[
            acc.componentType
        ]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
        item = np.dtype(dtype).itemsize * width
        stride = view.byteStride or item
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        raw = np.frombuffer(blob, np.uint8, count=stride * (acc.count - 1) + item, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (acc.count, item), (stride, 1))
        out = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width)
        if acc.normalized and dtype != np.float32:
            out = out / np.iinfo(dtype).max
        return out.astype(np.float64)
    except Exception:
        return None


@register
class GltfInfluences(Rule):
    id = "gltf.skin.max_influences"
    summary = (
        "Skinned primitives use at most the profile's influences (three.js / Scene Viewer: 4)."
    )
    doc = """
    three.js uses only JOINTS_0/WEIGHTS_0 (4 influences) and Google Scene Viewer allows at most
    4 weights per vertex; a second set (JOINTS_1) is dropped (Godot 3.4 dropped the mesh).
    Counts influence slots (4 per set), as those loaders do, and reports the non-zero ones.
    Source: engine-rules.md P7 three.influences (GLTFLoader.js), sceneviewer.limits,
    godot.influences, cross.max_influences.
    """
    hint = "Export with at most 4 influences per vertex, renormalised."
    formats = GLTF_FORMATS
    phase = "gltf"
    params: ClassVar[dict] = {"max": 4}

    def check(self, ctx, params):
        import numpy as np

        g = ctx.gltf
        if g is None:
            return
        limit = int(params["max"])
        for mi, mesh in enumerate(g.meshes or []):
            for pi, prim in enumerate(mesh.primitives or []):
                attrs = prim.attributes
                sets = [getattr(attrs, f"WEIGHTS_{k}", None) for k in range(4)]
                sets = [s for s in sets if s is not None]
                if not sets:
                    continue
                slots = 4 * len(sets)
                weights = [_accessor(g, s) for s in sets]
                used = (
                    int((np.concatenate(weights, 1) > 0).sum(1).max())
                    if all(w is not None for w in weights)
                    else slots
                )
                if slots > limit:
                    yield Finding(
                        f"{slots} influence slots per vertex ({len(sets)} "
                        f"JOINTS_n/WEIGHTS_n sets, up to {used} non-zero) > {limit}",
                        prim=f"/meshes/{mi}/primitives/{pi}",
                        hint=self.hint,
                    )


@register
class GltfJoints(Rule):
    id = "gltf.skin.max_joints"
    summary = "Each skin has at most the profile's joints (Scene Viewer: 254, incl. unweighted)."
    doc = """
    Google Scene Viewer (Android AR) refuses skins with more than 254 joints, counting joints
    that weight no vertex. Source: engine-rules.md P7 sceneviewer.limits (Google I/O 2019).
    """
    hint = "Remove helper joints from the skin."
    formats = GLTF_FORMATS
    phase = "gltf"
    params: ClassVar[dict] = {"max": 254}

    def check(self, ctx, params):
        g = ctx.gltf
        if g is None:
            return
        limit = int(params["max"])
        for si, skin in enumerate(g.skins or []):
            if len(skin.joints or []) > limit:
                yield Finding(
                    f"{len(skin.joints)} joints > {limit}", prim=f"/skins/{si}", hint=self.hint
                )
