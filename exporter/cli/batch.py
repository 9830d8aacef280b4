"""`wakeup batch build|validate`: many photos or assets in one run, resumable, on a local
worker pool or a Ray cluster.

    wakeup batch build SRC... --out DIR [--engine local|ray] [--workers N] [--address ADDR]
                       [--collect] [--force] [--quiet | --progress text|json] [build options]
    wakeup batch validate SRC... --out DIR [--profile P]... [--strict] [--timeout S]
                       [engine options]

SRC: photos, folders (an item folder holds image.* with mask.png, keypoints.json, ...),
globs, or a manifest (.csv / .jsonl, a row per item). Writes DIR/<name>/ per built item,
DIR/batch.jsonl (a row per item) and DIR/batch.junit.xml. Exit 0 when every item passed,
1 when any failed, 2 usage error, 4 DIR is being written by another process.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

from exporter.errors import UsageError, WakeupError


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="build many photos or validate many assets (local pool or Ray), resumable",
        description=__doc__.split("\n\n")[0],
    )
    bsub = p.add_subparsers(dest="batch_command", required=True, parser_class=type(p))
    build = bsub.add_parser(
        "build", help="photos, folders, globs or a manifest -> one character folder each"
    )
    build.add_argument("sources", nargs="+", metavar="SRC")
    _add_engine_arguments(build)
    from exporter.cli.build import add_item_options

    add_item_options(build)
    build.set_defaults(run=run_build)
    val = bsub.add_parser("validate", help="assets (files, folders, globs) against profiles")
    val.add_argument("sources", nargs="+", metavar="SRC")
    _add_engine_arguments(val)
    val.add_argument(
        "--profile",
        "-p",
        action="append",
        metavar="P",
        help="profile name or .json file; repeat or comma-separate (as in `wakeup validate`)",
    )
    val.add_argument("--strict", action="store_true", help="warnings fail too")
    val.add_argument("--max-issues", type=int, metavar="N", help="keep at most N issues per asset")
    val.add_argument("--timeout", type=float, default=60.0, metavar="S", help="per asset (60)")
    val.add_argument("--max-variants", type=int, default=16, metavar="N")
    val.add_argument("--allow-external", action="store_true")
    val.set_defaults(run=run_validate)


def _add_engine_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="batch folder (reports, items)")
    g = p.add_argument_group("engine")
    g.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local: worker processes on this machine (default); ray: Ray tasks "
        "(needs wakeup[ray])",
    )
    g.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="parallel items (default: the cores, fewer when memory is short; "
        "with ray and no --address, the local cluster's CPUs)",
    )
    g.add_argument(
        "--address", metavar="ADDR", help="with ray: join this cluster (host:port or 'auto')"
    )
    g.add_argument(
        "--collect",
        action="store_true",
        help="with ray: workers return the files to this machine, which writes DIR "
        "(when DIR is not a path every node shares)",
    )
    g.add_argument("--force", action="store_true", help="redo items that are up to date")
    g.add_argument("--quiet", action="store_true", help="no progress, no summary table")
    g.add_argument(
        "--progress",
        choices=("text", "json"),
        default="text",
        help="on stderr: a progress line, or one JSON event per item start and end",
    )


class _RowParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def row_parser() -> argparse.ArgumentParser:
    """The options a manifest row may set: the photo's side files and every build option."""
    from exporter.cli.build import add_item_options

    p = _RowParser(add_help=False, prog="manifest")
    p.add_argument("--annotations", type=Path)
    p.add_argument("--mask", type=Path)
    p.add_argument("--labels", type=Path)
    p.add_argument("--person", type=int)
    add_item_options(p)
    return p


