"""`validate/`: engine import rules for any USD or glTF asset, as profiles, with reports.

Python API (the CLI `wakeup validate` is a thin layer over it)::

    from exporter.validate import validate
    report = validate(["char.usdz", "char.glb"], profiles=["core", "arkit"])
    report.passed, report.exit_code, report.to_dict()
    save_report(report, "report.json")   # or .xml (JUnit), .sarif, .txt

Rules live in the registry (`all_rules()`), profiles are JSON data in `schemas/profiles/`,
report formats in `exporter.validate.formats`.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Iterable
from pathlib import Path

from exporter import __version__
from exporter.errors import UsageError
from exporter.validate.catalogue import all_rules, get_rule
from exporter.validate.formats import render, save_report
from exporter.validate.model import AssetReport, Issue, Report, Severity
from exporter.validate.profiles import DEFAULT_PROFILES, Profile, load_profiles, plan
from exporter.validate.registry import Rule
from exporter.validate.runner import Options, PlannedCheck, run_assets, start_workers_early

__all__ = [
    "DEFAULT_PROFILES",
    "AssetReport",
    "Issue",
    "Profile",
    "Report",
    "Rule",
    "Severity",
    "all_rules",
    "expand_paths",
    "get_rule",
    "load_profiles",
    "render",
    "save_report",
    "validate",
]

ASSET_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz", ".glb", ".gltf")


def expand_paths(paths: Iterable[str | os.PathLike]) -> list[str]:
    """Files, folders (searched recursively for assets) and glob patterns -> asset paths.

    A path that does not exist and matches no glob is kept, so it is reported as an I/O error.
    A layer found in a folder that a text layer found with it payloads or sublayers (the
    `.usdc` content layers of an interface `.usda`) is part of that asset, checked through
    it, not an asset of its own; files named explicitly are always checked.
    """
    out: list[str] = []
    for raw in paths:
        s = os.fspath(raw)
        if any(c in s for c in "*?[") and not os.path.exists(s):
            matches = sorted(glob.glob(s, recursive=True))
            out += [m for m in matches if os.path.isfile(m)] or [s]
        elif os.path.isdir(s):
            found = sorted(
                str(p)
                for p in Path(s).rglob("*")
                if p.is_file()
                and p.suffix.lower() in ASSET_SUFFIXES
                and not any(part.startswith(".") for part in p.parts)
            )
            out += _without_content_layers(found)
        else:
            out.append(s)
    return list(dict.fromkeys(out))


_ARC = re.compile(rb"(?:payload|subLayers)\s*=\s*(\[[^\]]*\]|@[^@]*@)")
_ASSET_PATH = re.compile(rb"@([^@]+)@")
#: Text layers larger than this are not scanned for their payloads (an interface is small).
_SCAN_BYTES = 1 << 20


def _without_content_layers(found: list[str]) -> list[str]:
    """`found` without the USD layers that a .usda among them payloads or sublayers (read as
    text, never opened with USD outside a worker)."""
    content = set()
    for f in found:
        if not f.lower().endswith(".usda") or os.path.getsize(f) > _SCAN_BYTES:
            continue
        text = Path(f).read_bytes()
        for arc in _ARC.finditer(text):
            for ref in _ASSET_PATH.findall(arc.group(1)):
                content.add(os.path.normpath(Path(f).parent / os.fsdecode(ref)))
    layers = (".usd", ".usda", ".usdc")
    return [f for f in found if not (f.lower().endswith(layers) and os.path.normpath(f) in content)]


def validate(
    paths: str | os.PathLike | Iterable[str | os.PathLike],
    profiles: str | Iterable[str] | None = None,
    *,
    jobs: int = 1,
    timeout: float = 60.0,
    allow_external: bool = False,
    strict: bool = False,
    max_issues: int | None = None,
    fix: bool = False,
    in_place: bool = False,
    fix_dir: str | os.PathLike | None = None,
    max_variants: int = 16,
    isolate: bool = True,
) -> Report:
    """Validate assets against profiles (default: core, arkit, unreal, unity, blender, gltf).

    Each asset runs in a worker process with a `timeout` (seconds); `jobs` workers run in
    parallel. `fix=True` writes a corrected copy (``name.fixed.ext`` beside it, or into
    `fix_dir`; the original only with `in_place=True`) and reports that copy's path.
    Like usdchecker, the stage checks also run under up to `max_variants` other variant
    selections of the default prim (0: only the authored selection).

    Parameters
    ----------
    paths : path or iterable of paths
        USD (.usda, .usdc, .usdz) or glTF (.glb, .gltf) files, folders or glob patterns.
    profiles : str or iterable of str, optional
        Engine profiles (``"arkit,unreal"`` or a list); default core, arkit, unreal, unity,
        blender, gltf.

    Returns
    -------
    Report
        Per asset its findings; ``.passed``, ``.to_dict()`` and text, JSON, JUnit and SARIF
        renderings.

    Raises
    ------
    UsageError
        For bad options or profiles (naming the option); file problems are in the report.

    Examples
    --------
    >>> import exporter
    >>> report = exporter.validate(["out/character.usdz"], "arkit")  # doctest: +SKIP
    >>> report.passed  # doctest: +SKIP
    True
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    files = expand_paths(paths)
    if not files:
        raise UsageError("no assets given (pass files, folders or glob patterns)")
    if jobs < 1:
        raise UsageError("must be at least 1", option="jobs")
    if isolate:  # the forkserver imports USD and the rules while the checks are planned
        start_workers_early()
    profs, checks, options = prepare(
        profiles,
        timeout=timeout,
        allow_external=allow_external,
        strict=strict,
        max_issues=max_issues,
        max_variants=max_variants,
    )
    reports = run_assets(files, checks, options, jobs=jobs, isolate=isolate)
    if fix or in_place:
        from exporter.validate.fix import fix_asset

        reports = [fix_asset(r, checks, in_place=in_place, fix_dir=fix_dir) for r in reports]
    return Report(
        tuple(reports),
        tuple(p.name for p in profs),
        strict=strict,
        tool_version=__version__,
        options={
            "allow_external": allow_external,
            "timeout": timeout,
            "jobs": jobs,
            "max_issues": max_issues,
            "max_variants": max_variants,
            "fix": bool(fix or in_place),
        },
    )


def prepare(
    profiles: str | Iterable[str] | None = None,
    *,
    timeout: float = 60.0,
    allow_external: bool = False,
    strict: bool = False,
    max_issues: int | None = None,
    max_variants: int = 16,
) -> tuple[list[Profile], list[PlannedCheck], Options]:
    """The profiles, planned checks and runner options of a validation (what `validate` and
    `wakeup batch validate` hand to their workers); UsageError for bad values."""
    if timeout <= 0:
        raise UsageError("must be positive", option="timeout")
    if max_issues is not None and max_issues < 0:
        raise UsageError("must be 0 or more", option="max_issues")
    profs = load_profiles(
        list(profiles) if profiles and not isinstance(profiles, str) else profiles
    )
    checks = [
        PlannedCheck(
            c.rule.id, c.params, None if c.severity is None else int(c.severity), c.profiles
        )
        for c in plan(profs)
    ]
    if max_variants < 0:
        raise UsageError("must be 0 or more", option="max_variants")
    options = Options(
        allow_external=allow_external,
        timeout=float(timeout),
        strict=strict,
        max_issues=max_issues,
        max_variants=max_variants,
    )
    return profs, checks, options
