"""Validator speed on the fixture corpus: assets per second with 1 and 2 worker processes.

`run() -> dict` is the `tools/bench.py validate` section; run directly it prints the JSON.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "fixtures" / "validate"


def corpus() -> list[str]:
    """Every committed fixture asset: good assets, one per rule, and the malformed ones."""
    man = json.loads((CORPUS / "manifest.json").read_text())
    files = [CORPUS / p for p in man["good"]]
    files += [CORPUS / e["path"] for e in man["rules"].values() if not e.get("generated")]
    files += [CORPUS / "malformed" / m for m in man["malformed"]]
    return [str(f) for f in files]


def run(repeat: int = 1) -> dict:
    sys.path.insert(0, str(ROOT))
    from exporter.validate import DEFAULT_PROFILES, validate

    files = corpus()
    validate(files[:2], DEFAULT_PROFILES, jobs=1)  # start the forkserver once
    out = {"assets": len(files), "profiles": list(DEFAULT_PROFILES)}
    for jobs in (1, 2):
        best = None
        for _ in range(repeat):
            t = time.perf_counter()
            report = validate(files, DEFAULT_PROFILES, jobs=jobs)
            dt = time.perf_counter() - t
            best = dt if best is None else min(best, dt)
        out[f"jobs{jobs}_seconds"] = round(best, 3)
        out[f"jobs{jobs}_assets_per_second"] = round(len(files) / best, 2)
        out[f"jobs{jobs}_mean_seconds_per_asset_in_worker"] = round(
            sum(a.seconds for a in report.assets) / len(files), 4
        )
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
