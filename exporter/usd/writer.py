"""Write a `Character` to `.usda`, `.usdc` or `.usdz`, atomically.

Every output (the layer, its textures, the per-clip layers of `split_clips`) is first
written to a temporary sibling and renamed into place only when all of them succeeded, so a
failure leaves nothing half-written. The `.usdz` is made by USD's own packager
(`UsdUtils.CreateNewARKitUsdzPackage`: stored entries, 64-byte aligned, root layer first).
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom, UsdUtils

from exporter.character import Character
from exporter.errors import OutputError, UsageError
from exporter.fileio import atomic_path, check_output
from exporter.usd.layers import payload_names, split_layers
from exporter.usd.material import TEXTURE_DIR, TextureFile, texture_files
from exporter.usd.options import ExportOptions
from exporter.usd.stage import (
    ANIMATIONS,
    CLIP_VARIANT_SET,
    ROOT,
    asset_version,
    build_stage,
    clip_prim_names,
)

FORMATS = (".usda", ".usdc", ".usdz")


def write_character(
    character: Character,
    path: str | Path,
    options: ExportOptions | None = None,
    stage: Usd.Stage | None = None,
) -> Path:
    """Write `character` to `path` (format from the extension) and return `path`.

    A `.usda` is the asset's interface layer with its data in two binary payload layers
    beside it (`exporter.usd.layers`); `.usdc` and `.usdz` are one self-contained file.
    With `options.split_clips`, also writes `<stem>_<clip>.usda` beside it for every clip.
    `stage`: the character's stage from an earlier call's `character_stage` with the same
    options and file stem (the .usdz and .usda of one build share it); its asset identifier
    is set to this file. Raises `UsageError` for an unknown extension, `OutputError` when an
    output exists (without `overwrite`) or cannot be written.

    Examples
    --------
    >>> from exporter.pipeline import template_character
    >>> from exporter.usd import ExportOptions
    >>> options = ExportOptions(up_axis="Z", meters_per_unit=0.01)  # Unreal
    >>> write_character(template_character(("walk",)), "out/walk.usdz", options)  # doctest: +SKIP
    PosixPath('out/walk.usdz')
    """
    options = options or ExportOptions()
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise UsageError(f"cannot write {path.name}: the extension must be one of {FORMATS}")
    textures = texture_files(character.material, path.stem)
    split = split_clip_paths(character, path) if options.split_clips else {}
    loose = [path.parent / t.relpath for t in textures] if ext != ".usdz" else []
    payloads = [path.with_name(n) for n in payload_names(path.stem).values()]
    payloads = payloads if ext == ".usda" else []
    for out in [path, *loose, *payloads, *split.values()]:
        check_output(out, options.overwrite)

    if stage is None:
        stage = build_stage(character, options, path.name, textures)
    else:
        Usd.ModelAPI(stage.GetDefaultPrim()).SetAssetIdentifier(Sdf.AssetPath(path.name))
    tex_dir = path.parent / TEXTURE_DIR
    made_tex_dir = bool(loose) and not tex_dir.exists()
    try:
        with contextlib.ExitStack() as stack:
            for tex in textures if loose else []:
                tmp = stack.enter_context(atomic_path(path.parent / tex.relpath, options.overwrite))
                tmp.write_bytes(tex.png)
            for clip_name, clip_path in split.items():
                tmp = stack.enter_context(atomic_path(clip_path, options.overwrite))
                _write_clip_layer(character, options, path.name, clip_name, clip_path.name, tmp)
            root_layer = stage.GetRootLayer()
            if ext == ".usda":
                root_layer, layers = split_layers(root_layer, path.stem)
                for name, layer in layers.items():
                    tmp = stack.enter_context(atomic_path(path.with_name(name), options.overwrite))
                    _export(layer, tmp)
            tmp = stack.enter_context(atomic_path(path, options.overwrite))
            if ext == ".usdz":
                write_usdz(stage, textures, tmp)
            else:
                _export(root_layer, tmp)
    except BaseException:
        if made_tex_dir:
            with contextlib.suppress(OSError):
                tex_dir.rmdir()
        raise
    _reload_open_layers([path, *payloads, *split.values()])
    return path


def _export(layer: Sdf.Layer, target: Path) -> None:
    if not layer.Export(str(target)):
        raise OutputError(f"USD could not write {target}")


def character_stage(
    character: Character, path: str | Path, options: ExportOptions | None = None
) -> Usd.Stage:
    """The in-memory stage `write_character` would write to `path`, to share between the
    formats of one asset."""
    path = Path(path)
    textures = texture_files(character.material, path.stem)
    return build_stage(character, options or ExportOptions(), path.name, textures)


def _reload_open_layers(paths: list[Path]) -> None:
    """Layers of these files that this process still holds open (a stage opened before an
    overwrite) are reloaded, so the next `Usd.Stage.Open` sees the new file, not the old."""
    for p in paths:
        layer = Sdf.Layer.Find(str(p.resolve()))
        if layer is not None:
            layer.Reload(force=True)


def split_clip_paths(character: Character, path: Path) -> dict[str, Path]:
    """Variant name -> path of the per-clip layer `<stem>_<clip>.usda` beside `path`."""
    return {n: path.with_name(f"{path.stem}_{n}.usda") for n in clip_prim_names(character)}


def write_usdz(stage: Usd.Stage, textures: list[TextureFile], target: Path) -> None:
    """Package the stage and its textures with USD's packager into `target`."""
    work = target.parent / "usdz"
    (work / TEXTURE_DIR).mkdir(parents=True)
    root = work / f"{target.stem}.usdc"
    for tex in textures:
        (work / tex.relpath).write_bytes(tex.png)
    if not stage.GetRootLayer().Export(str(root)):
        raise OutputError(f"USD could not write {root}")
    # the packager stamps each entry with its file's modification time: pin it, so the
    # same character gives a byte-identical package (DOS time is local time, hence mktime)
    fixed = time.mktime((1980, 1, 2, 0, 0, 0, 0, 0, -1))
    for f in work.rglob("*"):
        os.utime(f, (fixed, fixed))
    if not UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(root)), str(target)):
        raise OutputError(f"USD could not package {target.name}")


