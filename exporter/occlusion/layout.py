"""`body_layout`: label map, occlusion mask and completed parts for one photo (§4.2 entry).

Flow: L_SMPL (template label map) → L_init (MRF, γ = 16) → occlusion boundaries and O
(part-by-part warps, geodesic test) → L (colour MRF inside O, γ = 8; arms short of their
shoulders led up to them, `arm_roots`) → completed body region B → `PartLayout`. When no
arm crosses the body the layout says ``occluded=False`` and holds one part (the whole
silhouette, every label) so the caller keeps its single-part path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from exporter.body.parts import PART_INDEX, PART_NAMES
from exporter.grid import MIN_CELLS, largest_meshable
from exporter.maps.views import View, faces_of_parts, label_map, render
from exporter.occlusion.arm_roots import arm_roots
from exporter.occlusion.boundaries import GEODESIC_THRESHOLD, occlusion_boundary
from exporter.occlusion.completion import complete_region
from exporter.occlusion.contacts import (
    CONTACT_THRESHOLD,
    SEPARABLE,
    Contact,
    contact_mask,
    find_contacts,
    slit,
)
from exporter.occlusion.garment import Garment, find_garment
from exporter.occlusion.labels import initial_labels, refine_labels
from exporter.occlusion.pairs import label_pair_distances
from exporter.threads import started

#: Region B of the paper: the parts an arm can cover.
BODY_PARTS: tuple[str, ...] = ("torso", "head", "leg_l", "leg_r")
ARM_PARTS: tuple[str, ...] = ("arm_l", "arm_r")


@dataclass(frozen=True)
class Part:
    """One reconstruction part: a person mask plus the template labels it corresponds to."""

    name: str
    mask: np.ndarray  # (H, W) bool
    labels: tuple[int, ...]


@dataclass(frozen=True)
class PartLayout:
    """Body labels and parts of the working image (labels index `PART_NAMES`)."""

    labels: np.ndarray  # (H, W) int16 final L, -1 outside S
    initial: np.ndarray  # (H, W) int16 L_init
    template_labels: np.ndarray  # (H, W) int16 L_SMPL
    occlusion: np.ndarray  # (H, W) bool O
    boundary: np.ndarray  # (H, W) bool occlusion pixels before dilation
    parts: tuple[Part, ...]
    occluded: bool
    outlines: tuple[np.ndarray, ...] = ()  # completed ∂B polygons (empty when not occluded)
    notes: tuple[str, ...] = ()  # why the stage fell back to one part, for the build report
    completed: np.ndarray | None = None  # (H, W) bool completed B (None when not occluded)
    contacts: tuple[Contact, ...] = ()  # separable parts touching in the photo
    cut: np.ndarray | None = None  # (H, W) bool pixels removed to cut contacts inside a part
    garment: Garment | None = None  # a dress or skirt over both legs: blended, not cut

    @property
    def height_px(self) -> int:
        """The person's height in working pixels (rows holding a label)."""
        rows = np.flatnonzero(self.labels.max(axis=1) >= 0)
        return int(rows[-1] - rows[0] + 1) if rows.size else 0


def render_part(
    points: np.ndarray,
    faces: np.ndarray,
    vertex_labels: np.ndarray,
    labels,
    camera,
    side: str,
    cull: bool = True,
) -> View:
    """The template view of only the faces of part `labels` (hidden parts become visible).

    A part cut out of the closed body is open where it was cut (the shoulder of the body
    without its arms); looking into the opening would show the inside of the far wall, with
    normals facing the wrong way. So the front view keeps only faces facing the camera and
    the back view only faces facing away: the opening stays empty (a hole the warp fills).
    ``cull=False`` renders every face of the part (for its silhouette).
    """
    sub = faces_of_parts(faces, vertex_labels, labels)
    p = np.asarray(points, dtype=np.float64)
    if not cull:
        return render(p, sub, camera, side)
    a, b, c = p[sub[:, 0]], p[sub[:, 1]], p[sub[:, 2]]
    normal = np.cross(b - a, c - a)
    towards = np.einsum("ij,ij->i", normal, camera.world_from_camera[:3, 3] - (a + b + c) / 3)
    keep = towards > 0 if side == "front" else towards < 0
    return render(p, sub[keep], camera, side)


