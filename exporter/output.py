"""Writing a build: the assets, `report.json`, `preview.png`, `background.png`, debug pictures.

The output folder is written as a whole beside its final place and renamed at the end, so a
failed build (a stage error, or the asset failing its own validation) leaves nothing behind.
"""

from __future__ import annotations

import dataclasses
import json
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from exporter.errors import UsageError, ValidationFailed
from exporter.fileio import atomic_path, check_output
from exporter.pipeline import BuildResult
from exporter.png import encode_ahead, encode_png
from exporter.progress import Progress
from exporter.usd.options import check_meters_per_unit, check_up_axis

FORMATS = ("usdz", "usda", "glb")
SCENE = "scene.usdz"
COLUMNS = 5  # of the preview sheet


@dataclass(frozen=True)
class SaveOptions:
    """Where and how to write a build."""

    formats: tuple[str, ...] = FORMATS
    profiles: tuple[str, ...] | None = None  # None: the validator's defaults
    up_axis: str = "Y"
    meters_per_unit: float = 1.0
    split_clips: bool = False
    overwrite: bool = False
    debug_dir: Path | None = None
    validate: bool = True
    ar_scene: bool = False  # also scene.usdz (`exporter.usd.scene`)

    def __post_init__(self) -> None:
        check_up_axis(self.up_axis)
        check_meters_per_unit(self.meters_per_unit)
        bad = [f for f in self.formats if f not in FORMATS]
        if bad or not self.formats:
            raise UsageError(f"takes a list of {', '.join(FORMATS)}, not {bad}", option="formats")


def save_build(
    result: BuildResult, out_dir: Path, options: SaveOptions, progress: Progress
) -> dict:
    """Write the build into `out_dir`; returns the report that went into `report.json`.

    `progress` times the saving stages; the report's timings are the build's (kept in
    `result`) followed by these. Raises `ValidationFailed` (nothing written) when the asset
    fails a requested profile. `exporter.save` is the public entry.
    """
    from exporter.usd.stretch import measure_stretch

    out_dir = Path(out_dir)
    check_output(out_dir, options.overwrite)
    if options.debug_dir is not None:
        check_output(Path(options.debug_dir), True)
    report: dict = {}
    with atomic_path(out_dir, overwrite=options.overwrite) as tmp, ExitStack() as running:
        tmp.mkdir()
        # The pictures and the preview sheet's PNG are made in a worker thread while the
        # assets are written and validated; the "preview" stage then only waits for them.
        pool = running.enter_context(ThreadPoolExecutor(1))
        pictures = pool.submit(_pictures_and_sheet, result, options.debug_dir is None)
        with progress.stage("export"):
            written = _export(result, tmp, options, running)
        validation = None
        if options.validate:
            with progress.stage("validate"):
                validation = _validate(tmp, written, options.profiles)
                if options.ar_scene:  # the scene is for AR viewers: Apple's rules
                    _merge(validation, _validate(tmp, [SCENE], ("arkit",)))
        # the UsdSkel asset as consumers skin it: the .usdz (binary, quicker to open) or .usda
        stretch, notes = None, list(result.notes)
        usd = next((w for w in ("character.usdz", "character.usda") if w in written), None)
        if usd is not None:
            with progress.stage("stretch"):
                stretch = measure_stretch(tmp / usd)
            warning = stretch.warning()
            if warning is not None:
                progress.warn(warning)
                notes.append(warning)
        with progress.stage("preview"):
            pics, sheet = pictures.result()  # rendered once for the sheet and the debug folder
            (tmp / "preview.png").write_bytes(sheet)
            if options.debug_dir is not None:
                write_debug(result, _inside(Path(options.debug_dir), out_dir, tmp), pics)
        report = {
            "assets": written + ([SCENE] if options.ar_scene else []),
            "timings_s": {**result.timings, **progress.timings},  # the build's, then ours
            "metrics": {**result.metrics, "stretch": stretch.to_dict() if stretch else None},
            "notes": notes,
            "validation": validation,
        }
        (tmp / "report.json").write_text(json.dumps(report, indent=2, default=_jsonable) + "\n")
        if validation is not None and not validation["passed"]:
            failing = ", ".join(sorted({i["rule"] for i in validation["failures"]}))
            raise ValidationFailed(
                f"the built asset fails its own validation ({failing}); nothing was written. "
                "Run `wakeup validate` on a --debug-dir build for details."
            )
    return report


