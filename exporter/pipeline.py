"""The whole job, in the order of DESIGN.md: photo → Subject → BodyFit → maps → occlusion
→ warp → surface → texture → clips → Character, with progress, timings and quality metrics.

This module only sequences the rooms (docs/architecture.md): each step is a call into the
room that owns it. `build(photo, options)` returns a `BuildResult` (the `Character` plus
every intermediate result the debug pictures and the report need); `exporter.save` writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exporter import __version__
from exporter.body.checks import check_fit_matches_mask
from exporter.body.chest import chest_depths
from exporter.body.eyes import closed_template_faces
from exporter.body.fit import BodyFit, FitOptions, fit_body
from exporter.body.fit_gender import body_gender
from exporter.body.skeleton import skeleton_from_fit
from exporter.body.stroke_labels import stroke_labels
from exporter.body.template import Template, load_template
from exporter.character import DEFAULT_INFLUENCES, Character, Material, Provenance, check_influences
from exporter.errors import InputError, UsageError
from exporter.maps import View, render
from exporter.maps.silhouette import silhouette_iou
from exporter.motion import MotionOptions, clips_from_options
from exporter.motion.frames import clip_poses, clip_stretch
from exporter.motion.procedural import check_clip_names
from exporter.occlusion import PartLayout, body_layout
from exporter.occlusion.label_image import read_labels
from exporter.photo import Subject, analyze
from exporter.photo.checks import check_person_mask, drawn_as_line
from exporter.photo.image import WORK_SIZE, nearest_resized
from exporter.png import encode_soon
from exporter.progress import Progress
from exporter.surface import DEFAULT_TRIANGLES, SkinnedMesh, check_triangles, reconstruct_parts
from exporter.surface.relax import relax_skin
from exporter.surface.stroke_skin import stroke_skin
from exporter.surface.working import (
    PERSON_PX,
    WorkingFrame,
    labels_to_working,
    to_working,
    working_frame,
)
from exporter.texture import (
    DEFAULT_TEXTURE_SIZE,
    check_back_mode,
    check_texture_size,
    plate_started,
    texture_mesh,
)
from exporter.threads import started
from exporter.warp import PartWarp
from exporter.warp.fiducials import FaceAlignment, face_alignment


@dataclass(frozen=True)
class BuildOptions:
    """Everything `wakeup build` can be told, apart from where to write.

    Each value is checked on construction against the limits of the room it concerns
    (`exporter.surface.check_triangles`, `exporter.texture.check_texture_size`, ...); a bad
    one raises `UsageError` naming the field (``error.option``). Files are checked when the
    build starts.

    Examples
    --------
    >>> BuildOptions(clip_names=("walk",), texture_size=1024).triangles
    20000
    >>> BuildOptions(triangles=100)
    Traceback (most recent call last):
    ...
    exporter.errors.UsageError: triangles: must be at least 500, got 100
    """

    annotations: Path | None = None  # a user-corrected subject / keypoint file
    mask: Path | None = None  # a user-corrected person mask
    person: int | None = None  # which detected person, when several (1 = leftmost)
    motion_paths: tuple[Path, ...] = ()  # BVH files to retarget and bake
    clip_names: tuple[str, ...] = ()  # built-in clips (default: run, unless motion_paths)
    motion: MotionOptions = field(default_factory=MotionOptions)
    triangles: int = DEFAULT_TRIANGLES
    max_influences: int = DEFAULT_INFLUENCES
    texture_size: int = DEFAULT_TEXTURE_SIZE
    back: str = "mirror"  # back texture: "mirror" or "inpaint"
    body: str = "auto"  # body shape: "auto" (neutral unless the silhouette decides), "neutral",
    # "female" or "male" (`exporter.body.fit_gender`)
    labels: Path | None = None  # a user-corrected body label map (the editor's labels.png)
    person_px: int = PERSON_PX  # person height at the working resolution

    def __post_init__(self) -> None:
        object.__setattr__(self, "motion_paths", tuple(self.motion_paths))
        object.__setattr__(self, "clip_names", check_clip_names(self.clip_names))
        if self.person is not None and self.person < 1:
            raise UsageError(
                f"must be 1 or more (1 = leftmost), got {self.person}", option="person"
            )
        check_triangles(self.triangles)
        check_influences(self.max_influences)
        check_texture_size(self.texture_size)
        check_back_mode(self.back)
        body_gender(self.body)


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
    max_influences: int = DEFAULT_INFLUENCES,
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
        faces = closed_template_faces()  # the views see closed eyelids, not the sockets
        front = render(fit.points, faces, cam, side="front")
        back_view = started(render, fit.points, faces, cam, "back")  # beside the occlusion
    with progress.stage("occlusion"):
        user = None if labels is None else labels_to_working(labels, frame)
        work_image = None if image is None else to_working(image, frame)
        layout = body_layout(work_image, work_mask, front, template.part_labels, labels=user)
    aligned: list[FaceAlignment] = []

    def align(warp: PartWarp, view: View):
        aligned.append(face_alignment(warp, view, keypoints, fit, template, cam, frame.to_working))
        return aligned[-1].offset

    back = back_view.result()
    built = reconstruct_parts(
        layout,
        front,
        back,
        fit.points,
        faces,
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


def build(
    photo: str | Path, options: BuildOptions | None = None, progress: Progress | None = None
) -> BuildResult:
    """Photo → rigged, skinned, textured, animated `Character` (Photo Wake-Up).

    Runs the stages of DESIGN.md's flow in order (analyze, fit, maps, occlusion, warp,
    surface, texture, motion, relax, metrics), each in its room, timing each.

    Parameters
    ----------
    photo : str or Path
        A photo, painting or drawing of one whole, fairly frontal person.
    options : BuildOptions, optional
        What to build (defaults: the built-in run clip, 20 000 triangles, a 2048 px atlas).
    progress : Progress, optional
        Reports each stage as it starts and ends (default: quiet).

    Returns
    -------
    BuildResult
        The `Character` with every intermediate result the report and debug pictures use,
        the quality metrics, notes for the user and the stage timings.

    Raises
    ------
    WakeupError
        A subclass for each thing a user can get wrong: `InputError` for unreadable files,
        `OperatingRangeError` for a photo the method cannot handle, ...

    Examples
    --------
    >>> import exporter
    >>> result = exporter.build("photo.jpg")  # doctest: +SKIP
    >>> result.metrics["silhouette_iou"] >= 0.97, list(result.timings)[:2]  # doctest: +SKIP
    (True, ['analyze', 'fit'])
    """
    options = options or BuildOptions()
    check_inputs(options)
    progress = progress or Progress(mode="quiet")
    notes: list[str] = []
    template = load_template()
    with progress.stage("analyze"):
        analysis = analyze(
            photo,
            annotations=options.annotations,
            mask=options.mask,
            person=options.person,
            work_side=WORK_SIZE,
        )
        subject = analysis.subject
        for w in subject.warnings:
            notes.append(str(w))
            progress.info(str(w))
        check_person_mask(subject.mask, subject.keypoints)
        user_labels = None if options.labels is None else _user_labels(options.labels, subject)
        # a stick figure (its torso a drawn line): labels, joints and weights on its strokes
        strokes = subject.keypoints if drawn_as_line(subject.keypoints, subject.mask) else None
        if user_labels is None and strokes is not None:
            user_labels = stroke_labels(subject.mask, strokes)
    plate = plate_started(subject.image, subject.mask)  # beside the fit and reconstruction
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
            plate=plate,
            full=None if subject.full_image is None else (subject.full_image, subject.full_scale),
        )
    mat = textured.material  # the writers' PNGs, encoded beside the remaining stages
    encode_soon((mat.base_color_texture, mat.normal_texture, textured.background))
    skeleton = skeleton_from_fit(fit, template, strokes)
    skin = textured.skin
    if strokes is not None:
        skin = stroke_skin(
            textured.mesh.points, skin, skeleton, fit.camera, subject.keypoint("nose")[:2]
        )
    with progress.stage("motion"):
        clips = clips_from_options(
            skeleton, options.motion_paths, options.clip_names, options.motion
        )
    with progress.stage("relax"):
        skin, relaxed = relax_skin(
            textured.mesh.points,
            textured.mesh.faces,
            skin,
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


def _user_labels(path: Path, subject: Subject) -> np.ndarray:
    """The user's label map (at the photo's size) at the size of the subject's image."""
    photo = subject.image if subject.full_image is None else subject.full_image
    labels = read_labels(path, (photo.shape[1], photo.shape[0]))
    return nearest_resized(labels, subject.size) if subject.full_image is not None else labels


def check_inputs(options: BuildOptions) -> None:
    """Fail before any work on input files that would only fail late (BVH, labels.png)."""
    for path in options.motion_paths:
        if not Path(path).is_file():
            raise InputError(
                f"BVH file {path} does not exist (or is not a file)", option="motion_paths"
            )
    if options.labels is not None and not Path(options.labels).is_file():
        raise InputError(f"{options.labels} does not exist (or is not a file)", option="labels")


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
