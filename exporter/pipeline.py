"""The whole job, in the order of DESIGN.md: photo → Subject → BodyFit → maps → warp →
surface → texture → clips → Character, with progress, timings and quality metrics.

`build(photo, options)` returns a `BuildResult` (the `Character` plus every intermediate
result the debug pictures and the report need); `exporter.output.save_build` writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exporter import __version__
from exporter.body.chest import chest_depths
from exporter.body.fit import BodyFit, FitOptions, fit_body
from exporter.body.fit_gender import body_gender
from exporter.body.skinning import forward_kinematics
from exporter.body.template import Template, load_template
from exporter.character import Character, Material, PhotoCamera, Provenance, Skeleton
from exporter.maps import View, render
from exporter.motion import MotionOptions, clips_from_options
from exporter.occlusion import PartLayout, body_layout, reconstruct_parts
from exporter.photo import Subject, analyze
from exporter.progress import Progress
from exporter.surface import SkinnedMesh
from exporter.surface.relax import relax_skin
from exporter.surface.working import WorkingFrame, labels_to_working, to_working, working_frame
from exporter.warp import PartWarp
from exporter.warp.fiducials import FIDUCIALS, MIN_CONFIDENCE, FaceAlignment, align_face


@dataclass(frozen=True)
class BuildOptions:
    """Everything `wakeup build` can be told, apart from where to write."""

    annotations: Path | None = None  # a user-corrected subject / keypoint file
    mask: Path | None = None  # a user-corrected person mask
    person: int | None = None  # which detected person, when several
    motion_paths: tuple[Path, ...] = ()
    clip_names: tuple[str, ...] = ()
    motion: MotionOptions = field(default_factory=MotionOptions)
    triangles: int = 20_000
    max_influences: int = 4
    texture_size: int = 2048
    back: str = "mirror"  # back texture: "mirror" or "inpaint"
    body: str = "auto"  # body shape: "auto" (neutral unless the silhouette decides), "neutral",
    # "female" or "male" (`exporter.body.fit_gender`)
    labels: Path | None = None  # a user-corrected body label map (the editor's labels.png)
    person_px: int = 512  # person height at the working resolution


@dataclass(frozen=True)
class Reconstruction:
    """The geometry stages' results at the working resolution (for debug and metrics)."""

    frame: WorkingFrame
    mask: np.ndarray  # (h, w) bool person mask in the working frame
    front: View
    back: View
    warps: tuple[PartWarp, PartWarp]  # front and back warps of the body part
    surface: SkinnedMesh
    layout: PartLayout  # body-part labels, contacts and the parts reconstructed
    face: FaceAlignment | None = None  # the head pose correction, when keypoints were given


@dataclass(frozen=True)
class BuildResult:
    """A built character and how it was made."""

    character: Character
    subject: Subject
    fit: BodyFit
    recon: Reconstruction
    metrics: dict
    notes: tuple[str, ...]
    timings: dict[str, float]


def template_character(
    clip_names: tuple[str, ...] = (),
    motion_paths: tuple[Path, ...] = (),
    max_influences: int = 4,
    motion: MotionOptions | None = None,
) -> Character:
    """The default-shaped template body as a `Character` with the requested clips (the
    built-in run when none are named); unknown clip names raise `UsageError`."""
    body = load_template().shape(max_influences=max_influences)
    skeleton = body.skeleton()
    clips = clips_from_options(skeleton, motion_paths, clip_names, motion)
    return Character(
        name="template",
        mesh=body.mesh(),
        skin=body.skin,
        skeleton=skeleton,
        material=Material(name="Skin", base_color=(0.8, 0.62, 0.52), roughness=0.7),
        clips=clips,
        provenance=Provenance(
            tool_version=__version__,
            options={"clips": [c.name for c in clips], "motions": [str(m) for m in motion_paths]},
        ),
    )


def skeleton_from_fit(fit: BodyFit, template: Template) -> Skeleton:
    """The character's skeleton: the fitted joints, bound in the photo's pose."""
    world = np.asarray(fit.posed_world, dtype=np.float64)
    parents = np.asarray(template.parents, dtype=np.int32)
    local = world.copy()
    child = parents >= 0
    local[child] = np.linalg.inv(world[parents[child]]) @ world[child]
    return Skeleton(
        names=tuple(template.names), parents=parents, bind_world=world, rest_local=local
    )


