"""Rules on the raw file, run before any stage is opened (signatures, usdz zip layout).

A usdz that is deflated or malformed cannot even be opened by USD (engine-rules.md §0.6), so
its zip layout is read with Python's `zipfile` first; and a stage that fails to open is a
reported failure (``usd.stage.open``), never a crash.
"""

from __future__ import annotations

import os
import posixpath
import zipfile
from pathlib import Path
from typing import ClassVar

from exporter.validate.model import Finding, Severity
from exporter.validate.registry import USD_FORMATS, USDZ, Rule, register

LAYER_EXT = {".usd", ".usda", ".usdc", ".usdz"}
SIGNATURES = {
    "usda": (b"#usda",),
    "usdc": (b"PXR-USDC",),
    "usd": (b"#usda", b"PXR-USDC"),
    "usdz": (b"PK\x03\x04",),
    "glb": (b"glTF",),
}


@register
class FileSignature(Rule):
    id = "file.signature"
    summary = "The file's bytes match its extension (usda text, usdc crate, usdz zip, glb)."
    doc = """
    A file whose content does not match its name (random bytes called .usda, a usdc renamed
    .usda, a zip that is not one) is not opened at all: every importer picks its reader from
    the extension, and a parser fed the wrong bytes is where crashes live. Signatures: usda
    starts with `#usda`, usdc with `PXR-USDC`, usdz with a zip local header `PK\\3\\4` (the
    usdz spec requires an uncompressed zip), glb with `glTF`; .gltf must be JSON text.
    Source: OpenUSD docs/spec_usdz.rst; glTF 2.0 Specification §GLB File Format.
    """
    hint = "Re-export the asset; rename it to the extension of its real format."
    formats = USD_FORMATS | frozenset({"glb", "gltf"})
    phase = "raw"

    def check(self, ctx, params):
        head = ctx.head
        if ctx.format == "gltf":
            if not head.lstrip()[:1] == b"{":
                ctx.skip_stage = "not a JSON glTF file"
                yield Finding("the .gltf file is not JSON text", hint=self.hint)
            return
        sigs = SIGNATURES[ctx.format]
        if not any(head.startswith(s) for s in sigs):
            ctx.skip_stage = "file signature does not match its extension"
            want = " or ".join(repr(s.decode("latin-1")) for s in sigs)
            yield Finding(
                f"a .{ctx.format} file must start with {want}; it starts with {head[:8]!r}",
                hint=self.hint,
            )


@register
class StageOpens(Rule):
    id = "usd.stage.open"
    summary = "The USD stage opens and composes without a fatal error."
    doc = """
    Truncated crate files, syntax errors and unreadable layers make `Usd.Stage.Open` raise.
    Any importer will fail the same way, so this is a failed rule of the asset (the validator
    itself never crashes on it). Checks that need a composed stage are skipped for the asset.
    Source: engine-rules.md §0.6 (stage-open errors must be a reported failure).
    """
    hint = "Re-export the asset from its source tool; check the file was copied completely."
    phase = "open"

    def check(self, ctx, params):
        if ctx.open_error and not getattr(ctx, "open_failure_explained", False):
            yield Finding(f"the stage failed to open: {ctx.open_error}", hint=self.hint)


@register
class ExternalRefs(Rule):
    id = "package.external_refs"
    summary = "No layer or asset path leaves the asset's folder or usdz package."
    doc = """
    One self-contained folder or package per asset: a reference, payload, sublayer or texture
    path that is absolute or climbs out with `../` breaks when the asset is moved, leaks files
    from the machine that validates it (`@/etc/passwd@`), and is rejected by AR Quick Look
    (ARKitPackageEncapsulationChecker). Such paths are found by reading the layers with Sdf
    before composing; unless `--allow-external` is given the validator does not open them
    (sublayers dropped, references muted), so checks after this one see the asset alone.
    Source: engine-rules.md P2 arkit.encapsulated; usdUtilsValidators:PackageEncapsulationValidator;
    NVIDIA AA.001 anchored asset paths; DESIGN.md "USD pipeline manners".
    """
    hint = "Copy the file into the asset folder/package and reference it with a ./ relative path."
    phase = "open"
    supersedes = ("usdUtilsValidators:PackageEncapsulationValidator",)

    def check(self, ctx, params):
        for ext in ctx.externals:
            where = ext.prim or Path(ext.layer).name
            yield Finding(
                f"{ext.kind} path @{ext.asset_path}@ (in {where}) resolves outside the asset: "
                f"{ext.resolved}" + ("" if ctx.allow_external else " (not opened)"),
                prim=ext.prim,
                hint=self.hint,
            )


