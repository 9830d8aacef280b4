"""wakeup: one photo of a person in, a game-engine-ready animated 3D character out.

The Python API (each name is imported on first use, so ``import exporter`` stays cheap)::

    import exporter

    result = exporter.build("photo.jpg", exporter.BuildOptions(clip_names=("walk",)))
    exporter.save(result, "out/")  # or "out/hero.glb": the format from the suffix

`build(photo, options) -> BuildResult` (the `Character`, metrics, notes, timings),
`save(result, path, formats)`, `validate(paths, profiles) -> Report`,
`read_character(path) -> Character`, the option classes (`BuildOptions`, `MotionOptions`,
`SaveOptions`) and the error classes of `exporter.errors` (`WakeupError` and its subclasses,
each with its CLI exit code).
"""

import importlib
import sys
import types

from exporter.errors import (
    InputError,
    NotImplementedYet,
    OperatingRangeError,
    OutputError,
    UsageError,
    ValidationFailed,
    WakeupError,
)

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_LAZY = {
    "build": "exporter.pipeline",
    "BuildOptions": "exporter.pipeline",
    "BuildResult": "exporter.pipeline",
    "MotionOptions": "exporter.motion",
    "SaveOptions": "exporter.output",
    "save": "exporter.api",
    "read_character": "exporter.api",
    "Character": "exporter.character",
}

__all__ = [
    "BuildOptions",
    "BuildResult",
    "Character",
    "InputError",
    "MotionOptions",
    "NotImplementedYet",
    "OperatingRangeError",
    "OutputError",
    "SaveOptions",
    "UsageError",
    "ValidationFailed",
    "WakeupError",
    "__version__",
    "build",
    "read_character",
    "save",
    "validate",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'exporter' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


class _Package(types.ModuleType):
    """`exporter.validate` is the function (`exporter.validate.validate`), although a
    subpackage has the same name: the import system's binding of the subpackage to the
    package attribute is ignored, the subpackage stays in `sys.modules`."""

    @property
    def validate(self):
        return importlib.import_module("exporter.validate").validate

    @validate.setter
    def validate(self, _module) -> None:
        pass


sys.modules[__name__].__class__ = _Package
