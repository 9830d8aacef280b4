"""Copy the three.js modules the viewer needs from node_modules into the package.

Run at build time (`python -m exporter.viewer.vendor [NODE_MODULES_THREE]`) before building a
wheel, so an installed wakeup can serve the viewer without a node_modules folder. Only
three.js's own files are copied, unchanged, with its licence; nothing is committed.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from exporter.viewer.server import VENDORED_THREE, find_three

# the module files the page imports, and the modules they import in turn
FILES = (
    "LICENSE",
    "package.json",
    "build/three.module.js",
    "build/three.core.js",
    "examples/jsm/loaders/GLTFLoader.js",
    "examples/jsm/controls/OrbitControls.js",
    "examples/jsm/utils/BufferGeometryUtils.js",
    "examples/jsm/utils/SkeletonUtils.js",
)


def vendor(source: Path | None = None, target: Path = VENDORED_THREE) -> Path:
    """Copy `FILES` from the three package at `source` into `target`; returns `target`."""
    source = Path(source) if source else find_three()
    if source.resolve() == target.resolve():
        return target
    for rel in FILES:
        (target / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source / rel, target / rel)
    return target


if __name__ == "__main__":
    print(vendor(Path(sys.argv[1]) if len(sys.argv) > 1 else None))
