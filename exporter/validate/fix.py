"""`--fix`: write a corrected copy of an asset with the fixers of the rules that fired.

Never edits the input unless `in_place` is asked for. USD layers: the root layer is copied
beside the original (so its relative asset paths still resolve), opened the same safe way as
for checking, fixed, saved and renamed to ``name.fixed.ext`` (or onto the input with
`in_place`; with `fix_dir` only the root layer is written there). usdz: the
package is unpacked to a temporary folder, its root layer fixed, and re-packed stored and
64-byte aligned (which also fixes usdz.zip.stored / usdz.zip.alignment).
"""

from __future__ import annotations

import dataclasses
import os
import posixpath
import shutil
import tempfile
from pathlib import Path

from exporter.fileio import atomic_path
from exporter.validate.catalogue import all_rules
from exporter.validate.context import AssetContext
from exporter.validate.model import AssetReport
from exporter.validate.rules_raw import read_entries, write_usdz


def fixed_path(path: Path, fix_dir=None) -> Path:
    folder = Path(fix_dir) if fix_dir else path.parent
    return folder / f"{path.stem}.fixed{path.suffix}"


def _apply(stage, fixers) -> int:
    stage.SetEditTarget(stage.GetRootLayer())
    return sum(int(r.fix(stage, params) or 0) for r, params in fixers)


def fix_asset(report: AssetReport, checks, in_place: bool = False, fix_dir=None) -> AssetReport:
    """Return `report` with `fixed` set to the corrected copy's path (if anything was fixable)."""
    if report.io_error or report.format in ("glb", "gltf", "unknown"):
        return report
    rules = all_rules()
    fired = {i.rule for i in report.issues}
    stage_fixers = [
        (rules[c.rule], c.params) for c in checks if c.rule in fired and rules[c.rule].fixable
    ]
    raw_fix = any(hasattr(rules[r], "fix_file") for r in fired)
    if not stage_fixers and not raw_fix:
        return report
    src = Path(report.path)
    dst = src if in_place else fixed_path(src, fix_dir)
    if report.format == "usdz":
        with atomic_path(dst, overwrite=True) as tmp:
            _fix_usdz(src, tmp, stage_fixers)
        return dataclasses.replace(report, fixed=str(dst))
    if not stage_fixers:
        return report
    # fix a copy placed beside the input (so its relative paths still resolve): some of
    # Pixar's fixers save the layer they edit, and the input must never change
    work = src.parent / f".{dst.stem}.fixing{dst.suffix}"
    shutil.copyfile(src, work)
    try:
        ctx = AssetContext(work)
        ctx.open_stage()
        if ctx.stage is None:
            return report
        _apply(ctx.stage, stage_fixers)
        ctx.stage.GetRootLayer().Save()
        del ctx
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(work, dst)
    finally:
        work.unlink(missing_ok=True)
    return dataclasses.replace(report, fixed=str(dst))


def _fix_usdz(src: Path, dst: Path, stage_fixers) -> None:
    entries = read_entries(src)
    safe = [
        (n, d)
        for n, d in entries
        if not n.startswith("/") and not posixpath.normpath(n).startswith("..")
    ]
    if stage_fixers and safe:
        tmpdir = Path(tempfile.mkdtemp(prefix="wakeup-fix-"))
        try:
            for name, data in safe:
                target = tmpdir / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            root = tmpdir / safe[0][0]
            ctx = AssetContext(root)
            ctx.open_stage()
            if ctx.stage is not None:
                _apply(ctx.stage, stage_fixers)
                ctx.stage.GetRootLayer().Save()
                del ctx
            safe = [(n, (tmpdir / n).read_bytes()) for n, _ in safe]
        finally:
            shutil.rmtree(tmpdir, ignore_errors=True)
    write_usdz(safe, dst)