class _UsdzRule(Rule):
    formats = USDZ
    phase = "raw"


@register
class ZipValid(_UsdzRule):
    id = "usdz.zip.valid"
    summary = "The usdz is a readable zip archive."
    doc = """
    A usdz is a zip archive; a truncated or corrupt one cannot be opened by any consumer.
    Source: OpenUSD docs/spec_usdz.rst.
    """
    hint = "Re-package with `usdzip` or UsdUtils.CreateNewUsdzPackage."

    def check(self, ctx, params):
        if ctx.head.startswith(b"PK\x03\x04") and ctx.zip_infos is None:
            ctx.skip_stage = "not a readable zip archive"
            yield Finding(
                "the package is not a readable zip archive (truncated or corrupt)", hint=self.hint
            )


def read_entries(src: Path) -> list[tuple[str, bytes]]:
    """(name, data) of every usdz entry in file order."""
    with zipfile.ZipFile(src) as zin:
        infos = sorted(zin.infolist(), key=lambda i: i.header_offset)
        return [(i.filename, zin.read(i)) for i in infos]


def write_usdz(
    blobs: list[tuple[str, bytes]],
    dst: Path,
    deflate: frozenset[str] = frozenset(),
    align: int = 64,
) -> int:
    """Write entries as a usdz: stored, each entry's data at a 64-byte offset (zip extra field
    padding, as usdzip does), fixed timestamps so the bytes are deterministic."""
    tmp = dst.with_name(dst.name + ".part")
    with open(tmp, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_STORED) as zout:
        for name, data in blobs:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED if name in deflate else zipfile.ZIP_STORED
            if align > 1:
                start = fh.tell() + 30 + len(name.encode("utf-8"))
                pad = (-(start + 4)) % align
                info.extra = b"\x86\x19" + pad.to_bytes(2, "little") + b"\x00" * pad
            zout.writestr(info, data)
    os.replace(tmp, dst)
    return len(blobs)


def _repack(src: Path, dst: Path) -> int:
    """Rewrite a usdz with stored (uncompressed) entries whose data start at 64-byte offsets."""
    return write_usdz(read_entries(src), dst)


@register
class ZipStored(_UsdzRule):
    id = "usdz.zip.stored"
    summary = "Every usdz entry is stored, not compressed or encrypted."
    doc = """
    USD memory-maps files inside a usdz, so entries must be stored uncompressed; a deflated
    package makes `Usd.Stage.Open` raise "compressed files are not supported" (verified on
    usd-core 26.11). Generic zip tools deflate by default.
    Source: engine-rules.md P1a usd.zip.no_compression (CompressionChecker), §0.6;
    usdUtilsValidators:UsdzPackageValidator; OpenUSD docs/spec_usdz.rst.
    """
    hint = (
        "Re-package with `usdzip` / UsdUtils.CreateNewARKitUsdzPackage (or wakeup validate --fix)."
    )
    supersedes = (
        "usdUtilsValidators:UsdzPackageValidator",
        "usdUtilsValidators:RootPackageValidator",
    )

    def check(self, ctx, params):
        for info in ctx.zip_infos or []:
            if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
                ctx.open_failure_explained = True
                ctx.compressed_entries = {*getattr(ctx, "compressed_entries", set()), info.filename}
                how = (
                    "encrypted"
                    if info.flag_bits & 0x1
                    else f"compressed (method {info.compress_type})"
                )
                yield Finding(
                    f"entry {info.filename!r} is {how}", prim=info.filename, hint=self.hint
                )

    def fix_file(self, src: Path, dst: Path, params) -> int:
        return _repack(src, dst)


