"""Where the data files beside the code live: `schemas/` and `samples/`.

A checkout keeps them at the repository root; the wheel carries them inside the package
(`exporter/schemas`, `exporter/samples`, see pyproject.toml), since an installed package
has no repository root.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """`name` inside the installed package if it is there, else at the checkout's root."""
    inside = _PACKAGE / name
    return inside if inside.is_dir() else _PACKAGE.parent / name


SCHEMAS = data_dir("schemas")
SAMPLES = data_dir("samples")