def reconstruct(
    mask: np.ndarray,
    fit: BodyFit,
    template: Template,
    options: BuildOptions,
    progress: Progress,
    image: np.ndarray | None = None,
    labels: np.ndarray | None = None,
    keypoints: np.ndarray | None = None,
) -> Reconstruction:
    """Maps, body-part layout, warp and surface at the working resolution.

    The body-part layout finds arms in front of the body and parts touching in the photo
    (`exporter.occlusion`); arms among them are reconstructed as their own parts (the paper's
    self-occlusion handling), legs pressed together are cut apart inside the body part, and
    with no contact the whole body is one part. The photo `image` refines the labels by
    colour where an arm crosses the body. `labels` (photo resolution, -1 = none) is the user's
    corrected body label map; it replaces the computed one where given. With the photo's
    `keypoints` (K, 3), the head's warp is corrected so the facial fiducials line up (the
    paper's head pose correction, `exporter.warp.fiducials`).
    """
    with progress.stage("maps"):
        frame = working_frame(mask, fit.camera, person_px=options.person_px)
        work_mask = to_working(mask, frame)
        cam = frame.camera
        front = render(fit.points, template.faces, cam, side="front")
        back = render(fit.points, template.faces, cam, side="back")
    with progress.stage("occlusion"):
        user = None if labels is None else labels_to_working(labels, frame)
        work_image = None if image is None else to_working(image, frame)
        layout = body_layout(work_image, work_mask, front, template.part_labels, labels=user)
    aligned: list[FaceAlignment] = []

    def align(warp: PartWarp, view: View):
        aligned.append(face_alignment(warp, view, keypoints, fit, template, frame))
        return aligned[-1].offset

    built = reconstruct_parts(
        layout,
        front,
        back,
        fit.points,
        template.faces,
        template.part_labels,
        cam,
        fit.body.skin,
        template.names,
        options,
        align=None if keypoints is None else align,
        progress=progress,
    )
    face = aligned[0] if aligned else None
    return Reconstruction(frame, work_mask, front, back, built.warps, built.mesh, layout, face)


def face_alignment(
    warp: PartWarp,
    view: View,
    keypoints: np.ndarray,
    fit: BodyFit,
    template: Template,
    frame: WorkingFrame,
) -> FaceAlignment:
    """The head pose correction of the front `warp` (of the template `view`) from the photo's
    facial keypoints.

    The head region is the person's pixels whose warped template point lies on the head
    (holes take the nearest label); the template fiducials are the fitted body's landmark
    vertices projected through the working camera.
    """
    from scipy import ndimage as ndi

    from exporter.body.fit import posed_keypoints
    from exporter.body.parts import PART_INDEX
    from exporter.photo.keypoints import KEYPOINT_NAMES

    rows = [KEYPOINT_NAMES.index(n) for n in FIDUCIALS]
    seen = [k for k in rows if keypoints[k, 2] >= MIN_CONFIDENCE]
    names = tuple(KEYPOINT_NAMES[k] for k in seen)
    image_pts = frame.to_working(keypoints[seen, :2])
    template_pts = frame.camera.project(posed_keypoints(fit)[seen])
    known = warp.tri >= 0
    lab = np.full(warp.tri.shape, -1, np.int64)
    lab[known] = template.part_labels[view.faces[warp.tri[known], 0]]
    if known.any() and not known.all():
        near = ndi.distance_transform_edt(~known, return_indices=True)[1]
        lab = lab[near[0], near[1]]
    head = warp.mask & (lab == PART_INDEX["head"])
    comps, n = ndi.label(head)
    if n > 1:  # the largest piece (a hand raised to the face can be a second one)
        head = comps == 1 + int(np.argmax(ndi.sum(head, comps, range(1, n + 1))))
    head = ndi.binary_fill_holes(head) & warp.mask
    return align_face(warp.f, head, names, image_pts, template_pts)


def silhouette_iou(
    points: np.ndarray, faces: np.ndarray, camera: PhotoCamera, mask: np.ndarray
) -> float:
    """IoU of the closed mesh seen through `camera` and the person mask (same image size)."""
    from exporter.maps import rasterize

    seen = rasterize(points, faces, camera, closed=True).mask
    union = np.count_nonzero(seen | mask)
    return float(np.count_nonzero(seen & mask) / union) if union else 0.0


def clip_stretch(character: Character, chunk: int = 8) -> dict[str, float]:
    """Skinning sanity over every frame of every clip: the largest distance (m) of a skinned
    vertex from its bind-pose position relative to its main (highest-weight) bone, carried
    rigidly by that bone. A vertex far from there means an exploding or stretched part."""
    from exporter.body.skinning import skin_points, skinning_matrices

    sk = character.skeleton
    pts = np.asarray(character.mesh.points, dtype=np.float64)
    main = character.skin.indices[:, 0]
    out = {}
    for clip in character.clips:
        world = forward_kinematics(sk.parents, _clip_locals(clip))
        worst = 0.0
        for t0 in range(0, clip.frame_count, chunk):  # every frame, a few at a time
            w = world[t0 : t0 + chunk]
            skinned = skin_points(pts, character.skin, sk.bind_world, w)
            m = skinning_matrices(sk.bind_world, w)[:, main, :3, :]  # (t, V, 3, 4)
            rigid = np.einsum("tvij,vj->tvi", m[..., :3], pts) + m[..., 3]
            worst = max(worst, float(np.linalg.norm(skinned - rigid, axis=-1).max()))
        out[clip.name] = round(worst, 4)
    return out


