"""The rule registry: one small class per rule, like OpenUSD's compliance checkers.

Rule modules import `Rule` and `register` from here; `exporter.validate.catalogue` imports
the rule modules and lists what they registered (so the arrow points one way).

A rule has a stable id (``skel.influence.normalized``), a default severity, a one-line summary,
a longer doc (why, which engine, source in ../shared/research/engine-rules.md), the formats it
applies to, default parameters (thresholds that profiles override), and optionally a fixer that
edits a USD stage in place (the caller only ever passes a copy).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING, ClassVar

from exporter.validate.model import Finding, Severity

if TYPE_CHECKING:
    from exporter.validate.context import AssetContext

USD_FORMATS = frozenset({"usda", "usdc", "usd", "usdz"})
GLTF_FORMATS = frozenset({"glb", "gltf"})
USDZ = frozenset({"usdz"})


class Rule:
    """Base class. Subclasses set the class attributes and implement `check`."""

    id: ClassVar[str]
    severity: ClassVar[Severity] = Severity.ERROR
    summary: ClassVar[str]
    doc: ClassVar[str] = ""
    hint: ClassVar[str | None] = None
    formats: ClassVar[frozenset[str]] = USD_FORMATS
    phase: ClassVar[str] = "stage"  # "raw" (before opening), "stage" (composed USD), "gltf"
    params: ClassVar[dict] = {}
    # rules whose findings on the same asset say the same thing (dropped if this one fires)
    supersedes: ClassVar[tuple[str, ...]] = ()
    source: ClassVar[str] = "wakeup"  # "wakeup" | "pxr.UsdValidation" | "khronos"

    def check(self, ctx: AssetContext, params: dict) -> Iterable[Finding]:
        raise NotImplementedError

    @property
    def fixable(self) -> bool:
        return type(self).fix is not Rule.fix

    def fix(self, stage, params: dict) -> int:
        """Correct the problem on `stage` (a copy); return how many things were changed."""
        raise NotImplementedError

    def describe(self) -> dict:
        return {
            "id": self.id,
            "severity": self.severity.label,
            "summary": self.summary,
            "doc": self.doc.strip(),
            "hint": self.hint,
            "formats": sorted(self.formats),
            "phase": self.phase,
            "params": dict(self.params),
            "fixable": self.fixable,
            "source": self.source,
        }


_RULES: dict[str, Rule] = {}


def register(cls: type[Rule]) -> type[Rule]:
    """Class decorator: instantiate and register a rule under its id (ids are unique)."""
    if cls.id in _RULES:
        raise ValueError(f"duplicate rule id {cls.id}")
    _RULES[cls.id] = cls()
    return cls


def findings(*items: Finding | None) -> Iterator[Finding]:
    """Yield the non-None findings (small helper for rules)."""
    for f in items:
        if f is not None:
            yield f
