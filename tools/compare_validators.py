"""Side by side: `wakeup validate` vs NVIDIA's asset validator (usd-validation-nvidia).

NVIDIA's package pins usd-core <26.09, so it runs in its own venv made by
`tools/setup_nvidia_validator.sh` ($WAKEUP_NVVAL_VENV, default ~/.cache/wakeup/nvval). Both
validators check the same corpus (tests/fixtures/validate: the good assets, one asset per
rule, the malformed files). For each asset with an injected problem we say whether each
validator reports something it does not report on the good asset, and compare the time per
asset (measured inside each process, so interpreter start-up is not counted).

Run: ``uv run python tools/compare_validators.py [--json out.json]``. Not part of the tests.

``--cold FILE [--runs N]`` instead times both as a user runs them on one file, each a fresh
process: ``wakeup validate FILE --profile core`` against NVIDIA's ``nvidia_usd_validate FILE``,
alternated N times (default 9), and prints the medians and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
VENV = Path(os.environ.get("WAKEUP_NVVAL_VENV", Path.home() / ".cache" / "wakeup" / "nvval"))

# Runs inside NVIDIA's venv: validate each path with the default rules, one JSON line each.
DRIVER = r"""
import json, sys, time, warnings
warnings.filterwarnings("ignore")
import usd_validation_nvidia as nv
engine = nv.ValidationEngine()
for path in sys.argv[1:]:
    t = time.perf_counter()
    try:
        res = engine.validate(path)
        issues = [{"rule": getattr(i.rule, "__name__", None) if i.rule else None,
                   "severity": i.severity.name, "message": str(i.message)[:300],
                   "at": str(i.at) if i.at is not None else None} for i in res.issues]
        err = None
    except Exception as exc:
        issues, err = [], f"{type(exc).__name__}: {exc}"[:300]
    print(json.dumps({"path": path, "seconds": time.perf_counter() - t, "issues": issues,
                      "exception": err}), flush=True)
"""


def run_nvidia(
    paths: list[str], timeout: float = 600, python: Path | None = None
) -> dict[str, dict]:
    """NVIDIA's findings per path: {path: {"seconds", "issues", "exception"}}, from one
    process of `python` (default: the venv's) running its default rules."""
    python = python or VENV / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"no NVIDIA venv at {VENV}: run tools/setup_nvidia_validator.sh first")
    out: dict[str, dict] = {}
    todo = list(paths)
    while todo:  # restart after a crash, skipping the asset that crashed it
        proc = subprocess.run(
            [str(python), "-c", DRIVER, *todo],
            capture_output=True,
            timeout=timeout,
            check=False,
            text=True,
        )
        for line in proc.stdout.splitlines():
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[d["path"]] = d
        todo = [p for p in todo if p not in out]
        if todo:
            out[todo[0]] = {
                "path": todo[0],
                "seconds": None,
                "issues": [],
                "exception": f"validator process died (exit {proc.returncode})",
            }
            todo = todo[1:]
    return out


def _key(issue: dict) -> tuple:
    return (issue.get("rule"), issue.get("severity"))


