"""One build per item for the slow pipeline tests, shared within a pytest session.

The stretch, crease, head and silhouette tests (and the men's chest test of
test_fit_gender.py) each measure the sample and the photos and drawings of tests/data; each
building its own, CI built every item three to four times over (a build takes 10-20 s).
`built(folder)` builds an item once with options that serve all of them and keeps the
`BuildResult` in memory:

* the four built-in clips: the stretch test plays each, and the head test's close-up frame
  is from the first, run, as with the default clips (the skin, relaxed over all four, may
  differ slightly from a run-only build's);
* a 512 px atlas for the head test's textured close-ups.

What the tests assert does not depend on either: the clips change only the skin weights
(`relax_skin`) and the atlas size only UVs and texture, never the welded mesh's points,
faces or part labels, the fit or the reconstruction. A test that measures the texture itself (PSNR
depends on its size) keeps its own build. Builds are deterministic, so the order the tests
run in does not change what they see.

The cache is per process: under xdist each test of these names its item's group
(`per_item`), so one worker builds an item and runs all of its tests.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from measure_creases import build_item

from exporter.pipeline import BuildResult

CLIPS = ("run", "walk", "jump", "idle")
TEXTURE_SIZE = 512


@cache
def built(folder: Path) -> BuildResult:
    """The item in `folder` (image.*, and keypoints.json / mask.png when present), built once
    per session with `CLIPS` and a `TEXTURE_SIZE` atlas."""
    return build_item(folder, TEXTURE_SIZE, CLIPS)


def per_item(values: Iterable, folder: Callable[..., Path] = Path) -> list:
    """`values` as parameters, each in the xdist group of its item's folder `folder(value)`,
    so that the tests of one item share one worker and its one build."""
    return [
        pytest.param(v, marks=pytest.mark.xdist_group(f"built:{folder(v).name}")) for v in values
    ]