def _write_clip_layer(
    character: Character,
    options: ExportOptions,
    main_name: str,
    variant: str,
    own_name: str,
    target: Path,
) -> None:
    """A small layer referencing the character with just the clip `variant` bound and the
    other clips deactivated.

    Authored with Sdf (no composition), because the referenced file is renamed into place
    only after every output was written.
    """
    clip = character.clips[clip_prim_names(character).index(variant)]
    # the layer runs at the clip's own rate; USD rescales the referenced layer's time codes
    # (its rate is the first clip's), so this clip's frames land on integer time codes
    tcps = float(clip.fps)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.pseudoRoot.SetInfo(
        UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z if options.up_axis == "Z" else UsdGeom.Tokens.y
    )
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, options.meters_per_unit)
    layer.timeCodesPerSecond = tcps
    layer.framesPerSecond = tcps
    layer.startTimeCode = 0.0
    layer.endTimeCode = float(clip.frame_count - 1)
    layer.defaultPrim = ROOT.name
    spec = Sdf.PrimSpec(layer, ROOT.name, Sdf.SpecifierDef)
    spec.referenceList.Prepend(Sdf.Reference(f"./{main_name}"))
    spec.variantSelections[CLIP_VARIANT_SET] = variant
    # deactivate the other clips, so the layer holds exactly one animation (ARKit plays only
    # the bound one, Blender and Unreal import only the bound one)
    others = [n for n in clip_prim_names(character) if n != variant]
    if others:
        anims = Sdf.PrimSpec(spec, ANIMATIONS.name, Sdf.SpecifierOver)
        for name in others:
            Sdf.PrimSpec(anims, name, Sdf.SpecifierOver).active = False
        # selecting another clip here binds a deactivated animation: its variant's extent
        # samples (for a clip that no longer plays) are blocked, so the root's extent is
        # computed for what is bound (validators check every variant selection)
        spec.variantSetNameList.prependedItems = [CLIP_VARIANT_SET]
        vset = Sdf.VariantSetSpec(spec, CLIP_VARIANT_SET)
        for name in others:
            extent = Sdf.AttributeSpec(
                Sdf.VariantSpec(vset, name).primSpec, "extent", Sdf.ValueTypeNames.Float3Array
            )
            extent.default = Sdf.ValueBlock()
    spec.assetInfo = {
        "name": f"{character.name}_{variant}",
        "identifier": Sdf.AssetPath(own_name),
        "version": asset_version(character),
    }
    if not layer.Export(str(target)):
        raise OutputError(f"USD could not write {target}")