def split_part(part: Part, min_fraction: float = 0.01) -> list[Part]:
    """A part in one piece per 8-connected region (the warp needs one region each); pieces
    under `min_fraction` of the part, or too thin to mesh (a sliver of a hand on the hip),
    are dropped as specks (kept, several of them could sum past what the warp tolerates
    outside its one region). Extra pieces are named ``name.2``, ``name.3``, … largest
    first."""
    pieces, n = ndi.label(part.mask, structure=np.ones((3, 3)))
    if n <= 1:
        return [part]
    sizes = np.bincount(pieces.ravel())[1:]
    order = np.argsort(-sizes, kind="stable")
    # a sliver the working grid cannot mesh (a mislabelled strip along another part's
    # outline) is a speck too
    big = [order[0]] + [
        k
        for k in order[1:]
        if sizes[k] >= min_fraction * sizes.sum()
        and largest_meshable(pieces == k + 1).sum() >= MIN_CELLS
    ]
    out = [Part(part.name, pieces == big[0] + 1, part.labels)]
    out += [
        Part(f"{part.name}.{i + 2}", pieces == k + 1, part.labels) for i, k in enumerate(big[1:])
    ]
    return out


#: Fraction of S an arm of the fitted template must cover in front of its own body (by
#: more than `CROSSING_DEPTH`) for the occlusion stage to run; arms hanging beside the body
#: cover ~0.3 %, a forearm across the torso ~4 %.
MIN_CROSSING = 0.01
CROSSING_DEPTH = 0.01


def template_crossings(view: View, vertex_labels: np.ndarray) -> dict[int, float]:
    """Per arm label: the fraction of the template silhouette where the fitted template's
    arm (rendered alone) lies in front of its body region B (rendered alone)."""
    body = render_part(
        view.points, view.faces, vertex_labels, _ids(BODY_PARTS), view.camera, "front"
    )
    total = max(int(view.mask.sum()), 1)
    out = {}
    for lab in _ids(ARM_PARTS):
        arm = render_part(view.points, view.faces, vertex_labels, [lab], view.camera, "front")
        over = arm.mask & body.mask & (arm.depth < body.depth - CROSSING_DEPTH)
        out[lab] = float(over.sum()) / total
    return out


#: An arm whose largest piece covers less of S than this stays in the body part (a few
#: mislabelled pixels of a hand, too small to mesh on their own).
MIN_ARM_FRACTION = 0.004


def _largest_piece(mask: np.ndarray) -> int:
    pieces, n = ndi.label(mask, structure=np.ones((3, 3)))
    return int(np.bincount(pieces.ravel())[1:].max()) if n else 0


#: A piece of an arm apart from its largest whose widest point (the radius of its largest
#: inscribed disc) is under this fraction of the person's height is a strip, not a limb: a
#: drawn outline stroke of the head that the colour MRF labelled arm (the stick figure's head
#: ring under its raised arms, 2-5 px at 512 px), a mislabelled sliver along the other arm.
#: Meshed alone, such a strip is all rim and folds (tools/BENCHMARKS.md); it joins the body.
#: A hand seen apart from its forearm is wider (the yoga pose's, 8 px).
MIN_PIECE_RADIUS = 0.012


def thin_pieces(pieces: list[np.ndarray], radius: float, beside: np.ndarray) -> np.ndarray:
    """(H, W) bool union of the `pieces` (masks) whose largest inscribed disc has a radius
    under `radius` px and that touch `beside` (8-neighbours)."""
    near = ndi.binary_dilation(beside, structure=np.ones((3, 3)))
    out = np.zeros_like(beside)
    for piece in pieces:
        if ndi.distance_transform_edt(piece).max() < radius and (piece & near).any():
            out |= piece
    return out


