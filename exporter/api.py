"""The Python API's two entry points that are not a room's own: `save` (a build to a folder
or one asset file) and `read_character` (a USD or glTF asset back into a `Character`).

`import exporter` offers them beside `exporter.build`, `exporter.BuildOptions` and
`exporter.validate`; the CLI is a thin layer over the same calls.
"""

from __future__ import annotations

from pathlib import Path

from exporter.character import Character
from exporter.errors import InputError, UsageError
from exporter.output import FORMATS, SaveOptions, save_build
from exporter.pipeline import BuildResult
from exporter.progress import Progress

#: Suffixes `read_character` reads.
READABLE = (".usda", ".usdc", ".usd", ".usdz", ".glb")


def save(
    result: BuildResult,
    path: str | Path,
    formats: str | tuple[str, ...] | list[str] | None = None,
    *,
    options: SaveOptions | None = None,
    progress: Progress | None = None,
) -> dict:
    """Write a build: one asset file when `path` ends in .usdz, .usda or .glb, else a whole
    build folder (assets, report.json, preview.png, background.png; validated).

    Parameters
    ----------
    result : BuildResult
        What `exporter.build` returned.
    path : str or Path
        An asset file (its suffix is the format) or a folder (created whole, atomically).
    formats : str or sequence of str, optional
        For a folder: the assets to write, ``"usdz,glb"`` or a list (default all of
        `FORMATS`).
    options : SaveOptions, optional
        The rest of how to write (profiles, up axis, units, debug folder, overwrite); its
        `formats` is replaced when `formats` is given.
    progress : Progress, optional
        Reports the saving stages (default: quiet).

    Returns
    -------
    dict
        The report: ``assets`` written and ``timings_s``, the build's stage timings (kept in
        `result`) followed by the saving's; for a folder also metrics, notes and validation
        (its report.json).

    Examples
    --------
    >>> import exporter
    >>> result = exporter.build("photo.png")  # doctest: +SKIP
    >>> exporter.save(result, "out/hero.glb")["assets"]  # doctest: +SKIP
    ['hero.glb']
    >>> exporter.save(result, "out/hero", "usdz,glb")["assets"]  # doctest: +SKIP
    ['character.usdz', 'character.glb']
    """
    path = Path(path)
    progress = progress or Progress(mode="quiet")
    suffix = path.suffix.lower().lstrip(".")
    if suffix in FORMATS:
        if formats is not None:
            raise UsageError(
                f"{path.name} names its format; pass a folder to write several", option="formats"
            )
        return _save_asset(result, path, options or SaveOptions(), progress)
    if isinstance(formats, str):
        formats = tuple(f.strip() for f in formats.split(",") if f.strip())
    opts = options or SaveOptions()
    if formats is not None:
        from dataclasses import replace

        opts = replace(opts, formats=tuple(formats))
    return save_build(result, path, opts, progress)


def _save_asset(result: BuildResult, path: Path, options: SaveOptions, progress: Progress) -> dict:
    """One asset file of the build's character, written atomically."""
    from exporter.gltf import write_glb
    from exporter.usd import ExportOptions, write_character

    character = result.character
    k = 4 if character.skin.max_influences <= 4 else 8
    with progress.stage("export"):
        if path.suffix.lower() == ".glb":
            write_glb(character, path, overwrite=options.overwrite, max_influences=k)
        else:
            usd = ExportOptions(
                up_axis=options.up_axis,
                meters_per_unit=options.meters_per_unit,
                max_influences=k,
                split_clips=options.split_clips,
                overwrite=options.overwrite,
            )
            write_character(character, path, usd)
    return {"assets": [path.name], "timings_s": {**result.timings, **progress.timings}}


def read_character(path: str | Path) -> Character:
    """The `Character` in a USD (.usda, .usdc, .usd, .usdz) or glTF (.glb) asset.

    Parameters
    ----------
    path : str or Path
        The asset; its suffix says how to read it.

    Returns
    -------
    Character
        Mesh, skin, skeleton, material, clips and (when the asset has one) photo camera.

    Examples
    --------
    >>> import exporter
    >>> ch = exporter.read_character("out/character.usdz")  # doctest: +SKIP
    >>> ch.skeleton.names[0], [c.name for c in ch.clips]  # doctest: +SKIP
    ('pelvis', ['run'])
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in READABLE:
        raise InputError(f"{path.name}: not a character asset (expected {', '.join(READABLE)})")
    if suffix == ".glb":
        from exporter.gltf import read_glb

        return read_glb(path)
    from exporter.usd import read_character as read_usd

    return read_usd(path)
