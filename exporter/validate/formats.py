"""Report formats: human text (grouped by prim, with fix hints), JSON, JUnit XML, SARIF 2.1.0."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from exporter.validate.catalogue import all_rules
from exporter.validate.model import AssetReport, Report, Severity

FORMATS = ("text", "json", "junit", "sarif")
REPORT_SCHEMA_URI = "https://github.com/wakeup/schemas/report.schema.json"


def render(report: Report, fmt: str, color: bool = False) -> str:
    return {"text": to_text, "json": to_json, "junit": to_junit, "sarif": to_sarif}[fmt](report)


# ------------------------------------------------------------------------------ text


def _verdict(a: AssetReport, strict: bool) -> str:
    if a.io_error:
        return "ERROR"
    return "FAIL" if a.failed(strict) else "PASS"


def to_text(report: Report) -> str:
    lines: list[str] = []
    for a in report.assets:
        lines.append(f"{a.path}  [{a.format}]  {_verdict(a, report.strict)}")
        if a.io_error:
            lines.append(f"  cannot read: {a.io_error}")
            lines.append("")
            continue
        by_prim: dict[str, list] = defaultdict(list)
        for i in a.issues:
            by_prim[i.prim or "(asset)"].append(i)
        for prim in sorted(by_prim, key=lambda p: (p != "(asset)", p)):
            lines.append(f"  {prim}")
            for i in by_prim[prim]:
                code = f" ({i.code})" if i.code else ""
                lines.append(f"    {i.severity.label:7s} {i.rule}{code}: {i.message}")
                if i.hint:
                    lines.append(f"            fix: {i.hint}")
                lines.append(f"            profiles: {', '.join(i.profiles)}")
        for reason, rules in a.skipped().items():
            lines.append(f"  skipped {', '.join(rules)}: {reason}")
        if a.truncated:
            lines.append(f"  … {a.truncated} more issue(s) not shown (--max-issues)")
        if a.fixed:
            lines.append(f"  corrected copy written: {a.fixed}")
        lines.append("")
    lines += summary_table(report)
    return "\n".join(lines) + "\n"


def summary_table(report: Report) -> list[str]:
    """A fixed-width table: one row per asset, one column per profile."""
    profs = list(report.profiles)
    rows = [["asset", "format", *profs, "errors", "warnings", "seconds"]]
    for a in report.assets:
        errs = sum(i.severity == Severity.ERROR for i in a.issues)
        warns = sum(i.severity == Severity.WARNING for i in a.issues)
        verdicts = ["error" if a.io_error else a.profiles.get(p, "n/a") for p in profs]
        rows.append(
            [_short_path(a.path), a.format, *verdicts, str(errs), str(warns), f"{a.seconds:.2f}"]
        )
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    out = [
        "  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]
    out.insert(1, "  ".join("-" * w for w in widths))
    c = report.counts()
    out.append("")
    out.append(
        f"{c['assets']} asset(s): {c['passed']} passed, {c['failed']} failed, "
        f"{c['io_errors']} unreadable; {c['error']} error(s), {c['warning']} warning(s)"
        + (f", {c['skipped']} check(s) skipped" if c["skipped"] else "")
        + (" (strict: warnings fail)" if report.strict else "")
    )
    return out


def _short_path(p: str, width: int = 60) -> str:
    return p if len(p) <= width else "…" + p[-(width - 1) :]


# ------------------------------------------------------------------------------ JSON


def to_json(report: Report) -> str:
    d = {"$schema": REPORT_SCHEMA_URI, **report.to_dict()}
    return json.dumps(d, indent=2, sort_keys=False) + "\n"


# ------------------------------------------------------------------------------ JUnit


def to_junit(report: Report) -> str:
    """One <testsuite> per asset, one <testcase> per rule (and parameter set) per asset."""
    worst = Severity.WARNING if report.strict else Severity.ERROR
    root = ET.Element("testsuites", name="wakeup validate")
    total = fails = errors = skipped = 0
    for a in report.assets:
        suite = ET.SubElement(root, "testsuite", name=a.path, time=f"{a.seconds:.6f}")
        n = nf = ne = ns = 0
        if a.io_error:
            case = ET.SubElement(suite, "testcase", classname=a.path, name="file.readable")
            ET.SubElement(case, "error", message=a.io_error, type="io_error")
            n, ne = 1, 1
        by_rule = defaultdict(list)
        for i in a.issues:
            by_rule[(i.rule, i.profiles)].append(i)
        covered = set()
        for c in a.checks:
            n += 1
            label = c.rule if not c.params else f"{c.rule} {json.dumps(c.params, sort_keys=True)}"
            case = ET.SubElement(
                suite, "testcase", classname=a.path, name=label, time=f"{c.seconds:.6f}"
            )
            ET.SubElement(case, "properties")
            props = case.find("properties")
            ET.SubElement(props, "property", name="profiles", value=",".join(c.profiles))
            issues = by_rule.get((c.rule, c.profiles), [])
            covered.add((c.rule, c.profiles))
            failing = [i for i in issues if i.severity >= worst]
            if failing:
                nf += 1
                fail = ET.SubElement(
                    case,
                    "failure",
                    message=failing[0].message[:500],
                    type=failing[0].severity.label,
                )
                fail.text = "\n".join(f"{i.prim or '(asset)'}: {i.message}" for i in issues)
            elif issues:
                out = ET.SubElement(case, "system-out")
                out.text = "\n".join(
                    f"{i.severity.label} {i.prim or '(asset)'}: {i.message}" for i in issues
                )
            elif c.status == "skip":
                ns += 1
                ET.SubElement(case, "skipped", message=c.skip_reason or "not applicable")
        for (rule, profs), issues in by_rule.items():  # runner-made findings (no check run)
            if (rule, profs) in covered:
                continue
            n += 1
            nf += 1
            case = ET.SubElement(suite, "testcase", classname=a.path, name=rule)
            ET.SubElement(
                case, "failure", message=issues[0].message[:500], type=issues[0].severity.label
            ).text = "\n".join(i.message for i in issues)
        suite.set("tests", str(n))
        suite.set("failures", str(nf))
        suite.set("errors", str(ne))
        suite.set("skipped", str(ns))
        total, fails, errors, skipped = total + n, fails + nf, errors + ne, skipped + ns
    root.set("tests", str(total))
    root.set("failures", str(fails))
    root.set("errors", str(errors))
    root.set("skipped", str(skipped))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


# ------------------------------------------------------------------------------ SARIF


SARIF_LEVEL = {Severity.ERROR: "error", Severity.WARNING: "warning", Severity.INFO: "note"}


def _uri(path: str) -> str:
    p = Path(path)
    try:
        return Path(os.path.relpath(p.resolve(), Path.cwd())).as_posix()
    except ValueError:
        return p.resolve().as_uri()


def to_sarif(report: Report) -> str:
    """SARIF 2.1.0 for code-scanning UIs: one run, the rules used, one result per issue."""
    rules = all_rules()
    used = sorted({i.rule for a in report.assets for i in a.issues})
    index = {r: k for k, r in enumerate(used)}
    driver_rules = []
    for rid in used:
        r = rules[rid]
        driver_rules.append(
            {
                "id": rid,
                "name": rid,
                "shortDescription": {"text": r.summary},
                "fullDescription": {"text": " ".join(r.doc.split()) or r.summary},
                "help": {"text": r.hint or r.summary},
                "defaultConfiguration": {"level": SARIF_LEVEL[r.severity]},
                "properties": {"source": r.source},
            }
        )
    results, artifacts = [], []
    for k, a in enumerate(report.assets):
        uri = _uri(a.path)
        artifacts.append({"location": {"uri": uri}})
        for i in a.issues:
            loc = {"physicalLocation": {"artifactLocation": {"uri": uri, "index": k}}}
            if i.prim:
                loc["logicalLocations"] = [{"fullyQualifiedName": i.prim, "kind": "object"}]
            text = i.message + (f" Fix: {i.hint}" if i.hint else "")
            res = {
                "ruleId": i.rule,
                "ruleIndex": index[i.rule],
                "level": SARIF_LEVEL[i.severity],
                "message": {"text": text},
                "locations": [loc],
                "properties": {"profiles": list(i.profiles)},
            }
            if i.code:
                res["properties"]["code"] = i.code
            results.append(res)
    invocations = [
        {
            "executionSuccessful": not any(a.io_error for a in report.assets),
            "exitCode": report.exit_code,
            "toolExecutionNotifications": [
                {"level": "error", "message": {"text": f"{a.path}: {a.io_error}"}}
                for a in report.assets
                if a.io_error
            ]
            + [  # a check that did not run is said, never counted as a pass
                {
                    "level": "warning",
                    "message": {"text": f"{a.path}: skipped {rule}: {reason}"},
                    "descriptor": {"id": rule},
                }
                for a in report.assets
                for reason, rules in a.skipped().items()
                for rule in rules
            ],
        }
    ]
    doc = {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [
            {
                "tool": {
                    "driver": {
                        "name": "wakeup validate",
                        "version": report.tool_version,
                        "informationUri": "https://github.com/wakeup/wakeup",
                        "rules": driver_rules,
                    }
                },
                "artifacts": artifacts,
                "invocations": invocations,
                "results": results,
            }
        ],
    }
    return json.dumps(doc, indent=2) + "\n"


def save_report(report: Report, path, fmt: str | None = None) -> Path:
    """Write `report` atomically; the format comes from `fmt` or the extension
    (.json, .xml = JUnit, .sarif, anything else = text). Returns the path."""
    from exporter.fileio import atomic_path

    path = Path(path)
    if fmt is None:
        fmt = {".json": "json", ".xml": "junit", ".sarif": "sarif"}.get(path.suffix.lower(), "text")
    with atomic_path(path, overwrite=True) as tmp:
        tmp.write_text(render(report, fmt), encoding="utf-8")
    return path
