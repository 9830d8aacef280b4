"""`texture_mesh`: the reconstructed surface -> split mesh with atlas UVs, colour and normal maps.

Steps (paper Sec. 4.3 "Texturing", plus what game engines need): front and back colour images
on the photo's grid (`synth.py`: projection, grazing-band fill, mirrored or synthesised back,
hair for the back of the head, Poisson seam blending); projection charts packed by xatlas
(`charts.py`); one power-of-two atlas baked with edge dilation, and a tangent-space normal map
from the integrated depth (`bake.py`); metrics (`metrics.py`).

Assumes the surface room's back depth map lies on the front pixel grid (back view rendered
through the same camera, `mirrored=False`, as the pipeline builds it); colours never use the
back pixel coordinates (every vertex is projected through the photo camera instead).
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import ndimage as ndi

from exporter.character import Material, Mesh, PhotoCamera, Skin
from exporter.errors import InputError, UsageError
from exporter.texture.background import background_plate, plate_metrics
from exporter.texture.bake import (
    bake_colour,
    bake_normals,
    colour_texels,
    depth_normals,
    layout_coverage,
    texel_coverage,
)
from exporter.texture.charts import PackedCharts, face_parts, pack_charts
from exporter.texture.metrics import (
    UnlitView,
    atlas_colours,
    psnr,
    rendered,
    seam_difference,
    texel_density,
    unlit_view,
    uv_areas,
)
from exporter.texture.source import colour_source, texels_per_grid_px
from exporter.texture.synth import BACK_MODES, SideImages, grid_frame, side_images
from exporter.texture.texels import UVTexels
from exporter.threads import started

#: Atlas side of a build, and the powers of two allowed.
DEFAULT_TEXTURE_SIZE = 2048
MAX_TEXTURE_SIZE = 8192
MIN_TEXTURE_SIZE = 64
#: Largest atlas side baked (and checked) texel by texel; larger atlases are upsampled.
BAKE_MAX = 4096


@dataclass(frozen=True)
class Textured:
    """The textured character surface: split mesh, carried skin, material and plate."""

    mesh: Mesh  # vertices split at chart seams, per-vertex UVs (v up), part labels
    skin: Skin  # the surface's skin carried to the split vertices
    material: Material  # base colour atlas (sRGB) + tangent-space normal map (OpenGL +Y)
    background: np.ndarray  # (H, W, 3) uint8 photo with the person removed
    metrics: dict  # numbers: utilisation, texel density, seam difference, PSNR, timings
    charts: PackedCharts  # the UV layout (split-vertex maps, sides)
    sides: SideImages  # the front / back grid images (debug pictures)


def check_texture_size(size: int) -> int:
    """`size` as an int when it is a power of two in [64, 8192]; UsageError naming
    ``texture_size`` otherwise.

    Examples
    --------
    >>> check_texture_size(1024)
    1024
    """
    try:
        s = int(size)
    except (TypeError, ValueError):
        raise UsageError(
            f"{size!r} is not a number; use e.g. 2048", option="texture_size"
        ) from None
    if s != size or s < MIN_TEXTURE_SIZE or s > MAX_TEXTURE_SIZE or s & (s - 1):
        raise UsageError(
            f"must be a power of two from {MIN_TEXTURE_SIZE} to {MAX_TEXTURE_SIZE} "
            f"(e.g. 1024, 2048, 4096), got {size}",
            option="texture_size",
        )
    return s


def check_back_mode(back: str) -> str:
    """`back` when it is one of `BACK_MODES`; UsageError naming ``back`` otherwise."""
    if back not in BACK_MODES:
        raise UsageError(f"{back!r} is unknown; use one of {', '.join(BACK_MODES)}", option="back")
    return back


def _check_photo(image: np.ndarray, mask: np.ndarray, camera: PhotoCamera) -> None:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError(
            f"the photo must be an RGB 8-bit image (H, W, 3) uint8, got {image.dtype} "
            f"{image.shape}; re-save it as an 8-bit RGB PNG or JPEG"
        )
    if np.asarray(mask).shape != image.shape[:2]:
        raise InputError(
            f"the person mask {np.asarray(mask).shape} does not match the photo "
            f"{image.shape[:2]}; give a mask of the photo's size"
        )
    if (camera.height, camera.width) != image.shape[:2]:
        raise InputError("the photo camera's image size does not match the photo")
    if not np.asarray(mask).any():
        raise InputError("the person mask is empty; nothing to texture")


def texture_mesh(
    surface,
    image: np.ndarray,
    mask: np.ndarray,
    camera: PhotoCamera,
    work_camera: PhotoCamera,
    size: int = DEFAULT_TEXTURE_SIZE,
    back: str = "mirror",
    padding: int = 4,
    plate: Future | None = None,
    full: tuple[np.ndarray, float] | None = None,
) -> Textured:
    """Texture the surface room's `SkinnedMesh` from the photo (see the module docstring).

    `camera` is the camera of `image` (the photo, or the build's copy of it), `work_camera`
    the working frame's camera the surface's depth maps live in. `size`: atlas side (power
    of two, <= 8192). `back`: "mirror" (front colours seen through the body; hair on the back
    of the head) or "inpaint" (each part's back synthesised from its own front outline
    band). `plate`: the background plate of `image` and `mask` from `plate_started` (started
    here when not given). `full`: (the photo at full resolution, `image` pixels per full
    pixel) when `image` is a downscaled copy; the bake then reads the photo's colours from it
    (`source.colour_source`).

    Examples
    --------
    >>> textured = texture_mesh(mesh, photo, mask, camera, frame.camera)  # doctest: +SKIP
    >>> textured.metrics["psnr_db"] >= 28  # doctest: +SKIP
    True
    """
    size = check_texture_size(size)
    back = check_back_mode(back)
    _check_photo(image, mask, camera)
    t0 = time.perf_counter()
    photo, pmask = np.asarray(image), np.asarray(mask, bool)
    # Independent jobs run beside the main chain (numpy and OpenCV release the GIL): the
    # background plate in a thread of its own (a build starts it before the fit); the side
    # images (mostly inpainting, which needs no UV layout) beside the packing (which needs only
    # the grid's camera), the normal map and the colour bake's texel lookup; the colour atlas
    # reads the side images last (tools/BENCHMARKS.md).
    plate_job = plate or plate_started(photo, pmask)
    with ThreadPoolExecutor(2) as pool:
        points = np.asarray(surface.points, np.float64)
        faces = np.asarray(surface.faces, np.int64)
        normals = np.asarray(surface.normals, np.float64)
        parts = face_parts(surface.part_labels, faces)
        sides_job = pool.submit(
            side_images, points, faces, normals, parts, photo, mask, camera, work_camera, back
        )
        t1 = time.perf_counter()
        frame = grid_frame(camera, work_camera)
        packed = pack_charts(
            frame.camera.project(points),
            faces,
            surface.face_side,
            surface.part_labels,
            frame.camera.width,
            size,
            padding,
            points=points,
        )
        t2 = time.perf_counter()
        # The packing's texel enumeration serves the colour lookup only: dropped from the
        # layout kept (and from the lookup once read; ~50 MB at a 2048 atlas).
        texels, packed = packed.texels, replace(packed, texels=None)
        sp, sn = points[packed.vmap], normals[packed.vmap]
        normal_job = pool.submit(_timed, _normal_map, surface, packed, sp, sn, work_camera, size)
        lookup = _colour_lookup(packed, texels, frame, photo, size, full)
        del texels
        t3 = time.perf_counter()
        mesh = Mesh(
            points=sp.astype(np.float32),
            faces=packed.faces.astype(np.int32),
            normals=sn.astype(np.float32),
            uvs=packed.uvs.astype(np.float32),
            part_labels=np.asarray(surface.part_labels, np.int16)[packed.vmap],
        )
        skin = Skin(
            indices=np.asarray(surface.skin.indices)[packed.vmap],
            weights=np.asarray(surface.skin.weights)[packed.vmap],
        )
        # The PSNR's view of the mesh needs no atlas: found while the side images are made.
        view = unlit_view(mesh.points, mesh.faces, mesh.uvs, camera)
        sides = sides_job.result()
        t4 = time.perf_counter()
        colour = _colour_atlas(lookup, sides, size)
        timings: dict[str, float] = {
            **sides.timings,
            "packing_s": t2 - t1,
            "bake_colour_s": (t3 - t2) + (time.perf_counter() - t4),  # not the wait
        }
        metrics = _metrics(mesh, packed, sides, colour, image, mask, view, size)
        normal_tex, timings["bake_normals_s"] = normal_job.result()
        plate, timings["background_s"] = plate_job.result()
    material = Material(
        name="Skin",
        base_color=(1.0, 1.0, 1.0),
        base_color_texture=colour,
        normal_texture=normal_tex,
    )
    metrics.update({f"background_{k}": v for k, v in plate_metrics(plate, pmask).items()})
    metrics.update({k: round(v, 4) for k, v in timings.items()})
    metrics["total_s"] = round(time.perf_counter() - t0, 4)
    return Textured(mesh, skin, material, plate, metrics, packed, sides)


def _timed(fn, *args):
    """(fn(*args), seconds it took): the time of a job run in a worker thread."""
    t = time.perf_counter()
    return fn(*args), time.perf_counter() - t


def plate_started(image: np.ndarray, mask: np.ndarray) -> Future:
    """The background plate of the photo `image` and its person `mask`, started in a thread
    of its own: a future of (plate, seconds) for `texture_mesh`.

    The plate needs nothing but the photo, so a build starts it right after reading the photo
    and it runs beside the fit and the reconstruction, which keep one core busy.
    """
    return started(_timed, background_plate, np.asarray(image), np.asarray(mask, bool))


def _colour_lookup(
    packed: PackedCharts,
    texels: UVTexels | None,
    frame,
    photo: np.ndarray,
    size: int,
    full: tuple[np.ndarray, float] | None,
):
    """What the colour bake reads besides the side images, found from the layout and the
    grid alone (so it runs while the side images are made): (`ColourTexels` at the baked
    size, the photo the bake reads, its grid transform); `texels`: the packing's texel
    enumeration; `full` as in `texture_mesh`."""
    bake = min(size, BAKE_MAX)
    source, to_grid = photo, (frame.x0, frame.y0, frame.scale)
    if full is not None:
        source, to_grid = colour_source(*full, frame, texels_per_grid_px(packed, bake))
    lookup = colour_texels(
        _layout_coverage(packed, texels, bake),
        packed.faces,
        packed.grid_xy,
        packed.face_side,
        (frame.height, frame.width),
    )
    return lookup, source, to_grid


def _colour_atlas(lookup, sides: SideImages, size: int):
    """The (size, size, 3) base colour atlas from `_colour_lookup`'s `lookup`.

    Above BAKE_MAX the atlas is baked at BAKE_MAX and upsampled: its sources (the grid,
    <= 1024 px, and the photo) hold no finer detail, and a full raster would need ~1.5 GB.
    """
    texels, source, to_grid = lookup
    colour = bake_colour(
        texels,
        sides.front,
        sides.back,
        photo=source,
        kept=sides.photo_kept(),
        grid_to_photo=to_grid,
        hidden=None if sides.owner is None else (sides.owner, sides.face_owner, sides.hidden),
    )
    if texels.size < size:
        colour = cv2.resize(colour, (size, size), interpolation=cv2.INTER_CUBIC)
    return colour


def _normal_map(surface, packed: PackedCharts, sp, sn, work_camera: PhotoCamera, size: int):
    """The tangent-space normal map of the integrated depth maps on the split mesh.

    The depth holds working-resolution detail (~512 px tall person): above 1024 px the map
    is half the colour atlas's size (same UVs), which loses nothing.
    """
    side_n = (
        depth_normals(np.asarray(surface.front_depth), work_camera, outward_away=False),
        depth_normals(np.asarray(surface.back_depth), work_camera, outward_away=True),
    )
    nsize = size if size <= 1024 else min(size // 2, BAKE_MAX)
    return bake_normals(
        _layout_coverage(packed, None, nsize),
        packed.faces,
        sp,
        sn,
        packed.uvs,
        work_camera.project(sp),
        packed.face_side,
        side_n,
    )


def _layout_coverage(packed: PackedCharts, texels: UVTexels | None, size: int):
    """The UV layout's texel coverage at `size`, from the packing's texel enumeration
    `texels` when it has that size (it does at the colour atlas's size up to `CHECK_MAX`)."""
    if texels is not None and texels.size == size:
        return texel_coverage(texels)
    return layout_coverage(packed.uvs, packed.faces, size)


def _metrics(mesh, packed, sides, colour, image, mask, view: UnlitView, size) -> dict:
    check = packed.check_size  # coverage and overlaps were counted while packing
    covered, overlap = packed.covered_texels, packed.overlap_texels
    uv_area = uv_areas(mesh.uvs, mesh.faces, size)
    front = packed.face_side == 0
    d_front = texel_density(mesh.points, mesh.uvs, mesh.faces, size, front)
    d_back = texel_density(mesh.points, mesh.uvs, mesh.faces, size, ~front)

    # Seam: front vs back colour over the band 1-4 grid pixels inside the silhouette (the
    # two surfaces either side of where they meet), with and without the Poisson blend.
    depth = ndi.distance_transform_edt(sides.covered)
    band = sides.covered & (depth >= 1) & (depth <= 4)
    front_band = sides.front[band].astype(np.float64)
    unblended = float(np.abs(front_band - sides.back_raw[band]).mean()) if band.any() else 0.0
    blended = float(np.abs(front_band - sides.back[band]).mean()) if band.any() else 0.0
    # ... and through the baked atlas: what the front and back copies of rim vertices show.
    in_atlas = seam_difference(atlas_colours(colour, mesh.uvs), packed.vmap, packed.vertex_side)
    render, seen, box = rendered(view, colour), view.seen, view.box
    where = seen & np.asarray(mask, bool)[box]  # PSNR over the same pixels, in the same order
    return {
        "texture_size": size,
        "utilisation": round(covered / check**2, 4),
        "uv_overlap_texels": overlap,
        "uv_min_area_texels": float(f"{float(uv_area.min()):.4g}"),
        "texel_density_front": round(d_front, 2),
        "texel_density_back": round(d_back, 2),
        "texel_density_ratio": round(max(d_front, d_back) / max(min(d_front, d_back), 1e-9), 4),
        "seam_difference": round(blended, 3),
        "seam_difference_unblended": round(unblended, 3),
        "seam_difference_atlas": round(in_atlas, 3),
        "psnr_db": round(psnr(render, np.asarray(image)[box], where), 3),
        "front_filled_fraction": round(
            float((sides.front_filled & sides.covered).sum() / max(sides.covered.sum(), 1)), 4
        ),
        "charts": len(np.unique(packed.face_chart)),
        "vertices": len(mesh.points),
    }