def _inside(folder: Path, out_dir: Path, tmp: Path) -> Path:
    """`folder`, or where it will be once `tmp` replaces `out_dir` when it lies inside it (a
    debug folder written into the old output would go with it)."""
    try:
        return tmp / folder.resolve().relative_to(out_dir.resolve())
    except ValueError:  # not inside
        return folder


def _export(result: BuildResult, tmp: Path, options: SaveOptions, running: ExitStack) -> list:
    """Write the assets and the background plate into `tmp`; returns the asset names.

    The .glb goes first so the Khronos validator (entered into `running`) checks it while
    the USD assets are written; the textures and the plate are PNG-encoded ahead, two at a
    time, while the writers pack their meshes and animation.
    """
    from exporter.gltf import write_glb
    from exporter.usd import ExportOptions, write_character
    from exporter.usd.writer import character_stage
    from exporter.validate.rules_gltf import khronos_started

    ch = result.character
    usd_opts = ExportOptions(
        up_axis=options.up_axis,
        meters_per_unit=options.meters_per_unit,
        max_influences=4 if ch.skin.max_influences <= 4 else 8,
        split_clips=options.split_clips,
    )
    with ThreadPoolExecutor(2) as encoder:
        encode_ahead(
            encoder,
            (ch.material.base_color_texture, ch.material.normal_texture, ch.background),
        )
        if "glb" in options.formats:
            write_glb(ch, tmp / "character.glb")
            if options.validate:
                running.enter_context(khronos_started(tmp / "character.glb"))
        stage = None
        for fmt in options.formats:
            if fmt != "glb":  # one stage serves the .usdz and the .usda
                path = tmp / f"character.{fmt}"
                stage = stage or character_stage(ch, path, usd_opts)
                write_character(ch, path, usd_opts, stage=stage)
        if ch.background is not None:
            _write_rgb(tmp / "background.png", ch.background)
        if options.ar_scene:
            from exporter.usd.scene import write_ar_scene

            write_ar_scene(ch, tmp / SCENE)
    return [f"character.{fmt}" for fmt in options.formats]


def _validate(folder: Path, written: list[str], profiles) -> dict:
    """Validate our own just-written assets in this process: USD is loaded already, and
    worker processes (their start-up, their own USD import) guard only against foreign
    files that crash or hang the checks."""
    from exporter.validate import validate

    rep = validate([folder / w for w in written], profiles=profiles, isolate=False)
    data = rep.to_dict()
    failures = []
    for asset in data.get("assets", []):
        for issue in asset.get("issues", []):
            if issue.get("severity") in ("error", "fatal"):
                failures.append({"asset": Path(asset.get("path", "")).name, **issue})
    skipped = [
        {"asset": Path(a.path).name, "rule": rule, "reason": reason}
        for a in rep.assets
        for reason, rules in a.skipped().items()
        for rule in rules
    ]
    return {
        "passed": bool(rep.passed),
        "profiles": data.get("profiles"),
        "failures": failures,
        "skipped": skipped,
        "summary": data.get("summary"),
    }


def skip_notes(validation: dict | None) -> list[str]:
    """One terminal line per reason some checks did not run (e.g. no Node.js for Khronos)."""
    by_reason: dict[str, set[str]] = {}
    for s in (validation or {}).get("skipped", []):
        by_reason.setdefault(s["reason"], set()).add(s["rule"])
    return [f"note: {', '.join(sorted(r))} skipped: {why}" for why, r in by_reason.items()]


def _merge(validation: dict, other: dict) -> None:
    """Fold the validation of another asset into `validation` (passed, failures, summary)."""
    validation["passed"] = validation["passed"] and other["passed"]
    validation["failures"] += other["failures"]
    validation["skipped"] += other["skipped"]
    validation.setdefault("scene", {"profiles": other["profiles"], "summary": other["summary"]})


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON: {type(v).__name__}")


def _rgb_png(rgb: np.ndarray) -> bytes:
    return encode_png(np.asarray(rgb)[..., :3])


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.write_bytes(_rgb_png(rgb))


def _pictures_and_sheet(result: BuildResult, sheet_only: bool) -> tuple[dict, bytes]:
    """The stage pictures (`stage_pictures`) and the PNG bytes of their preview sheet."""
    pics = stage_pictures(result, sheet_only)
    return pics, _rgb_png(preview_sheet(result, pics))