#: Frames per clip at which the skin is checked for tearing (`relax_skin`).
RELAX_FRAMES = 24


def clip_poses(skeleton: Skeleton, clips, frames: int = RELAX_FRAMES) -> np.ndarray:
    """(T, J, 4, 4) joint worlds at `frames` evenly spaced frames of every clip."""
    out = [skeleton.bind_world[None]]
    for clip in clips:
        t = np.unique(np.linspace(0, clip.frame_count - 1, frames).round().astype(int))
        out.append(forward_kinematics(skeleton.parents, _clip_locals(clip)[t]))
    return np.concatenate(out)


def _clip_locals(clip) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    t, j = clip.rotations.shape[:2]
    m = np.tile(np.eye(4), (t, j, 1, 1))
    rot = Rotation.from_quat(clip.rotations.reshape(-1, 4).astype(np.float64), scalar_first=True)
    m[..., :3, :3] = rot.as_matrix().reshape(t, j, 3, 3)
    if clip.scales is not None:
        m[..., :3, :3] *= clip.scales[..., None, :]
    m[..., :3, 3] = clip.translations
    return m


def build(
    photo: str | Path, options: BuildOptions | None = None, progress: Progress | None = None
) -> BuildResult:
    """Photo → rigged, skinned, textured, animated `Character` (Photo Wake-Up)."""
    from exporter.texture import texture_mesh

    options = options or BuildOptions()
    check_options(options)
    progress = progress or Progress(mode="quiet")
    notes: list[str] = []
    template = load_template()
    with progress.stage("analyze"):
        analysis = analyze(
            photo, annotations=options.annotations, mask=options.mask, person=options.person
        )
        subject = analysis.subject
        for w in subject.warnings:
            notes.append(str(w))
            progress.info(str(w))
        check_person_mask(subject.mask, subject.keypoints)
        user_labels = _user_labels(options, subject)
    with progress.stage("fit"):
        fit = fit_body(subject, template, FitOptions(gender=body_gender(options.body)))
        check_fit_matches_mask(fit)
    recon = reconstruct(
        subject.mask,
        fit,
        template,
        options,
        progress,
        subject.image,
        labels=user_labels,
        keypoints=subject.keypoints,
    )
    if recon.face is not None and recon.face.skipped:
        note = f"head pose correction skipped: {recon.face.skipped}"
        notes.append(note)
        progress.info(note)
    for note in recon.layout.notes:
        notes.append(note)
        progress.info(note)
    with progress.stage("texture"):
        textured = texture_mesh(
            recon.surface,
            subject.image,
            subject.mask,
            fit.camera,
            recon.frame.camera,
            size=options.texture_size,
            back=options.back,
        )
    skeleton = skeleton_from_fit(fit, template)
    with progress.stage("motion"):
        clips = clips_from_options(
            skeleton, options.motion_paths, options.clip_names, options.motion
        )
    with progress.stage("relax"):
        skin, relaxed = relax_skin(
            textured.mesh.points,
            textured.mesh.faces,
            textured.skin,
            skeleton.bind_world,
            clip_poses(skeleton, clips),
        )
    character = Character(
        name=_asset_name(photo),
        mesh=textured.mesh,
        skin=skin,
        skeleton=skeleton,
        material=textured.material,
        clips=clips,
        camera=fit.camera,
        background=textured.background,
        provenance=Provenance(
            tool_version=__version__,
            input_sha256=_sha256(photo),
            options=_options_dict(options),
        ),
    )
    with progress.stage("metrics"):
        metrics = {
            "silhouette_iou": round(
                silhouette_iou(
                    character.mesh.points, character.mesh.faces, fit.camera, subject.mask
                ),
                4,
            ),
            "fit": {
                **{k: v for k, v in fit.residuals.items() if np.isscalar(v)},
                "shape": {k: round(v, 4) for k, v in fit.params.as_dict().items()},
                "gender_evidence": fit.residuals.get("gender_evidence"),
                "chest_depth": chest_depths(recon, fit, subject.keypoints),
            },
            "face": None if recon.face is None else recon.face.report(),
            "texture": dict(textured.metrics),
            "clip_max_deviation_m": clip_stretch(character),
            "contacts": [c.report(recon.frame.scale) for c in recon.layout.contacts],
            "skin_relaxation": relaxed.to_dict(),
            "garment": None if recon.layout.garment is None else recon.layout.garment.report(),
            "parts": [p.name for p in recon.layout.parts],
            "triangles": len(character.mesh.faces),
            "vertices": len(character.mesh.points),
        }
    return BuildResult(
        character, subject, fit, recon, metrics, tuple(notes), dict(progress.timings)
    )