def stray_islands(
    labels: np.ndarray,
    arms: tuple[int, ...],
    radius: float,
    beside: np.ndarray,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """`labels` with every island of an arm label (a piece apart from its largest that
    `split_part` would build on its own, not a strip of `thin_pieces`) relabelled to the
    label most of its 8-neighbours inside the silhouette carry.

    Such an island is cut off from its limb's chain (the yoga pose's left hand, pressed to
    the right one, its forearm lost to the torso): built as a part of its own it lay at the
    template hand's depth and moved on the template hand's bones, floating 7.6 cm off the
    body at rest and 11.7 cm in the run clip. Relabelled, it joins what it lies on and moves
    with it. Islands touching the user's `keep` pixels stay as painted.
    """
    out = labels.copy()
    ring = np.ones((3, 3), bool)
    for lab in arms:
        pieces = [p.mask for p in split_part(Part("arm", out == lab, (lab,)))[1:]]
        strips = thin_pieces(pieces, radius, beside)
        for piece in pieces:
            if (piece & strips).any() or (keep is not None and (piece & keep).any()):
                continue
            around = labels[ndi.binary_dilation(piece, structure=ring) & ~piece]
            around = around[around >= 0]
            if around.size:
                out[piece] = np.bincount(around).argmax()
    return out


def _ids(names) -> tuple[int, ...]:
    return tuple(PART_INDEX[n] for n in names)


def body_layout(
    image: np.ndarray | None,
    mask: np.ndarray,
    view: View,
    vertex_labels: np.ndarray,
    *,
    threshold: float = GEODESIC_THRESHOLD,
    radius: int | None = None,
    min_overlap: float = 0.1,
    min_crossing: float = MIN_CROSSING,
    labels: np.ndarray | None = None,
    contact_threshold: float = CONTACT_THRESHOLD,
) -> PartLayout:
    """The `PartLayout` of a person (`image`, `mask`: working resolution) and the fitted
    template's front `view` on the same grid; `vertex_labels` = `Template.part_labels`.

    An arm becomes its own part when at least `min_overlap` of its visible pixels lie over
    the completed body region; other arms stay in the body part. When no arm of the fitted
    template itself crosses in front of its body (`template_crossings` < `min_crossing`)
    the label map stops at L_init and the layout is the single whole-body part.

    `labels` (H, W) int, -1 = none: a user-corrected label map on the same grid (the
    editor's labels.png). Inside the mask its labels replace L_init and stay in the final L
    (pixels it leaves at -1 keep the MRF's labels), and the occlusion stage always runs:
    an arm the user painted over the torso is rebuilt as its own part even when the fitted
    template's arm does not cross its body.

    Examples
    --------
    >>> layout = body_layout(image, mask, front_view, template.part_labels)  # doctest: +SKIP
    >>> [p.name for p in layout.parts], [c.parts for c in layout.contacts]  # doctest: +SKIP
    (['body', 'arm_l', 'arm_r'], [('torso', 'arm_l'), ('torso', 'arm_r')])
    """
    mask = np.asarray(mask, bool)
    if mask.shape != view.shape or (image is not None and image.shape[:2] != mask.shape):
        raise ValueError("image, mask and template view must share the working grid")
    all_labels = tuple(range(len(PART_NAMES)))
    # the template's own renders need only the view: beside the label maps and distances
    crossings = started(template_crossings, view, vertex_labels)
    legs_view = started(
        render_part,
        view.points,
        view.faces,
        vertex_labels,
        _ids(("leg_l", "leg_r")),
        view.camera,
        "front",
        cull=False,
    )
    l_smpl = label_map(view, vertex_labels)
    l_init = initial_labels(mask, l_smpl, len(PART_NAMES))
    given = None
    if labels is not None:
        user = np.asarray(labels)
        if user.shape != mask.shape:
            raise ValueError("user labels must be on the working grid of the mask")
        if user.min() < -1 or user.max() >= len(PART_NAMES):
            raise ValueError(f"user labels must be -1 or part indices < {len(PART_NAMES)}")
        given = mask & (user >= 0)
        l_init = np.where(given, user, l_init).astype(np.int16)
    arms, body = _ids(ARM_PARTS), _ids(BODY_PARTS)
    distances = label_pair_distances(
        view, mask, l_init, vertex_labels, SEPARABLE, limit=max(threshold, contact_threshold)
    )
    contacts = find_contacts(distances, contact_threshold)
    template_legs = legs_view.result().mask
    garment = find_garment(mask, l_init, template_legs, given)
    # Legs pressed together are cut apart inside the body part, unless a garment spans them.
    legs = (
        None
        if garment is not None
        else contact_mask(tuple(c for c in contacts if set(c.parts) == {"leg_l", "leg_r"}))
    )
    cut = np.zeros_like(mask) if legs is None else mask & ~slit(mask, legs)
    touching = contact_mask(contacts, ARM_PARTS)
    none = np.zeros_like(mask)
    single = (Part("body", mask & ~cut, all_labels),)

    def one_part(labels, occlusion=none, pixels=none, notes=()):
        return PartLayout(
            labels,
            l_init,
            l_smpl,
            occlusion,
            pixels,
            single,
            False,
            notes=notes,
            contacts=contacts,
            cut=cut,
            garment=garment,
        )

    crossing = max(crossings.result().values()) >= min_crossing
    if given is None and touching is None and not crossing:
        return one_part(l_init)
    occ = occlusion_boundary(
        view,
        mask,
        l_init,
        vertex_labels,
        arms,
        threshold=threshold,
        radius=radius,
        distances=distances,
        extra=touching,
    )
    if not occ.mask.any():
        return one_part(l_init, occ.mask, occ.pixels)
    labels = l_init if image is None else refine_labels(image, mask, l_init, occ.mask)
    if given is not None:  # the colour MRF only decides what the user left unlabelled
        labels = np.where(given, l_init, labels).astype(np.int16)
    whole_arms = {
        lab: render_part(
            view.points, view.faces, vertex_labels, [lab], view.camera, "front", cull=False
        ).mask
        for lab in arms
    }
    labels = arm_roots(labels, view, vertex_labels, whole_arms, l_smpl, given)
    b_smpl = render_part(
        view.points, view.faces, vertex_labels, body, view.camera, "front", cull=False
    ).mask
    region = np.isin(labels, body)
    if not region.any():
        return one_part(labels, occ.mask, occ.pixels)
    try:
        completed, outlines, _ = complete_region(region, occ.mask, b_smpl, mask)
    except ValueError as exc:  # an outline the matcher cannot follow: keep one part
        note = f"occlusion: body region not completed ({exc}); reconstructed as one part"
        return one_part(labels, occ.mask, occ.pixels, (note,))
    body_mask, body_labels, parts = completed.copy(), list(body), []
    strip_radius = MIN_PIECE_RADIUS * (np.ptp(np.flatnonzero(mask.any(axis=1))) + 1)
    labels = stray_islands(labels, arms, strip_radius, completed, given)
    for name, lab in zip(ARM_PARTS, arms, strict=True):
        arm = labels == lab
        if not arm.any():
            continue
        # strokes labelled arm join the body; the arm's specks stay dropped (`split_part`)
        pieces = [p.mask for p in split_part(Part(name, arm, (lab,)))[1:]]
        strips = thin_pieces(pieces, strip_radius, completed)
        body_mask |= strips
        arm &= ~strips
        crosses = (arm & completed).sum() >= min_overlap * arm.sum() and (arm & occ.pixels).any()
        touches = contact_mask(contacts, (name,)) is not None
        if (crosses or touches) and _largest_piece(arm) >= MIN_ARM_FRACTION * mask.sum():
            parts.append(Part(name, arm, (lab,)))
        else:
            body_mask |= arm
            body_labels.append(lab)
    if not parts:
        return one_part(labels, occ.mask, occ.pixels)
    leftover = mask & ~body_mask & ~np.any([p.mask for p in parts], axis=0)
    body_mask |= leftover  # unlabelled specks of S stay with the body
    body_mask &= ~cut
    out = tuple(
        piece
        for p in (Part("body", body_mask, tuple(sorted(body_labels))), *parts)
        for piece in split_part(p)
    )
    return PartLayout(
        labels,
        l_init,
        l_smpl,
        occ.mask,
        occ.pixels,
        out,
        True,
        tuple(outlines),
        completed=completed,
        contacts=contacts,
        cut=cut,
        garment=garment,
    )
