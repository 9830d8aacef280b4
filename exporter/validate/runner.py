"""Run the planned checks on assets: one asset per worker process, with a time limit.

`check_asset` does the work for one file (raw checks, safe stage open, stage checks, glTF
checks) and never raises for anything the file can cause. `run_assets` spreads assets over
`jobs` worker processes (forkserver, so each worker starts from a clean, pre-imported
interpreter); a worker that exceeds the time limit or dies is killed and replaced, and its
asset fails ``validator.time_limit`` / ``validator.internal_error``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing as mp
import os
import time
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path

from exporter.validate.catalogue import all_rules
from exporter.validate.context import AssetContext, asset_format
from exporter.validate.model import AssetReport, CheckRun, Issue, Severity


@dataclass(frozen=True)
class PlannedCheck:
    """A picklable check: rule id, params, severity override, profiles."""

    rule: str
    params: dict
    severity: int | None
    profiles: tuple[str, ...]


@dataclass(frozen=True)
class Options:
    allow_external: bool = False
    timeout: float = 60.0
    strict: bool = False
    max_issues: int | None = None
    max_variants: int = 16  # variant combinations checked besides the default (0: none)


def _issue(rule: str, sev: Severity, msg: str, profiles, prim=None, hint=None, code=None):
    return Issue(rule, sev, msg, prim, hint, code, tuple(profiles))


def _profile_verdicts(fmt: str, checks: list[PlannedCheck], issues, strict: bool) -> dict:
    rules = all_rules()
    worst = Severity.WARNING if strict else Severity.ERROR
    names = []
    for c in checks:
        for p in c.profiles:
            if p not in names:
                names.append(p)
    out = {}
    for name in names:
        applicable = any(name in c.profiles and fmt in rules[c.rule].formats for c in checks)
        failed = any(name in i.profiles and i.severity >= worst for i in issues)
        out[name] = "fail" if failed else ("pass" if applicable else "n/a")
    return out


def check_asset(path: str, checks: list[PlannedCheck], options: Options) -> AssetReport:
    """Validate one asset in this process. Never raises for problems of the file."""
    t0 = time.perf_counter()
    p = Path(path)
    fmt = asset_format(p)
    if not p.is_file() or not os.access(p, os.R_OK):
        why = "no such file" if not p.exists() else "not a readable file"
        return AssetReport(str(path), fmt, (), (), {}, time.perf_counter() - t0, io_error=why)
    if fmt == "unknown":
        return AssetReport(
            str(path),
            fmt,
            (),
            (),
            {},
            time.perf_counter() - t0,
            io_error="not a USD (.usd/.usda/.usdc/.usdz) or glTF (.gltf/.glb) file",
        )
    rules = all_rules()
    ctx = AssetContext(p, allow_external=options.allow_external, timeout=options.timeout)
    ctx.pixar_selected = {c.rule for c in checks if rules[c.rule].source == "pxr.UsdValidation"}
    applicable = [c for c in checks if fmt in rules[c.rule].formats]
    runs: list[CheckRun] = []
    issues: list[Issue] = []

    def run_phase(phase: str, skip: str | None = None) -> None:
        for c, status, found, dt, reason in _run_checks(ctx, applicable, phase, skip):
            runs.append(CheckRun(c.rule, c.params, c.profiles, status, len(found), dt, reason))
            issues.extend(found)

    run_phase("raw")
    if fmt in ("glb", "gltf"):
        run_phase("gltf", ctx.skip_stage)
    else:
        if ctx.skip_stage is None:
            ctx.open_stage()
            run_phase("open")
            run_phase("stage", None if ctx.stage is not None else "the stage did not open")
            if ctx.stage is not None and options.max_variants > 0:
                runs[:] = _check_variants(ctx, applicable, options.max_variants, runs, issues)
        else:
            run_phase("open", ctx.skip_stage)
            run_phase("stage", ctx.skip_stage)
    for c in applicable:  # meta rules: findings come from the runner (time limit, crashes)
        if rules[c.rule].phase == "meta":
            n = sum(i.rule == c.rule for i in issues)
            runs.append(CheckRun(c.rule, c.params, c.profiles, "fail" if n else "pass", n, 0.0))

    # one problem, one report: drop findings of rules superseded by a rule that fired
    fired = {i.rule for i in issues}
    dropped = {s for r in fired for s in rules[r].supersedes}
    issues = [i for i in issues if i.rule not in dropped]
    issues.sort(key=lambda i: (-int(i.severity), i.prim or "", i.rule))
    truncated = 0
    if options.max_issues is not None and len(issues) > options.max_issues:
        truncated = len(issues) - options.max_issues
        issues = issues[: options.max_issues]
    verdicts = _profile_verdicts(fmt, checks, issues, options.strict)
    return AssetReport(
        str(path),
        fmt,
        tuple(issues),
        tuple(runs),
        verdicts,
        time.perf_counter() - t0,
        truncated=truncated,
    )


def _run_checks(ctx, applicable, phase: str, skip: str | None = None, prefix: str = ""):
    """Run the checks of one phase on ctx: yields (check, status, issues, seconds, reason)."""
    rules = all_rules()
    for c in applicable:
        rule = rules[c.rule]
        if rule.phase != phase:
            continue
        if skip:
            yield c, "skip", [], 0.0, skip
            continue
        t = time.perf_counter()
        ctx.skip_reason = None
        found: list[Issue] = []
        try:
            for f in rule.check(ctx, c.params):
                sev = (
                    Severity(c.severity)
                    if c.severity is not None
                    else (f.severity if f.severity is not None else rule.severity)
                )
                found.append(
                    _issue(
                        c.rule,
                        sev,
                        prefix + f.message,
                        c.profiles,
                        f.prim,
                        f.hint or rule.hint,
                        f.code,
                    )
                )
        except Exception as exc:  # a validator bug: reported, never raised
            found.append(
                _issue(
                    "validator.internal_error",
                    Severity.ERROR,
                    f"{prefix}rule {c.rule} crashed: {type(exc).__name__}: {exc}",
                    c.profiles,
                )
            )
        dt = time.perf_counter() - t
        status = "fail" if found else ("skip" if ctx.skip_reason else "pass")
        yield c, status, found, dt, ctx.skip_reason


def variant_combinations(stage, limit: int) -> list[tuple[str, dict]]:
    """Variant selections of the default prim other than the current one (at most `limit`)."""
    import itertools

    prim = stage.GetDefaultPrim()
    if not prim:
        return []
    vsets = prim.GetVariantSets()
    names = list(vsets.GetNames())
    if not names:
        return []
    current = {n: vsets.GetVariantSelection(n) for n in names}
    choices = [list(vsets.GetVariantSet(n).GetVariantNames()) for n in names]
    out = []
    for combo in itertools.product(*choices):
        sel = dict(zip(names, combo, strict=True))
        if sel == current:
            continue
        out.append((",".join(f"{k}={v}" for k, v in sel.items()), sel))
        if len(out) >= limit:
            break
    return out


def _check_variants(ctx, applicable, limit: int, runs: list, issues: list) -> list:
    """Re-run the stage checks under every other variant selection of the default prim
    (like usdchecker); new findings are prefixed with the selection. Returns updated runs."""
    combos = variant_combinations(ctx.stage, limit)
    if not combos:
        return runs
    seen = {(i.rule, i.prim, i.message) for i in issues}
    extra: dict[int, list[Issue]] = {}
    stage = ctx.stage
    session = stage.GetSessionLayer()
    prim = stage.GetDefaultPrim()
    for label, sel in combos:
        with _session_edit(stage):
            for name, value in sel.items():
                prim.GetVariantSets().GetVariantSet(name).SetVariantSelection(value)
            vctx = ctx.fork()
            prefix = f"[variant {label}] "
            for c, _status, found, _dt, _reason in _run_checks(
                vctx, applicable, "stage", prefix=prefix
            ):
                for i in found:
                    key = (i.rule, i.prim, i.message[len(prefix) :])
                    if key not in seen:
                        seen.add(key)
                        extra.setdefault(id(c), []).append(i)
                        issues.append(i)
        session.Clear()
    if not extra:
        return runs
    by_check = {
        (c.rule, json.dumps(c.params, sort_keys=True), c.profiles): len(extra[id(c)])
        for c in applicable
        if id(c) in extra
    }
    out = []
    for r in runs:
        n = by_check.get((r.rule, json.dumps(r.params, sort_keys=True), r.profiles), 0)
        out.append(dataclasses.replace(r, status="fail", issues=r.issues + n) if n else r)
    return out


@contextlib.contextmanager
def _session_edit(stage):
    target = stage.GetEditTarget()
    stage.SetEditTarget(stage.GetSessionLayer())
    try:
        yield
    finally:
        stage.SetEditTarget(target)


def _failure(path: str, rule: str, message: str, checks, options, seconds: float) -> AssetReport:
    profiles = tuple(dict.fromkeys(n for c in checks for n in c.profiles))
    issue = _issue(rule, Severity.ERROR, message, profiles, hint=all_rules()[rule].hint)
    fmt = asset_format(Path(path))
    verdicts = _profile_verdicts(fmt, checks, [issue], options.strict)
    return AssetReport(str(path), fmt, (issue,), (), verdicts, seconds)


# ------------------------------------------------------------------------------ workers


def _worker(conn) -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)  # USD's diagnostics would flood CI logs; findings carry the facts
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        index, path, checks, options = task
        conn.send((index, check_asset(path, checks, options)))


class _Worker:
    def __init__(self, ctx, target=None):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=target or _worker, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.task = None
        self.started = 0.0

    def stop(self, kill: bool = False) -> None:
        try:
            if kill:
                self.proc.kill()
            else:
                self.conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _died(w: _Worker, path: str, checks, options: Options) -> AssetReport:
    w.proc.join(timeout=2)
    msg = f"the worker process died while checking this asset (exit code {w.proc.exitcode})"
    return _failure(
        path, "validator.internal_error", msg, checks, options, time.monotonic() - w.started
    )


def _timed_out(w: _Worker, path: str, checks, options: Options) -> AssetReport:
    msg = f"checking took longer than the {options.timeout:g} s time limit"
    seconds = time.monotonic() - w.started
    return _failure(path, "validator.time_limit", msg, checks, options, seconds)


class Checker:
    """One long-lived worker process checking assets one at a time, with the time limit and
    crash handling of `run_assets` (for callers that hand out single assets themselves, like
    `wakeup batch validate`). Use as a context manager, or call `close()`."""

    def __init__(self) -> None:
        self._ctx = _mp_context()
        self._worker: _Worker | None = None

    def check(self, path: str, checks: list[PlannedCheck], options: Options) -> AssetReport:
        p = Path(path)
        if not os.path.isfile(p) or not os.access(p, os.R_OK) or asset_format(p) == "unknown":
            return check_asset(path, checks, options)
        w = self.start()
        w.started = time.monotonic()
        w.conn.send((0, path, checks, options))
        if wait([w.conn], timeout=options.timeout):
            try:
                return w.conn.recv()[1]
            except (EOFError, OSError):
                report = _died(w, path, checks, options)
        else:
            report = _timed_out(w, path, checks, options)
        w.stop(kill=True)
        self._worker = None
        return report

    def start(self) -> _Worker:
        """The worker process (started now if it is not running)."""
        self._worker = self._worker or _Worker(self._ctx)
        return self._worker

    def close(self) -> None:
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def __enter__(self) -> Checker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _mp_context():
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["exporter.validate.runner", "exporter.validate.warm"])
    return ctx


def start_workers_early() -> None:
    """Boot the forkserver now (it returns at once), so it imports USD and the rules while
    this process loads the profiles and plans the checks: a cold `wakeup validate FILE`
    then waits for about one interpreter's imports, not for two in a row."""
    from multiprocessing import forkserver

    _mp_context()
    with contextlib.suppress(OSError):  # no process support: run_assets falls back
        forkserver.ensure_running()