def row_argv(parser: argparse.ArgumentParser, fields: dict, base: Path) -> list[str]:
    """A manifest row as command-line words: `{"texture_size": 512}` -> `--texture-size 512`;
    true flags stand alone, lists repeat the option (`;` separates them in a CSV cell), and
    relative paths start from the manifest's folder."""
    actions = {a.dest: a for a in parser._actions if a.option_strings}
    argv: list[str] = []
    for key, value in fields.items():
        action = actions.get(key.replace("-", "_"))
        if action is None:
            raise UsageError(f"unknown option {key!r} (a column must be a `wakeup build` option)")
        flag = action.option_strings[-1]
        if action.nargs == 0:  # store_true
            if str(value).strip().lower() in ("1", "true", "yes", "on"):
                argv.append(flag)
            continue
        values = value if isinstance(value, list) else [value]
        if isinstance(action, argparse._AppendAction) and isinstance(value, str):
            values = [v for v in value.split(";") if v.strip()]
        for v in values:
            v = str(v).strip()
            if action.type is Path and not Path(v).is_absolute():
                v = str(base / v)
            argv += [flag, v]
    return argv


def build_tasks(args: argparse.Namespace):
    """(tasks, early failed rows by name, every item's name in input order) for
    `batch build`."""
    from exporter.batch.items import content_key, expand_sources, unique_names
    from exporter.batch.work import BuildTask, failed_row
    from exporter.cli.build import item_options
    from exporter.cli.common import check_person_option, error_message

    sources = expand_sources([str(s) for s in args.sources])
    if not sources:
        raise UsageError("no photos found in the given sources")
    parser = row_parser()
    item_options(args, None, None)  # bad batch-wide values are a usage error, not N rows
    tasks, early = [], {}
    names = unique_names(sources)
    for src, name in zip(sources, names, strict=True):
        where = f"{src.photo}" if src.row is None else f"manifest line {src.row}"
        try:
            ns = parser.parse_args(row_argv(parser, src.fields, src.base), copy.copy(args))
            check_person_option(ns)
            options, save = item_options(ns, ns.annotations, ns.mask)
            if not src.photo.is_file():
                raise _missing(src.photo)
            key = content_key("build", src.photo, options, save)
            tasks.append(
                BuildTask(name, src.photo, options, save, args.out / name, key, args.collect)
            )
        except WakeupError as exc:
            text = error_message(exc)
            message = text if src.row is None else f"{where}: {text}"
            early[name] = failed_row(name, None, str(src.photo), exc.exit_code, message, "input")
    return tasks, early, names


def _missing(path: Path):
    from exporter.errors import InputError

    what = "is not a file" if path.exists() else "does not exist"
    return InputError(f"{path} {what}")


def validate_tasks(args: argparse.Namespace):
    """The tasks of `batch validate`: one per asset, named by its path."""
    from exporter.batch.items import content_key
    from exporter.batch.work import ValidateTask
    from exporter.validate import expand_paths, prepare

    files = expand_paths([str(s) for s in args.sources])
    _, checks, options = prepare(
        args.profile,
        timeout=args.timeout,
        allow_external=args.allow_external,
        strict=args.strict,
        max_issues=args.max_issues,
        max_variants=args.max_variants,
    )
    key = [content_key("validate", Path(f), checks, options) for f in files]
    return [ValidateTask(f, f, tuple(checks), options, k) for f, k in zip(files, key, strict=True)]


def run_build(args: argparse.Namespace) -> int:
    return _run("build", args, *build_tasks(args))


def run_validate(args: argparse.Namespace) -> int:
    return _run("validate", args, validate_tasks(args), {}, None)


def _run(kind: str, args, tasks: list, early: dict, names: list[str] | None) -> int:
    from exporter.batch import run_batch
    from exporter.batch.report import JUNIT, ROWS, BatchProgress, summary_table

    if args.engine != "ray" and (args.address or args.collect):
        raise UsageError("--address and --collect are options of --engine ray")
    progress = BatchProgress(len(tasks) + len(early), "quiet" if args.quiet else args.progress)
    result = run_batch(
        kind,
        tasks,
        args.out,
        early=early,
        names=names,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        force=args.force,
        progress=progress,
    )
    if not args.quiet:
        out = sys.stderr if args.progress == "json" else sys.stdout
        print("\n".join(summary_table(kind, result.rows, result.seconds)), file=out)
        print(f"wrote {args.out / ROWS} and {args.out / JUNIT}", file=out)
    if result.interrupted:
        print("wakeup: interrupted; finished items are kept, a rerun resumes", file=sys.stderr)
    return result.exit_code
