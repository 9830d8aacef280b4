"""The public functions' docstrings carry numpydoc Examples sections, and the examples that
run without a photo (the option checks, small geometry) run as written."""

from __future__ import annotations

import doctest
import importlib

import pytest

import exporter

#: What `import exporter` offers, plus the rooms' option checks it relies on.
PUBLIC = (
    exporter.build,
    exporter.BuildOptions,
    exporter.save,
    exporter.validate,
    exporter.read_character,
)
#: Modules whose Examples run here (the others need a photo or a build: +SKIP).
RUNNABLE = (
    "exporter.errors",
    "exporter.character",
    "exporter.geometry",
    "exporter.maps.silhouette",
    "exporter.maps.views",
    "exporter.motion.clips",
    "exporter.cli.common",
    "exporter.pipeline",
    "exporter.surface.build",
    "exporter.texture.texture",
    "exporter.motion.procedural",
)


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: o.__name__)
def test_public_api_has_numpydoc_examples(obj):
    doc = obj.__doc__ or ""
    assert "Examples\n    --------" in doc, obj
    if obj is not exporter.BuildOptions:  # a class documents its fields instead
        assert "Parameters\n    ----------" in doc and "Returns\n    -------" in doc, obj


@pytest.mark.parametrize("name", RUNNABLE)
def test_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
