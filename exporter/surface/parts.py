"""Part-by-part reconstruction (Photo Wake-Up §4.2, "Mesh construction").

Every part of a `PartLayout` (the completed body region B, and each arm that crosses it) is
reconstructed on its own exactly as a whole body is (§4.1): the template is rendered with
only that part's faces (front and back, so the torso hidden behind a forearm is there to
warp), warped onto the part's mask, integrated and meshed by `exporter.surface`. The closed
part meshes are then assembled into one `SkinnedMesh`.

Depth order: an arm in front of the body must stay in front where it overlaps it. The arm's
rim depth comes from the template's own arm (rendered alone), which sits in front of the
template torso when the fit's arm does; any remaining overlap where the arm's back passes
behind the body's front is pushed towards the camera by a smooth per-pixel offset (along the
camera rays, so the silhouette is unchanged). A piece wholly behind the meshes it touches
in the image (an arm the fit put behind the back, its hand showing beside the waist) is
moved forward along the rays until it abuts them (`joined`). Each part's jagged rim is
Laplacian (Taubin) smoothed by `build_surface` before the parts are joined, as the paper
does after assembly.

Where a part ends inside the silhouette (beside another part, along a cut between legs
pressed together) its side is rounded off towards the border (`rounded_at`) instead of
closing in a folded knife edge, and an arm's contour lies at its centre line's depth
(`centre_depth`), so a thin arm is a tube, not a blade. The front of the part holding the
head is integrated with the face-depth prior (`exporter.surface.face_prior`), so a face the
warped normals would flatten keeps the template face's relief.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import ndimage as ndi
from scipy.spatial import cKDTree

from exporter.body.parts import PART_INDEX
from exporter.character import DEFAULT_INFLUENCES, PhotoCamera, Skin
from exporter.maps.views import View, depth_at, locate
from exporter.occlusion.layout import ARM_PARTS, Part, PartLayout, render_part
from exporter.progress import Progress
from exporter.surface.adapters import side_input
from exporter.surface.build import DEFAULT_TRIANGLES, MIN_TRIANGLES, SkinnedMesh, build_surface
from exporter.surface.face_prior import face_weights, warped_weight
from exporter.surface.part_skin import part_skinned
from exporter.surface.relax import blend_skin
from exporter.threads import thread_map
from exporter.warp import PartWarp, warp_part

#: Clearance (m) kept between an arm's back surface and the body's front surface.
DEPTH_MARGIN = 0.005
#: Rounds of smoothing of the rim's depth along the rim (`build_surface`), with the rim
#: pixels anchored on the contour: what removes the streaks and folds along the sides
#: (more rounds smooth more but move the drawings' skins into tearing; tools/BENCHMARKS.md).
RIM_DEPTH_ITERATIONS = 7
#: Pixels beside the rim whose inward-tilted normals are blended towards the contour's
#: (`build_surface`'s `contour_band`): front and back no longer fold onto each other along
#: the silhouette (4 px tears a drawing's skin; tools/BENCHMARKS.md).
CONTOUR_BAND = 3.0


@dataclass(frozen=True)
class PartWarps:
    """One part's template views (front, back) and the warps of the part's mask onto them."""

    part: Part
    views: tuple[View, View]
    warps: tuple[PartWarp, PartWarp]


def warp_layout_part(
    part: Part,
    points: np.ndarray,
    faces: np.ndarray,
    vertex_labels: np.ndarray,
    camera: PhotoCamera,
    views: tuple[View, View] | None = None,
    align=None,
) -> PartWarps:
    """One part's own template views and warps (front, then back reusing its matching).

    `views` override the part renders (a one-part layout passes the whole-body views it
    already has). `align(front_warp, front_view)` may return an offset for the front warp's
    f (the head pose correction) or None.
    """
    if views is None:
        views = tuple(
            render_part(points, faces, vertex_labels, part.labels, camera, side)
            for side in ("front", "back")
        )
    front, back = views
    wf = warp_part(front, part.mask)
    wb = warp_part(back, part.mask, reuse=wf)
    offset = None if align is None else align(wf, front)
    if offset is not None:
        wf = warp_part(front, part.mask, reuse=wf, offset=offset)
    return PartWarps(part, (front, back), (wf, wb))


#: Radius (fraction of the person's height) over which a part's side along another part is
#: rounded off (`rounded_at`), and its side along a contact cut (tighter: legs pressed
#: together rounded wider tear apart in motion); tools/BENCHMARKS.md.
BORDER_ROUND = 0.02
CUT_ROUND = 0.01


def rounded_at(warped: PartWarps, beside: np.ndarray, radius: float) -> PartWarps:
    """`warped` with the normals of its part within `radius` px of the `beside` pixels (the
    silhouette's pixels of the other parts, or a contact cut) turned towards them as a round
    tube's turn towards its silhouette.

    Where a part ends inside the silhouette the warp gives its pixels the template's normals
    there, which face the camera: the open end of an arm at the shoulder, the body beside
    it, the inner thigh beside the cut between legs pressed together. Front and back met
    there in a knife edge, folded flat. At distance d from the border the normal is blended
    with the normal of a circle of radius `radius` (in-plane part (radius - d) / radius,
    pointing at the border), by that same weight, so the warped normals take over smoothly
    inside.
    """
    if not beside.any():
        return warped
    mask = warped.part.mask
    away = ndi.distance_transform_edt(~beside)
    near = mask & (away - 0.5 < radius)
    if not near.any():
        return warped
    # direction to the border: down the gradient of the (slightly blurred) distance to it
    gy, gx = np.gradient(cv2.GaussianBlur(away, (0, 0), 1.5))
    length = np.maximum(np.hypot(gx, gy), 1e-9)
    s = np.clip(1.0 - (away - 0.5) / radius, 0.0, 1.0)[near]
    inplane = np.stack([-gx[near] / length[near], gy[near] / length[near]], 1)  # OpenGL y up
    out = []
    for warp, facing in zip(warped.warps, (1.0, -1.0), strict=True):
        n = np.array(warp.normals, np.float64)
        circle = np.column_stack([s[:, None] * inplane, facing * np.sqrt(1.0 - s**2)])
        blend = (1.0 - s)[:, None] * n[near] + s[:, None] * circle
        n[near] = blend / np.maximum(np.linalg.norm(blend, axis=1, keepdims=True), 1e-12)
        out.append(replace(warp, normals=n.astype(np.float32)))
    return replace(warped, warps=tuple(out))


def centre_depth(front: PartWarp, back: PartWarp) -> np.ndarray:
    """(H, W) over the part's mask: the template's mid depth (halfway between its front and
    back at f(x)) on the mask's medial axis, carried to every pixel from its nearest medial
    pixel and blurred within the mask over the part's median radius; NaN outside the mask.

    The medial axis is the ridge of the distance to the background (pixels no farther out
    than their 3x3 neighbourhood's largest distance).
    """
    mask = front.mask
    inside = ndi.distance_transform_edt(mask)
    ridge = mask & (inside >= ndi.maximum_filter(inside, size=3))
    mid = 0.5 * (np.asarray(front.depth, np.float64) + np.asarray(back.depth, np.float64))
    ridge &= np.isfinite(mid)
    if not ridge.any():
        return np.where(mask, mid, np.nan)
    _, (ri, ci) = ndi.distance_transform_edt(~ridge, return_indices=True)
    carried = np.where(mask, mid[ri, ci], 0.0)
    # nearest-pixel carrying steps where the axis branches (wrist, fingers)
    sigma = float(np.median(inside[ridge]))
    weight = cv2.GaussianBlur(mask.astype(np.float64), (0, 0), sigma)
    blurred = cv2.GaussianBlur(carried, (0, 0), sigma) / np.maximum(weight, 1e-12)
    return np.where(mask, blurred, np.nan)


def part_mesh(
    warped: PartWarps,
    vertex_labels: np.ndarray,
    camera: PhotoCamera,
    skin: Skin,
    triangles: int,
    max_influences: int = 4,
    face: np.ndarray | None = None,
) -> SkinnedMesh:
    """One part's closed skinned mesh from its warps: integration, stitching, decimation.

    The rim pixels' depth comes from the contour where front and back meet, smoothed along
    the rim (`build_surface`'s `anchor_contour`, `rim_depth_iterations`): the warped
    template depth there is too noisy for a smooth surface beside the silhouette. An arm is
    a tube: its contour lies at the depth of its centre line (`centre_depth`) on both sides.
    The template's own arm rim does not: the warp takes the two edges of a thin arm to
    template points centimetres apart in depth (the shoulder's top and the armpit), and the
    arm was built as a blade sheared between them. `face` (V,): the template vertices'
    weights of the face-depth prior on the front side (`face_prior.face_weights`), None for
    a part without the head.
    """
    (front, back), (wf, wb) = warped.views, warped.warps
    sides = [
        side_input(wf, front, skin, vertex_labels, max_influences),
        side_input(wb, back, skin, vertex_labels, max_influences),
    ]
    if set(warped.part.labels) <= set(_arm_ids()):
        centre = centre_depth(wf, wb).astype(np.float32)
        sides = [replace(s, template_depth=centre) for s in sides]
    if face is not None:
        sides[0] = replace(sides[0], prior=warped_weight(wf, front, face))
    return build_surface(
        *sides,
        camera,
        triangles=triangles,
        max_influences=max_influences,
        rim_depth_iterations=RIM_DEPTH_ITERATIONS,
        anchor_contour=True,
        contour_band=CONTOUR_BAND,
    )


def template_gap(arm_back: PartWarp, body_front: View) -> np.ndarray:
    """(H, W) template clearance at f(x) over the arm: the template body's front depth minus
    the template arm's back depth where both exist (> 0: the template arm is in front),
    NaN elsewhere."""
    rows, cols = np.nonzero(arm_back.mask)
    fx = arm_back.f[rows, cols].astype(np.float64)
    tri, bary = locate(body_front, fx)
    gap = np.full(arm_back.mask.shape, np.nan)
    gap[rows, cols] = depth_at(body_front, tri, bary) - arm_back.depth[rows, cols]
    gap[arm_back.holes] = np.nan
    return gap


def attachment_zone(layout: PartLayout, arm: Part, radius: float | None = None) -> np.ndarray:
    """(H, W) bool: arm pixels near where the arm meets the visible body without occlusion
    (the shoulder seam), within `radius` px (default 4 % of the person's height)."""
    body = np.isin(layout.labels, np.asarray(layout.parts[0].labels)) & ~arm.mask
    touch = arm.mask & ndi.binary_dilation(body, structure=np.ones((3, 3))) & ~layout.occlusion
    if not touch.any():
        return np.zeros_like(arm.mask)
    if radius is None:
        radius = 0.04 * layout.height_px
    return arm.mask & (ndi.distance_transform_edt(~touch) <= radius)


def depth_offset(
    arm: SkinnedMesh,
    body: SkinnedMesh,
    gap: np.ndarray,
    margin: float = DEPTH_MARGIN,
    exclude: np.ndarray | None = None,
) -> np.ndarray:
    """(H, W) depth (m) the arm must move towards the camera so that its back surface stays
    in front of the body's front surface wherever the template's arm is in front of the
    template's body (`gap` > 0; clearance min(gap, margin)); smooth, zero elsewhere.

    Where the template's arm is not clearly in front (gap ≤ margin: the shared surface at
    the shoulder, an arm beside the torso) or inside `exclude` (the attachment zone) the two
    surfaces meet or pass side by side and no order is imposed.
    """
    with np.errstate(invalid="ignore"):
        front_of = np.isfinite(gap) & (gap > margin)
        if exclude is not None:
            front_of &= ~exclude
        need = arm.back_depth - body.front_depth + np.minimum(np.nan_to_num(gap), margin)
        need = np.where(front_of & np.isfinite(need), np.maximum(need, 0.0), 0.0)
    if not need.any():
        return need
    # Spread the largest need so the correction has no step and still covers the arm's rim
    # (rim vertices sit on pixel corners), then fade out beyond it.
    smooth = ndi.gaussian_filter(ndi.grey_dilation(need, size=(9, 9)), 2.0)
    return np.maximum(smooth, ndi.grey_dilation(need, size=(3, 3)))


def behind_by(piece: SkinnedMesh, placed: list[SkinnedMesh]) -> float | None:
    """How far (m) the whole of `piece` lies behind the `placed` meshes where they touch or
    overlap in the image: the least, over the piece's pixels on or beside theirs, of the
    piece's front depth minus their farthest back depth among the 3x3 pixels around (0 when
    the piece is not wholly behind); None when they do not meet in the image.
    """
    with np.errstate(invalid="ignore"):  # all-NaN pixels stay NaN
        back = np.fmax.reduce([m.back_depth for m in placed])
    far = ndi.grey_dilation(np.nan_to_num(back, nan=-np.inf), size=(3, 3))
    meet = piece.domain & np.isfinite(far) & np.isfinite(piece.front_depth)
    if not meet.any():
        return None
    return max(float(np.min(piece.front_depth[meet] - far[meet])), 0.0)


def thickness(mesh: SkinnedMesh) -> float:
    """The most (m) between a mesh's back and front depth over its pixels."""
    with np.errstate(invalid="ignore"):
        return float(np.nanmax(mesh.back_depth - mesh.front_depth))


#: A piece lying wholly behind what it touches in the image by more than this many of its
#: own thicknesses floats detached and is moved to abut it (`joined`); tools/BENCHMARKS.md.
JOIN_THICKNESSES = 2.0


def joined(meshes: list[SkinnedMesh], camera: PhotoCamera) -> list[SkinnedMesh]:
    """`meshes` (the body first, then its part pieces) with every piece that lies wholly
    behind the meshes it touches in the image by more than `JOIN_THICKNESSES` of its own
    `thickness` moved towards the camera, along the camera rays as one (the silhouette
    and its shape unchanged), until it abuts them, and skinned like them (`skinned_like`):
    its own part's bones are the template part's, which the photo does not show there (the
    run clip swung such a hand 27 cm off the body).

    A piece's depth comes from the fitted template's part alone. Where the fit put an arm
    behind the back and its hand shows beside the waist, the photo's pixels there (the hand
    at the hip, a sleeve) become an arm piece a template arm's depth behind the body,
    floating detached from it; a piece seen in the photo is not behind what it touches
    there. A piece beside the body only a little behind its contour (an arm hanging a
    little behind the hip) nearly touches it in 3D too and stays. The pieces are placed
    outwards from the body: each against the body and the pieces already placed that it
    touches (a hand beside the other arm's elbow against that arm), a piece touching none
    of them stays where it is.
    """
    placed, todo = [meshes[0]], list(range(1, len(meshes)))
    out = list(meshes)
    while todo:
        reached = []
        for i in todo:
            behind = behind_by(out[i], placed)
            if behind is None:
                continue
            if behind > JOIN_THICKNESSES * thickness(out[i]):
                moved = push_forward(out[i], np.full(out[i].domain.shape, behind), camera)
                out[i] = skinned_like(moved, merge_meshes(placed))
            placed.append(out[i])
            reached.append(i)
        if not reached:
            break
        todo = [i for i in todo if i not in reached]
    return out


def skinned_like(piece: SkinnedMesh, near: SkinnedMesh) -> SkinnedMesh:
    """`piece` with every vertex taking the skin of `near`'s nearest vertex (3D)."""
    _, nn = cKDTree(near.points).query(piece.points)
    return replace(piece, skin=Skin(near.skin.indices[nn], near.skin.weights[nn]))


def push_forward(mesh: SkinnedMesh, offset: np.ndarray, camera: PhotoCamera) -> SkinnedMesh:
    """`mesh` with each vertex moved `offset`[its pixel] towards the camera along its ray."""
    r, c = mesh.pixel_cells(offset.shape)
    d = offset[r, c]
    p = np.asarray(mesh.points, np.float64)
    z = camera.depth(p)
    eye = camera.world_from_camera[:3, 3]
    scale = np.maximum(z - d, 1e-3) / z
    moved = eye + (p - eye) * scale[:, None]
    return replace(
        mesh,
        points=moved.astype(np.float32),
        front_depth=(mesh.front_depth - offset).astype(np.float32),
        back_depth=(mesh.back_depth - offset).astype(np.float32),
    )


def merge_meshes(meshes: list[SkinnedMesh]) -> SkinnedMesh:
    """Concatenate part meshes; depth maps keep the nearest front and the farthest back."""
    offsets = np.cumsum([0] + [len(m.points) for m in meshes])
    k = max(m.skin.indices.shape[1] for m in meshes)

    def pad(a, fill):
        return np.pad(a, ((0, 0), (0, k - a.shape[1])), constant_values=fill)

    with np.errstate(invalid="ignore"):
        front = np.fmin.reduce([m.front_depth for m in meshes])
        back = np.fmax.reduce([m.back_depth for m in meshes])
    return SkinnedMesh(
        points=np.concatenate([m.points for m in meshes]).astype(np.float32),
        faces=np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)]).astype(
            np.int32
        ),
        normals=np.concatenate([m.normals for m in meshes]).astype(np.float32),
        skin=Skin(
            np.concatenate([pad(m.skin.indices, 0) for m in meshes]).astype(np.int32),
            np.concatenate([pad(m.skin.weights, 0) for m in meshes]).astype(np.float32),
        ),
        part_labels=np.concatenate([m.part_labels for m in meshes]).astype(np.int16),
        face_side=np.concatenate([m.face_side for m in meshes]).astype(np.int8),
        vertex_side=np.concatenate([m.vertex_side for m in meshes]).astype(np.int8),
        pixel=np.concatenate([m.pixel for m in meshes]).astype(np.float32),
        front_depth=front.astype(np.float32),
        back_depth=back.astype(np.float32),
        domain=np.logical_or.reduce([m.domain for m in meshes]),
    )


def garment_skinned(mesh: SkinnedMesh, band: np.ndarray) -> SkinnedMesh:
    """`mesh` with the skin of the vertices over a garment's `band` (H, W) blended
    harmonically between the pelvis above and the legs below."""
    r, c = mesh.pixel_cells(band.shape)
    skin = blend_skin(mesh.points, mesh.faces, mesh.skin, band[r, c])
    return replace(mesh, skin=skin)


def _arm_ids() -> tuple[int, ...]:
    return tuple(PART_INDEX[n] for n in ARM_PARTS)


@dataclass(frozen=True)
class PartsSurface:
    """The assembled mesh of a layout, with the front/back warps of its first (body) part."""

    mesh: SkinnedMesh
    warps: tuple[PartWarp, PartWarp]


def reconstruct_parts(
    layout: PartLayout,
    front_view: View,
    back_view: View,
    fit_points: np.ndarray,
    faces: np.ndarray,
    part_labels: np.ndarray,
    camera: PhotoCamera,
    skin: Skin,
    bone_names: tuple[str, ...],
    options=None,
    align=None,
    progress: Progress | None = None,
) -> PartsSurface:
    """The body's skinned mesh from a `PartLayout`, part by part (see module docstring).

    `front_view` / `back_view`: the whole template's views (working grid); a layout of one
    part is reconstructed from them. `fit_points` / `faces`: the posed template mesh;
    `part_labels`: `Template.part_labels`; `camera`: the working camera; `skin`: the
    template's skin (`BodyFit.body.skin`), `bone_names` its joints. Each part's skin is
    limited to the bones its labels allow (`part_skin`). `options` supplies ``triangles``
    (total budget, shared by area) and ``max_influences`` (a `BuildOptions` does).
    `align`: see `warp_layout_part`; applied to the part holding the head. `progress`
    times the "warp" and "surface" stages.
    """
    progress = progress or Progress(mode="quiet")
    triangles = int(getattr(options, "triangles", DEFAULT_TRIANGLES))
    k = int(getattr(options, "max_influences", DEFAULT_INFLUENCES))
    whole = (front_view, back_view) if len(layout.parts) == 1 else None
    head = PART_INDEX["head"]
    with progress.stage("warp"):  # the parts side by side (`exporter.threads`)
        warped = thread_map(
            lambda p: warp_layout_part(
                p,
                fit_points,
                faces,
                part_labels,
                camera,
                views=whole,
                align=align if head in p.labels else None,
            ),
            layout.parts,
        )
    # every part's side along the cuts and the other parts is rounded off
    inside = np.logical_or.reduce([p.mask for p in layout.parts])
    cut = np.zeros_like(inside) if layout.cut is None else layout.cut
    h = layout.height_px
    warped = [
        rounded_at(rounded_at(w, cut, CUT_ROUND * h), inside & ~w.part.mask, BORDER_ROUND * h)
        for w in warped
    ]
    face = face_weights(fit_points, part_labels)

    def face_at(part: Part) -> np.ndarray | None:
        return face if head in part.labels else None

    areas = np.array([p.mask.sum() for p in layout.parts], np.float64)
    budgets = np.round(triangles * areas / areas.sum())
    if len(layout.parts) > 1:
        budgets = np.maximum(MIN_TRIANGLES, budgets)
    with progress.stage("surface"):
        meshes = thread_map(
            lambda w, b: part_skinned(
                part_mesh(w, part_labels, camera, skin, int(b), k, face_at(w.part)),
                layout.labels,
                w.part.labels,
                bone_names,
            ),
            warped,
            budgets,
        )
        if layout.garment is not None:  # the cloth between the legs stretches evenly
            meshes[0] = garment_skinned(meshes[0], layout.garment.band)
        body, body_front = meshes[0], warped[0].views[0]
        out = [body]
        arms = set(_arm_ids())
        for w, mesh in zip(warped[1:], meshes[1:], strict=True):
            if not set(w.part.labels) <= arms:  # another piece of the body: no order to keep
                out.append(mesh)
                continue
            gap = template_gap(w.warps[1], body_front)
            offset = depth_offset(mesh, body, gap, exclude=attachment_zone(layout, w.part))
            out.append(push_forward(mesh, offset, camera) if offset.any() else mesh)
        mesh = out[0] if len(out) == 1 else merge_meshes(joined(out, camera))
    return PartsSurface(mesh, warped[0].warps)
