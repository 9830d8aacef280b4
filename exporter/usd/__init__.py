"""USD output and input of a `Character`: a UsdSkel stage as `.usda`, `.usdc` or `.usdz`.

Nothing else in the project talks to the USD API for characters; other rooms hand a
`Character` to `write_character` and get one back from `read_character`.

The reader and writer are imported on first use (PEP 562), so code that needs only the
export options (`exporter.usd.options`, e.g. the build's `SaveOptions`) does not load USD
(0.15-0.2 s): a build that fails before its export never does.
"""

from __future__ import annotations

import importlib

from exporter.usd.options import ExportOptions

_EXPORTS = {"read_character": "reader", "write_character": "writer"}
__all__ = ["ExportOptions", *sorted(_EXPORTS)]


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"exporter.usd.{_EXPORTS[name]}"), name)
