"""`wakeup validate ASSET…`: engine import rules for USD and glTF assets, for people and CI.

Exit codes: 0 every asset passes, 1 some rule failed (warnings too with --strict), 2 usage
error or an asset that cannot be read.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

from exporter.errors import UsageError


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="check USD/glTF assets against engine profiles (text, JSON, JUnit, SARIF)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "assets",
        nargs="*",
        metavar="ASSET",
        help="files, folders (searched recursively) or glob patterns",
    )
    p.add_argument(
        "--profile",
        "-p",
        action="append",
        metavar="P",
        help="profile name or .json file; repeat or comma-separate "
        "(default: core,arkit,unreal,unity,blender,gltf)",
    )
    p.add_argument("--format", "-f", choices=("text", "json", "junit", "sarif"), default="text")
    p.add_argument(
        "--output",
        "-o",
        metavar="FILE",
        help="write the report here (default: stdout); the summary still prints",
    )
    p.add_argument("--json", metavar="FILE", help="also write a JSON report")
    p.add_argument("--junit", metavar="FILE", help="also write a JUnit XML report")
    p.add_argument("--sarif", metavar="FILE", help="also write a SARIF 2.1.0 report")
    p.add_argument("--strict", action="store_true", help="warnings fail too")
    p.add_argument("--max-issues", type=int, metavar="N", help="report at most N issues per asset")
    p.add_argument("--jobs", "-j", type=int, default=1, metavar="N", help="parallel workers")
    p.add_argument(
        "--timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="time limit per asset in seconds (default 60)",
    )
    p.add_argument(
        "--max-variants",
        type=int,
        default=16,
        metavar="N",
        help="also check up to N other variant selections of the default prim (0: none)",
    )
    p.add_argument(
        "--allow-external",
        action="store_true",
        help="follow references that leave the asset's folder or package",
    )
    p.add_argument(
        "--fix",
        action="store_true",
        help="write a corrected copy NAME.fixed.EXT with the fixable rules' fixers",
    )
    p.add_argument("--in-place", action="store_true", help="with --fix: overwrite the input")
    p.add_argument("--fix-dir", metavar="DIR", help="with --fix: write corrected copies here")
    p.add_argument("--list-rules", action="store_true", help="list the rules (of --profile)")
    p.add_argument("--list-profiles", action="store_true", help="list the shipped profiles")
    p.add_argument("--explain", metavar="RULE", help="describe one rule and where it comes from")
    p.set_defaults(run=run)


def _list_rules(profiles) -> str:
    from exporter.validate import all_rules, load_profiles
    from exporter.validate.profiles import plan

    if profiles:
        checks = plan(load_profiles(profiles))
        rows = [
            (
                c.rule.id,
                (c.severity or c.rule.severity).label,
                ",".join(c.profiles),
                c.params,
                c.rule.summary,
            )
            for c in checks
        ]
    else:
        rows = [(r.id, r.severity.label, "", r.params, r.summary) for r in all_rules().values()]
    width = max(len(r[0]) for r in rows)
    out = []
    for rid, sev, profs, params, summary in rows:
        extra = f" {params}" if params else ""
        where = f" [{profs}]" if profs else ""
        out.append(f"{rid.ljust(width)}  {sev:7s} {summary}{extra}{where}")
    return "\n".join(out) + f"\n{len(rows)} rule check(s)\n"


def _explain(rule_id: str) -> str:
    from exporter.validate import get_rule
    from exporter.validate.profiles import load_profiles, shipped_profiles

    r = get_rule(rule_id)
    d = r.describe()
    profs = [p.name for p in load_profiles(shipped_profiles()) if rule_id in p.rules]
    lines = [f"{d['id']}  ({d['severity']}, {d['source']})", "", d["summary"], ""]
    lines += [
        textwrap.fill(par, 96)
        for par in textwrap.dedent(r.doc).strip().split("\n\n")
        for par in [" ".join(par.split())]
    ]
    lines += [
        "",
        f"fix hint:   {d['hint'] or '-'}",
        f"fixer:      {'yes (--fix)' if d['fixable'] or hasattr(r, 'fix_file') else 'no'}",
        f"formats:    {', '.join(d['formats'])}",
        f"parameters: {d['params'] or '-'}",
        f"profiles:   {', '.join(profs) or '(none shipped; add it in a profile file)'}",
    ]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    if args.assets and not (args.explain or args.list_profiles or args.list_rules):
        # the workers' forkserver imports USD while this process loads the rules
        from exporter.validate.runner import start_workers_early

        start_workers_early()
    from exporter.validate import validate
    from exporter.validate.formats import render, save_report, summary_table
    from exporter.validate.profiles import load_profiles, shipped_profiles

    if args.explain:
        sys.stdout.write(_explain(args.explain))
        return 0
    if args.list_profiles:
        for p in load_profiles(shipped_profiles()):
            print(f"{p.name:10s} {len(p.rules):3d} rules  {p.title}")
        return 0
    if args.list_rules:
        sys.stdout.write(_list_rules(args.profile))
        return 0
    if not args.assets:
        raise UsageError("give at least one ASSET (or --list-rules / --explain RULE)")
    if args.in_place and not args.fix:
        raise UsageError("--in-place only makes sense with --fix")
    report = validate(
        args.assets,
        args.profile,
        jobs=args.jobs,
        timeout=args.timeout,
        allow_external=args.allow_external,
        strict=args.strict,
        max_issues=args.max_issues,
        fix=args.fix,
        in_place=args.in_place,
        fix_dir=args.fix_dir,
        max_variants=args.max_variants,
    )
    if args.output:
        save_report(report, args.output, args.format)
        print("\n".join(summary_table(report)))
    else:
        sys.stdout.write(render(report, args.format))
    for fmt, path in (("json", args.json), ("junit", args.junit), ("sarif", args.sarif)):
        if path:
            save_report(report, path, fmt)
    return report.exit_code
