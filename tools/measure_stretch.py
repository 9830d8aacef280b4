"""Edge stretching of UsdSkel assets, for checking characters made elsewhere.

For each .usda/.usdc/.usdz, every SkelAnimation is bound in turn and the mesh skinned by
UsdSkel at 24 times (`exporter.usd.stretch`); prints one JSON object
``{asset: {"seconds": .., "clips": {clip: {"max_edge_elongation_cm": .., "edges_over_5cm": ..,
...}}, "warning": line or null}}``. An asset USD cannot read gets ``{"error": message}`` and
the exit code is 3 (the README's input-error code).

Run: ``uv run python tools/measure_stretch.py ASSET [ASSET ...]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from exporter.errors import InputError
from exporter.usd.stretch import measure_stretch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("assets", nargs="+", type=Path, metavar="ASSET")
    args = parser.parse_args(argv)
    out, code = {}, 0
    for path in args.assets:
        t = time.perf_counter()
        try:
            report = measure_stretch(path)
        except InputError as exc:
            out[str(path)], code = {"error": str(exc)}, InputError.exit_code
            continue
        out[str(path)] = {
            "seconds": round(time.perf_counter() - t, 3),
            "clips": report.to_dict(),
            "warning": report.warning(),
        }
    json.dump(out, sys.stdout, indent=2)
    print()
    return code


if __name__ == "__main__":
    sys.exit(main())
