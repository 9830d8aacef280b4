"""Every rule: importing the rule modules registers their rules in `registry`."""

from __future__ import annotations

from exporter.errors import UsageError
from exporter.validate.registry import _RULES, Rule


def _load() -> None:
    # importing the rule modules registers their rules
    from exporter.validate import (  # noqa: F401
        rules_engine,
        rules_gltf,
        rules_godot,
        rules_pixar,
        rules_raw,
        rules_shade,
        rules_skel,
        rules_stage,
    )


def all_rules() -> dict[str, Rule]:
    """Every registered rule by id (sorted)."""
    _load()
    return dict(sorted(_RULES.items()))


def get_rule(rule_id: str) -> Rule:
    rules = all_rules()
    if rule_id not in rules:
        close = [r for r in rules if rule_id.lower() in r.lower()][:5]
        extra = f" (did you mean {', '.join(close)}?)" if close else ""
        raise UsageError(f"unknown rule {rule_id!r}{extra}; list them with --list-rules")
    return rules[rule_id]