def check_options(options: BuildOptions) -> None:
    """Fail before any work on options that would only fail late (clip names, BVH paths)."""
    from exporter.errors import InputError, UsageError
    from exporter.motion.procedural import BUILTIN_CLIPS

    for name in options.clip_names:
        if name not in BUILTIN_CLIPS:
            raise UsageError(
                f"--clips: unknown clip {name!r}; built-in clips are {', '.join(BUILTIN_CLIPS)}"
            )
    for path in options.motion_paths:
        if not Path(path).is_file():
            raise InputError(f"BVH file {path} does not exist (or is not a file)")
    body_gender(options.body)
    if options.labels is not None and not Path(options.labels).is_file():
        raise InputError(f"--labels: {options.labels} does not exist (or is not a file)")


def _user_labels(options: BuildOptions, subject: Subject) -> np.ndarray | None:
    """The user's label map at photo resolution (InputError for a wrong size or colours)."""
    if options.labels is None:
        return None
    from exporter.editor.labels import read_labels

    h, w = subject.image.shape[:2]
    return read_labels(options.labels, (w, h))


#: Pieces of the person mask outside its largest region, as a fraction of the mask, that the
#: warp tolerates (specks); more means the silhouette is not one person.
MAX_EXTRA_PIECES = 0.01
#: Below this silhouette IoU between the fitted template and the mask, the mask and the
#: keypoints describe different things (a blob, a line, another person): nothing to warp.
MIN_FIT_IOU = 0.25


#: The mask must be at least this fraction of the keypoints' person height.
MIN_MASK_HEIGHT = 0.5


def check_person_mask(mask: np.ndarray, keypoints: np.ndarray) -> None:
    """The silhouette must be one region (the warp maps one boundary polygon), about as tall
    as the person the keypoints describe, with the feet inside the image."""
    import cv2

    from exporter.errors import OperatingRangeError
    from exporter.photo.keypoints import person_height

    count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    order = np.argsort(stats[1:, cv2.CC_STAT_AREA])[::-1] + 1
    areas = stats[order, cv2.CC_STAT_AREA]
    if len(areas) > 1 and areas[1:].sum() > MAX_EXTRA_PIECES * areas.sum():
        raise OperatingRangeError(
            f"the person mask has {count - 1} separate components (the second largest is "
            f"{areas[1]} px, the person {areas[0]} px); Photo Wake-Up needs one person as one "
            "connected region: erase the other pieces or join them in the mask (--mask)"
        )
    if len(order):
        bottom = stats[order[0], cv2.CC_STAT_TOP] + stats[order[0], cv2.CC_STAT_HEIGHT]
        if bottom >= mask.shape[0]:
            raise OperatingRangeError(
                "the person's silhouette runs into the bottom edge of the image, so the feet "
                "are cut off (Photo Wake-Up needs the whole body): use a photo with some space "
                "below the feet, or pad the image and its mask"
            )
    tall = float(stats[order[0], cv2.CC_STAT_HEIGHT]) if len(order) else 0.0
    person = person_height(np.asarray(keypoints))
    if tall < MIN_MASK_HEIGHT * person:
        raise OperatingRangeError(
            f"the person mask is {tall:.0f} px tall but the keypoints describe a person "
            f"{person:.0f} px tall; the mask must cover the whole person (check --mask)"
        )


def check_fit_matches_mask(fit: BodyFit) -> None:
    """The fitted body and the mask must overlap: else the mask or keypoints are wrong."""
    from exporter.errors import OperatingRangeError

    iou = fit.residuals.get("silhouette_iou")
    if iou is not None and iou < MIN_FIT_IOU:
        raise OperatingRangeError(
            f"the person mask does not match the keypoints (the body fitted to the keypoints "
            f"covers the mask with IoU {iou:.2f}, at least {MIN_FIT_IOU} needed); check the "
            "mask (--mask) and the keypoints (--annotations)"
        )


def _asset_name(photo: str | Path) -> str:
    import re

    stem = re.sub(r"[^A-Za-z0-9_]", "_", Path(photo).stem) or "character"
    return stem if not stem[0].isdigit() else f"c_{stem}"


def _sha256(path: str | Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _options_dict(options: BuildOptions) -> dict:
    from dataclasses import asdict

    def plain(v):
        if isinstance(v, Path):
            return v.name
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return {k: plain(v) for k, v in asdict(options).items()}