def cold_start(path: str, runs: int) -> dict:
    """Median wall seconds of one cold `wakeup validate` and one cold NVIDIA driver run."""
    import statistics

    wakeup = Path(sys.executable).with_name("wakeup")
    commands = {
        "wakeup": [str(wakeup), "validate", path, "--profile", "core"],
        "nvidia": [str(VENV / "bin" / "nvidia_usd_validate"), path],
    }
    seconds: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(runs):
        for name, cmd in commands.items():  # alternated: both see the same machine load
            t = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=False)
            seconds[name].append(time.perf_counter() - t)
    median = {name: statistics.median(v) for name, v in seconds.items()}
    return {
        "file": path,
        "runs": runs,
        "wakeup_median_s": round(median["wakeup"], 3),
        "nvidia_median_s": round(median["nvidia"], 3),
        "ratio_wakeup_over_nvidia": round(median["wakeup"] / median["nvidia"], 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the comparison as JSON")
    ap.add_argument("--cold", metavar="FILE", help="time cold whole-command runs on FILE")
    ap.add_argument("--runs", type=int, default=9, help="with --cold: runs of each (9)")
    args = ap.parse_args(argv)
    if args.cold:
        print(json.dumps(cold_start(args.cold, args.runs), indent=2))
        return 0

    from exporter.validate import validate
    from exporter.validate.profiles import shipped_profiles

    corpus = ROOT / "tests" / "fixtures" / "validate"
    man = json.loads((corpus / "manifest.json").read_text())
    good = str(corpus / "good" / "character.usda")
    cases = {
        rid: str(corpus / e["path"])
        for rid, e in sorted(man["rules"].items())
        if not e.get("generated") and not e["path"].endswith(".glb")
    }
    malformed = {
        f"malformed/{m}": str(corpus / "malformed" / m)
        for m in man["malformed"]
        if not m.endswith((".glb", ".gltf"))
    }
    paths = [good, *cases.values(), *malformed.values()]

    t = time.perf_counter()
    ours = {a.path: a for a in validate(paths, shipped_profiles(), jobs=1).assets}
    ours_wall = time.perf_counter() - t
    t = time.perf_counter()
    nv = run_nvidia(paths)
    nv_wall = time.perf_counter() - t

    bad = {"FAILURE", "ERROR", "WARNING"}
    nv_base = {_key(i) for i in nv[good]["issues"] if i["severity"] in bad}
    rows = []
    for name, path in [*cases.items(), *malformed.items()]:
        mine = sorted({i.rule for i in ours[path].issues})
        theirs = sorted(
            {
                i["rule"] or "?"
                for i in nv[path]["issues"]
                if i["severity"] in bad and _key(i) not in nv_base
            }
        )
        if nv[path].get("exception"):
            theirs.append(f"EXCEPTION({nv[path]['exception'][:60]})")
        rows.append(
            {
                "problem": name,
                "ours": mine,
                "nvidia": theirs,
                "ours_finds": bool(mine),
                "nvidia_finds": bool(theirs),
            }
        )

    def engine_problem(name: str) -> bool:
        return name.split(":")[0].split(".")[0] in (
            "skel",
            "arkit",
            "ue",
            "unity",
            "blender",
            "gltf",
            "shade",
            "geom",
            "stage",
        )

    w = max(len(r["problem"]) for r in rows)
    print(f"{'problem (injected)'.ljust(w)}  ours  nvidia  nvidia rules (new vs good asset)")
    for r in rows:
        print(
            f"{r['problem'].ljust(w)}  {'yes ' if r['ours_finds'] else 'NO  '}  "
            f"{'yes   ' if r['nvidia_finds'] else 'no    '}  {', '.join(r['nvidia'])[:90]}"
        )
    eng = [r for r in rows if engine_problem(r["problem"])]
    ours_t = sum(ours[p].seconds for p in paths)
    nv_t = sum(nv[p]["seconds"] or 0.0 for p in paths)
    summary = {
        "assets": len(paths),
        "problems": len(rows),
        "ours_found": sum(r["ours_finds"] for r in rows),
        "nvidia_found": sum(r["nvidia_finds"] for r in rows),
        "engine_problems": len(eng),
        "engine_ours_found": sum(r["ours_finds"] for r in eng),
        "engine_nvidia_found": sum(r["nvidia_finds"] for r in eng),
        "nvidia_on_good_asset": sorted({f"{k[0]}:{k[1]}" for k in nv_base}),
        "ours_seconds_per_asset": round(ours_t / len(paths), 4),
        "nvidia_seconds_per_asset": round(nv_t / len(paths), 4),
        "time_ratio_nvidia_over_ours": round(nv_t / ours_t, 2) if ours_t else None,
        "ours_wall_seconds": round(ours_wall, 2),
        "nvidia_wall_seconds": round(nv_wall, 2),
        "nvidia_crashed_on": [
            r["problem"] for r in rows if any("EXCEPTION" in x or "died" in x for x in r["nvidia"])
        ],
    }
    print(json.dumps(summary, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
