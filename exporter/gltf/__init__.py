"""glTF 2.0 binary (.glb) export and import of a `Character`.

`write_glb(character, path)` writes the skinned, textured, animated character;
`read_glb(path)` reads such a file (ours or a compatible one) back into a `Character`.

The reader and writer are imported on first use (PEP 562), so code that needs only the GLB
container (`exporter.gltf.container`, e.g. the validator) does not pay for SciPy.
"""

from __future__ import annotations

import importlib

_EXPORTS = {"glb_bytes": "writer", "read_glb": "reader", "write_glb": "writer"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"exporter.gltf.{_EXPORTS[name]}"), name)