def run_assets(
    paths: list[str],
    checks: list[PlannedCheck],
    options: Options,
    jobs: int = 1,
    isolate: bool = True,
    target=None,
) -> list[AssetReport]:
    """Check every path; results in input order. `isolate=False` runs in this process.

    `target` replaces the worker loop (an importable function taking the pipe; for tests).
    """
    if not isolate:
        return [check_asset(p, checks, options) for p in paths]
    ctx = _mp_context()
    results: list[AssetReport | None] = [None] * len(paths)
    for i, p in enumerate(paths):  # unreadable or unknown files need no worker
        if not os.path.isfile(p) or not os.access(p, os.R_OK) or asset_format(Path(p)) == "unknown":
            results[i] = check_asset(p, checks, options)
    pending = [i for i in range(len(paths)) if results[i] is None][::-1]
    if not pending:
        return [r for r in results if r is not None]
    try:
        workers = [_Worker(ctx, target) for _ in range(max(1, min(jobs, len(pending))))]
    except OSError as exc:  # no process support here (sandbox): check in-process, no limit
        import warnings

        warnings.warn(
            f"cannot start validator workers ({exc}); checking in-process without a time limit",
            RuntimeWarning,
            stacklevel=2,
        )
        for i in pending:
            results[i] = check_asset(paths[i], checks, options)
        return [r for r in results if r is not None]
    try:
        while pending or any(w.task is not None for w in workers):
            for w in workers:
                if w.task is None and pending:
                    i = pending.pop()
                    w.task, w.started = i, time.monotonic()
                    w.conn.send((i, paths[i], checks, options))
            busy = [w for w in workers if w.task is not None]
            now = time.monotonic()
            wait_for = max(0.0, min(w.started + options.timeout for w in busy) - now)
            ready = wait([w.conn for w in busy], timeout=wait_for)
            for w in list(workers):
                if w.task is None:
                    continue
                i = w.task
                if w.conn in ready:
                    try:
                        idx, report = w.conn.recv()
                        results[idx] = report
                        w.task = None
                        continue
                    except (EOFError, OSError):
                        results[i] = _died(w, paths[i], checks, options)
                elif time.monotonic() - w.started >= options.timeout:
                    results[i] = _timed_out(w, paths[i], checks, options)
                else:
                    continue
                w.stop(kill=True)
                workers[workers.index(w)] = _Worker(ctx, target)
    finally:
        for w in workers:
            w.stop()
    return [r for r in results if r is not None]