def _fit_height(img: np.ndarray, height: int) -> np.ndarray:
    s = height / img.shape[0]
    return cv2.resize(img, (max(1, round(img.shape[1] * s)), height), interpolation=cv2.INTER_AREA)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return out


#: Long side (px) of the stage pictures drawn on the photo: a larger photo is drawn
#: downscaled to it (the sheet shows them 360 px tall; a 15 MP photo's full-size overlays and
#: photo-view render took longer than the whole 1024 px build).
SCREEN_PX = 1024


def _screen_sized(image: np.ndarray, mask: np.ndarray, keypoints: np.ndarray):
    """(image, mask, keypoints, scale): the photo, its person mask and keypoints scaled
    so the long side is at most `SCREEN_PX` (unchanged, scale 1, when it already is)."""
    h, w = mask.shape
    scale = SCREEN_PX / max(h, w)
    if scale >= 1.0:
        return image, mask, keypoints, 1.0
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    small_mask = cv2.resize(mask.astype(np.uint8) * 255, size, interpolation=cv2.INTER_AREA)
    kp = np.array(keypoints, dtype=np.float64, copy=True)
    kp[:, :2] *= (size[0] / w, size[1] / h)
    return small, small_mask >= 128, kp, size[0] / w


#: The preview sheet's cells in order (then a row of the `side_` clip frames).
SHEET = (
    "photo",
    "mask_skeleton",
    "fit",
    "template_normals_front",
    "warped_normals_front",
    "depth_front",
    "mesh_front",
    "mesh_side",
    "mesh_back",
    "textured_front",
    "textured_side",
    "textured_back",
    "animated",
)


