"""Imported once by the forkserver: load USD plugins and every rule before workers fork.

Each worker then starts with Usd, UsdSkel, UsdValidation's validators and the rule registry
already in memory, so checking the first asset costs no plugin loading.
"""

from __future__ import annotations


def warm() -> None:
    import numpy  # noqa: F401
    from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdSkel, UsdValidation  # noqa: F401

    from exporter.validate.catalogue import all_rules

    UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    stage = Usd.Stage.CreateInMemory()
    UsdSkel.Root.Define(stage, "/R")
    UsdGeom.Mesh.Define(stage, "/R/M")
    all_rules()


warm()