@register
class ZipAlignment(_UsdzRule):
    id = "usdz.zip.alignment"
    summary = "Every usdz entry's data starts at a multiple of 64 bytes."
    doc = """
    The usdz spec requires each file's data to begin at a 64-byte boundary so it can be
    memory-mapped in place; ARKit/RealityKit reject misaligned packages.
    Source: engine-rules.md P1a usd.zip.byte_alignment (ByteAlignmentChecker);
    usdUtilsValidators:UsdzPackageValidator (ByteMisalignment); OpenUSD docs/spec_usdz.rst.
    """
    hint = (
        "Re-package with `usdzip` / UsdUtils.CreateNewARKitUsdzPackage (or wakeup validate --fix)."
    )
    params: ClassVar[dict] = {"alignment": 64}
    supersedes = (
        "usdUtilsValidators:UsdzPackageValidator",
        "usdUtilsValidators:RootPackageValidator",
    )

    def check(self, ctx, params):
        align = int(params["alignment"])
        for info in ctx.zip_infos or []:
            off = ctx.zip_data_offset(info)
            if off < 0 or off % align:
                ctx.open_failure_explained = True
                yield Finding(
                    f"entry {info.filename!r} data starts at offset {off}, not a "
                    f"multiple of {align}",
                    prim=info.filename,
                    hint=self.hint,
                )

    def fix_file(self, src: Path, dst: Path, params) -> int:
        return _repack(src, dst)


@register
class ZipFirstLayer(_UsdzRule):
    id = "usdz.first_entry_layer"
    summary = "The first file in the usdz is a USD layer (the package's default layer)."
    doc = """
    The usdz spec makes the first file in the archive the package's root ("default") layer;
    a package that starts with a texture has no well-defined root and AR Quick Look refuses it.
    Source: engine-rules.md P2 arkit.zip.first_file_usd; OpenUSD docs/spec_usdz.rst.
    """
    hint = "Re-package so the root .usdc/.usda is written first."

    def check(self, ctx, params):
        infos = ctx.zip_infos
        if not infos:
            if infos is not None:
                yield Finding("the package is empty", hint=self.hint)
            return
        first = infos[0].filename
        if posixpath.splitext(first)[1].lower() not in LAYER_EXT:
            ctx.open_failure_explained = True
            yield Finding(f"first entry is {first!r}, not a USD layer", prim=first, hint=self.hint)


@register
class ZipEntryNames(_UsdzRule):
    id = "usdz.entry_names"
    summary = "usdz entry names are relative, forward-slashed and never climb out (`../`)."
    doc = """
    Entry names such as `../../x` or `/etc/x` are the zip-slip attack: a consumer that unpacks
    the package writes outside its folder. Backslashes are not separators in zip names and
    break lookups on other platforms.
    Source: OpenUSD docs/spec_usdz.rst (relative paths); NVIDIA AA.003 (forward slashes);
    engine-rules.md P2 arkit.encapsulated.
    """
    hint = "Re-package from a clean folder with relative paths."
    severity = Severity.ERROR

    def check(self, ctx, params):
        for info in ctx.zip_infos or []:
            name = info.filename
            norm = posixpath.normpath(name)
            bad = []
            if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
                bad.append("is absolute")
            if norm == ".." or norm.startswith("../") or "/../" in f"/{name}/":
                bad.append("climbs out with '..'")
            if "\\" in name:
                bad.append("contains a backslash")
            if bad:
                yield Finding(f"entry {name!r} " + " and ".join(bad), prim=name, hint=self.hint)


@register
class TimeLimit(Rule):
    id = "validator.time_limit"
    summary = "The asset was checked within the per-file time limit."
    doc = """
    Each asset is checked in a worker process with a time limit (`--timeout`), so a file that
    makes a parser loop or explode cannot hang a CI job. An asset that runs out of time fails
    this rule; the other checks of that asset are not reported.
    """
    hint = "Raise --timeout if the asset is merely big; else the file is likely malformed."
    formats = USD_FORMATS | frozenset({"glb", "gltf"})
    phase = "meta"


@register
class InternalError(Rule):
    id = "validator.internal_error"
    summary = "A check crashed on this asset (a validator bug, reported instead of raised)."
    doc = """
    When a check raises an exception or the worker process dies, the asset fails this rule
    with the exception text, and the other assets are still checked. Please report it.
    """
    formats = USD_FORMATS | frozenset({"glb", "gltf"})
    phase = "meta"
