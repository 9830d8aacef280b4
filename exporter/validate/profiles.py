"""Profiles are data: `schemas/profiles/*.json` (validated by `schemas/profile.schema.json`).

A profile selects rules (ids or fnmatch patterns such as ``usdShadeValidators:*``), sets their
thresholds (`params`) and may override their severity; it can extend other profiles. Users
pass their own profile files by path. A set of profiles becomes a plan of checks: each
distinct (rule, params, severity) runs once per asset and its issues name every profile that
asked for it.
"""

from __future__ import annotations

import fnmatch
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from exporter.errors import UsageError
from exporter.resources import SCHEMAS
from exporter.validate.catalogue import all_rules
from exporter.validate.model import Severity
from exporter.validate.registry import Rule

PROFILE_DIR = SCHEMAS / "profiles"
DEFAULT_PROFILES = ("core", "arkit", "unreal", "unity", "blender", "gltf")


@dataclass(frozen=True)
class Profile:
    name: str
    title: str
    description: str
    rules: dict  # rule id -> {"severity": Severity | None, "params": dict}
    path: str


@dataclass(frozen=True)
class Check:
    rule: Rule
    params: dict
    severity: Severity | None  # None: the rule's own (or each upstream finding's) severity
    profiles: tuple[str, ...]

    @property
    def key(self) -> tuple:
        sev = -1 if self.severity is None else int(self.severity)
        return (self.rule.id, json.dumps(self.params, sort_keys=True), sev)


def shipped_profiles() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.json"))


@lru_cache(maxsize=1)
def _validator():
    import jsonschema

    schema = json.loads((SCHEMAS / "profile.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _read(ref: str) -> tuple[dict, Path]:
    path = Path(ref)
    if not (ref.endswith(".json") or path.is_file()):
        path = PROFILE_DIR / f"{ref}.json"
        if not path.is_file():
            raise UsageError(
                f"unknown profile {ref!r}; shipped profiles: "
                f"{', '.join(shipped_profiles())} (or pass a profile .json file)"
            )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"cannot read profile {path}: {exc}") from exc
    if path.parent == PROFILE_DIR:  # shipped: tests check them against the schema, and
        return data, path  # importing jsonschema would cost a cold `validate` 0.3 s
    errors = sorted(_validator().iter_errors(data), key=lambda e: list(e.absolute_path))
    if errors:
        exc = errors[0]
        where = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise UsageError(f"profile {path} is invalid at {where}: {exc.message}")
    return data, path


def load_profile(ref: str, _seen: tuple[str, ...] = ()) -> Profile:
    """Load a shipped profile by name or a user profile by path, resolving `extends`."""
    data, path = _read(ref)
    name = data["name"]
    if name in _seen:
        raise UsageError(f"profile {path}: `extends` loops through {name!r}")
    rules_all = all_rules()
    merged: dict[str, dict] = {}
    for parent in data.get("extends", []):
        parent_ref = (
            str(path.parent / f"{parent}.json")
            if (path.parent / f"{parent}.json").is_file()
            else parent
        )
        merged.update(load_profile(parent_ref, (*_seen, name)).rules)
    for key, cfg in data.get("rules", {}).items():
        ids = (
            [r for r in rules_all if fnmatch.fnmatchcase(r, key)]
            if any(c in key for c in "*?[")
            else [key]
        )
        if not ids or any(i not in rules_all for i in ids):
            raise UsageError(f"profile {path}: unknown rule {key!r}; see --list-rules")
        for rid in ids:
            rule = rules_all[rid]
            params = dict(rule.params)
            unknown = set(cfg.get("params", {})) - set(rule.params)
            if unknown:
                raise UsageError(
                    f"profile {path}: rule {rid} has no parameter(s) "
                    f"{sorted(unknown)}; it takes {sorted(rule.params)}"
                )
            params.update(cfg.get("params", {}))
            sev = Severity.parse(cfg["severity"]) if "severity" in cfg else None
            merged[rid] = {"severity": sev, "params": params}
    for pattern in data.get("disable", []):
        for rid in [r for r in merged if fnmatch.fnmatchcase(r, pattern)]:
            del merged[rid]
    return Profile(name, data.get("title", name), data.get("description", ""), merged, str(path))


def load_profiles(refs) -> list[Profile]:
    """Profiles from names/paths; accepts 'a,b' strings and lists (duplicates dropped)."""
    if isinstance(refs, str):
        refs = [refs]
    names: list[str] = []
    for r in refs or DEFAULT_PROFILES:
        for part in str(r).split(","):
            if part.strip() and part.strip() not in names:
                names.append(part.strip())
    return [load_profile(n) for n in names]


def plan(profiles: list[Profile]) -> list[Check]:
    """The distinct checks to run for `profiles`, in rule-id order."""
    rules = all_rules()
    by_key: dict[tuple, Check] = {}
    for prof in profiles:
        for rid, cfg in prof.rules.items():
            rule = rules[rid]
            chk = Check(rule, cfg["params"], cfg["severity"], (prof.name,))
            old = by_key.get(chk.key)
            if old is not None:
                if prof.name not in old.profiles:
                    by_key[chk.key] = Check(
                        rule, old.params, old.severity, (*old.profiles, prof.name)
                    )
            else:
                by_key[chk.key] = chk
    return sorted(by_key.values(), key=lambda c: (c.rule.id, c.key))
