"""Where the tests find their real data: `tests/data/` (provenance in tests/data/SOURCES.md).

The photos, drawings and mocap clips ship with the repository, so a fresh clone runs every
real-data test. The one clip the suite makes itself (a Reallusion CC-rig BVH, see
`reallusion_bvh`) is written under build/testdata/ on first use.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from reallusion_bvh import reallusion_text

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"
PHOTOS = DATA / "photos"
DRAWINGS = DATA / "drawings"
MOCAP = DATA / "mocap"
#: Drawings the project makes itself (tools/), not part of `items()`.
SYNTHETIC = DATA / "synthetic"
GENERATED = REPO / "build" / "testdata"


def items() -> list[Path]:
    """Every photo and drawing folder, sorted by path."""
    return sorted(p for kind in (PHOTOS, DRAWINGS) for p in kind.iterdir() if p.is_dir())


@lru_cache(maxsize=1)
def reallusion_clip() -> Path:
    """The generated CC-rig clip (rewritten only when its text changes; atomic for parallel
    test runs)."""
    text = reallusion_text(MOCAP / "cmu_12_01_walk.bvh")
    path = GENERATED / "reallusion_cc_walk.bvh"
    if not path.is_file() or path.read_text() != text:
        GENERATED.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def mocap_files() -> list[Path]:
    """The shipped clips and the generated CC-rig clip."""
    return [*sorted(MOCAP.glob("*.bvh")), reallusion_clip()]
