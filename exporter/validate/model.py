"""Plain data of a validation run: severities, issues, per-asset results and the report."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class Severity(enum.IntEnum):
    """How bad a finding is. Errors fail a profile; warnings fail it only with --strict."""

    INFO = 0
    WARNING = 1
    ERROR = 2

    @classmethod
    def parse(cls, text: str) -> Severity:
        return {"info": cls.INFO, "warning": cls.WARNING, "warn": cls.WARNING, "error": cls.ERROR}[
            text.lower()
        ]

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True)
class Finding:
    """What a rule reports: a message, the prim (or zip entry / glTF pointer) it blames."""

    message: str
    prim: str | None = None
    hint: str | None = None
    code: str | None = None  # the upstream id (Pixar error name, Khronos code), if any
    severity: Severity | None = None  # overrides the rule's severity (wrapped validators)


@dataclass(frozen=True)
class Issue:
    """A finding placed in a report: which rule, how severe, for which profiles."""

    rule: str
    severity: Severity
    message: str
    prim: str | None
    hint: str | None
    code: str | None
    profiles: tuple[str, ...]

    def to_dict(self) -> dict:
        return {
            "rule": self.rule,
            "severity": self.severity.label,
            "message": self.message,
            "prim": self.prim,
            "hint": self.hint,
            "code": self.code,
            "profiles": list(self.profiles),
        }


@dataclass(frozen=True)
class CheckRun:
    """One rule run with one parameter set on one asset (a JUnit test case)."""

    rule: str
    params: dict
    profiles: tuple[str, ...]
    status: str  # "pass" | "fail" | "skip"
    issues: int
    seconds: float
    skip_reason: str | None = None

    def to_dict(self) -> dict:
        d = {
            "rule": self.rule,
            "params": self.params,
            "profiles": list(self.profiles),
            "status": self.status,
            "issues": self.issues,
            "seconds": round(self.seconds, 6),
        }
        if self.skip_reason:
            d["skip_reason"] = self.skip_reason
        return d


@dataclass(frozen=True)
class AssetReport:
    """Everything found on one asset."""

    path: str
    format: str  # "usda" | "usdc" | "usd" | "usdz" | "glb" | "gltf" | "unknown"
    issues: tuple[Issue, ...]
    checks: tuple[CheckRun, ...]
    profiles: dict  # profile name -> "pass" | "fail" | "n/a"
    seconds: float
    io_error: str | None = None  # the file could not be read at all (exit code 2)
    truncated: int = 0  # issues left out by --max-issues
    fixed: str | None = None  # path of the corrected copy written by --fix

    def skipped(self) -> dict[str, list[str]]:
        """Reason -> ids of the rules that did not run for it (a skip is never a pass)."""
        out: dict[str, list[str]] = {}
        for c in self.checks:
            if c.status != "skip":
                continue
            rules = out.setdefault(c.skip_reason or "not applicable", [])
            if c.rule not in rules:
                rules.append(c.rule)
        return out

    def failed(self, strict: bool = False) -> bool:
        worst = Severity.WARNING if strict else Severity.ERROR
        return self.io_error is not None or any(i.severity >= worst for i in self.issues)

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "format": self.format,
            "status": "error" if self.io_error else ("fail" if self.failed() else "pass"),
            "io_error": self.io_error,
            "seconds": round(self.seconds, 6),
            "profiles": dict(self.profiles),
            "issues": [i.to_dict() for i in self.issues],
            "checks": [c.to_dict() for c in self.checks],
            "truncated": self.truncated,
            "fixed": self.fixed,
        }


@dataclass(frozen=True)
class Report:
    """The result of `validate`: one AssetReport per asset, in the order given."""

    assets: tuple[AssetReport, ...]
    profiles: tuple[str, ...]
    strict: bool = False
    tool_version: str = ""
    options: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not any(a.failed(self.strict) for a in self.assets)

    @property
    def exit_code(self) -> int:
        """0 every asset passes, 1 some rule failed, 2 some file could not be read."""
        if any(a.io_error for a in self.assets):
            return 2
        return 0 if self.passed else 1

    def counts(self) -> dict:
        sev = {s.label: 0 for s in Severity}
        for a in self.assets:
            for i in a.issues:
                sev[i.severity.label] += 1
        return {
            "assets": len(self.assets),
            "passed": sum(not a.failed(self.strict) for a in self.assets),
            "failed": sum(a.failed(self.strict) and not a.io_error for a in self.assets),
            "io_errors": sum(a.io_error is not None for a in self.assets),
            "skipped": sum(c.status == "skip" for a in self.assets for c in a.checks),
            **sev,
        }

    def failing_rules(self) -> set[str]:
        worst = Severity.WARNING if self.strict else Severity.ERROR
        return {i.rule for a in self.assets for i in a.issues if i.severity >= worst}

    def to_dict(self) -> dict:
        return {
            "tool": {"name": "wakeup validate", "version": self.tool_version},
            "profiles": list(self.profiles),
            "strict": self.strict,
            "passed": self.passed,
            "exit_code": self.exit_code,
            "summary": self.counts(),
            "options": self.options,
            "assets": [a.to_dict() for a in self.assets],
        }