def stage_pictures(result: BuildResult, sheet_only: bool = False) -> dict[str, np.ndarray]:
    """Named RGB pictures of each stage, for the preview sheet and `--debug-dir`.

    `sheet_only`: only those the sheet shows (`SHEET` and the clip's side frames), which
    saves rendering the others (a third of the time) when no debug folder is written.
    """
    from exporter.body.fit_io import draw_fit_overlay
    from exporter.maps import depth_map, normal_image, normal_map
    from exporter.photo import draw_overlay
    from exporter.render import shaded

    ch, subj, rec = result.character, result.subject, result.recon
    image, mask, keypoints, scale = _screen_sized(subj.image, subj.mask, subj.keypoints)
    fit, camera = result.fit, ch.camera
    if scale < 1.0:  # the photo's pictures at screen size: its camera scaled with it
        h, w = mask.shape
        fit = dataclasses.replace(fit, camera=fit.camera.cropped(0, 0, scale, w, h))
        camera = None if camera is None else camera.cropped(0, 0, scale, w, h)
    every = not sheet_only
    pics: dict[str, np.ndarray] = {"photo": image}
    pics["mask_skeleton"] = draw_overlay(image, mask, keypoints)
    pics["fit"] = draw_fit_overlay(image, fit, keypoints)
    pics["template_normals_front"] = normal_image(normal_map(rec.front))
    if every:
        pics["template_normals_back"] = normal_image(normal_map(rec.back))
    pics["warped_normals_front"] = normal_image(rec.warps[0].normals)
    if every:
        pics["warped_normals_back"] = normal_image(rec.warps[1].normals)
        pics["warp_grid"] = _warp_grid(rec)
    if every and rec.face is not None:
        from exporter.surface.working import to_working
        from exporter.warp.fiducials import face_picture

        pics["face_alignment"] = face_picture(to_working(subj.image, rec.frame), rec.face)
    if every:
        from exporter.occlusion.pictures import layout_images

        pics.update(layout_images(rec.layout))
    pics["depth_front"] = _depth_image(rec.surface.front_depth)
    if every:
        pics["depth_template"] = _depth_image(depth_map(rec.front))
    m = ch.mesh
    tex = ch.material.base_color_texture
    for view in ("front", "side", "back"):  # the character's mesh is closed: cull back faces
        pics[f"mesh_{view}"] = shaded(m.points, m.faces, view=view, size=512, closed=True)
        if tex is not None and m.uvs is not None:
            pics[f"textured_{view}"] = shaded(
                m.points, m.faces, view=view, size=512, uvs=m.uvs, texture=tex, closed=True
            )
    if every and camera is not None and tex is not None and m.uvs is not None:
        pics["textured_photo_view"] = shaded(
            m.points, m.faces, camera=camera, uvs=m.uvs, texture=tex, closed=True
        )
    if every and tex is not None:
        pics["atlas"] = np.asarray(tex)[..., :3]
    if ch.clips:
        pics["animated"] = _posed_frame(ch, ch.clips[0].frame_count // 3, 30.0)
        pics.update(_side_frames(ch))
    return pics


def preview_sheet(result: BuildResult, pics: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """The contact sheet: photo, mask + skeleton, maps, normals, depth, mesh views, a clip
    frame, then a row of the first clip seen from the side."""
    pics = stage_pictures(result, sheet_only=True) if pics is None else pics
    from exporter.render import grid

    def cell(k: str) -> np.ndarray:
        return _label(_fit_height(pics[k], 360), k.replace("_", " "))

    cells: list[np.ndarray | None] = [cell(k) for k in SHEET if k in pics]
    side = [cell(k) for k in pics if k.startswith("side_")]
    if side:  # a row of their own
        cells += [None] * (-len(cells) % COLUMNS) + side
    return grid(cells, columns=COLUMNS)


def write_debug(
    result: BuildResult, folder: Path, pics: dict[str, np.ndarray] | None = None
) -> None:
    """Every stage picture as its own PNG in `folder` (created or refreshed)."""
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{folder} is a file, not a folder", option="debug_dir")
    folder.mkdir(parents=True, exist_ok=True)
    pics = stage_pictures(result) if pics is None else pics
    for i, (name, img) in enumerate(pics.items()):
        _write_rgb(folder / f"{i:02d}_{name}.png", img)


def _depth_image(depth: np.ndarray) -> np.ndarray:
    d = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(d)
    out = np.zeros((*d.shape, 3), np.uint8)
    if ok.any():
        lo, hi = np.percentile(d[ok], [1, 99])
        v = np.clip((hi - np.where(ok, d, hi)) / max(hi - lo, 1e-9), 0, 1)
        gray = (40 + 215 * v).astype(np.uint8)
        cm = cv2.applyColorMap(gray, cv2.COLORMAP_VIRIDIS)[..., ::-1]
        out[ok] = cm[ok]
    return out


def _warp_grid(rec) -> np.ndarray:
    """The inverse warp f drawn as a grid: person-mask lines mapped into the template view."""
    warp = rec.warps[0]
    h, w = warp.mask.shape
    img = np.full((h, w, 3), 255, np.uint8)
    img[rec.front.mask] = (200, 220, 255)
    img[warp.mask & ~rec.front.mask] = (255, 220, 200)
    step = max(8, h // 40)
    for axis in (0, 1):
        for k in range(step // 2, (h if axis == 0 else w), step):
            line = warp.mask[k, :] if axis == 0 else warp.mask[:, k]
            idx = np.flatnonzero(line)
            # one polyline per run of mask pixels, so gaps (between arm and body) stay open
            for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                if len(run) < 2:
                    continue
                pts = warp.f[k, run] if axis == 0 else warp.f[run, k]
                cv2.polylines(
                    img, [np.round(pts).astype(np.int32)[:, None]], False, (30, 30, 160), 1
                )
    return img


def _posed_frame(character, frame: int, view: str | float) -> np.ndarray:
    """The textured character at `frame` of its first clip, seen from `view`."""
    from exporter.body.skinning import forward_kinematics, skin_points
    from exporter.motion.bake import clip_locals
    from exporter.render import shaded

    world = forward_kinematics(character.skeleton.parents, clip_locals(character.clips[0])[frame])
    pts = skin_points(character.mesh.points, character.skin, character.skeleton.bind_world, world)
    m = character.mesh
    tex = character.material.base_color_texture
    return shaded(pts, m.faces, view=view, size=512, uvs=m.uvs, texture=tex, closed=True)


def _side_frames(character) -> dict[str, np.ndarray]:
    """Three frames spread over the first clip from the character's side (90 degrees), where
    an arm or a leg torn from the body shows: named "side <clip> frame <f>"."""
    clip = character.clips[0]
    frames = sorted({clip.frame_count * k // 6 for k in (1, 3, 5)})
    return {f"side_{clip.name}_frame_{f}": _posed_frame(character, f, 90.0) for f in frames}
