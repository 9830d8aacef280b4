"""Photo analysis: a photo (plus optional user annotations / mask) becomes a `Subject`.

Order of evidence, most trusted first: a user's mask file, a meaningful alpha channel, the
detector's mask refined by GrabCut; a user's annotation file replaces detected keypoints.
Detection runs on a downscaled copy (longest side `ANALYSIS_SIZE`); results are brought back
to the photo's resolution (or, with `work_side`, to the build's copy of the photo; the photo
itself is kept untouched for texturing).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exporter.errors import OperatingRangeError, UsageError
from exporter.photo import keypoints as kpt
from exporter.photo import mask as mk
from exporter.photo.annotations import Annotations, read_annotations
from exporter.photo.checks import check_operating_range
from exporter.photo.detect import PersonCandidate, PoseBackend, default_backend
from exporter.photo.image import (
    ANALYSIS_SIZE,
    Photo,
    analysis_scale,
    downscaled,
    meaningful_alpha,
    read_mask,
    read_photo,
    resize,
    shrunk_mask,
)
from exporter.photo.subject import Subject

SIMILAR_PEOPLE = 0.8  # a runner-up scoring this close to the best makes the choice ambiguous
MATCH_TOLERANCE = 0.15  # detected vs annotated keypoints: mean error in person heights


@dataclass(frozen=True)
class Analysis:
    """A `Subject` and how it was found."""

    subject: Subject
    people: int  # how many people the detector saw (0 when detection was not needed)
    chosen: int | None  # which of them (1 = leftmost), None when none was used
    keypoint_source: str
    mask_source: str


def _centrality(c: PersonCandidate, width: int) -> float:
    return 1.0 - 0.5 * abs(c.centre[0] - width / 2) / (width / 2)


def _keypoint_error(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance of the keypoints both have, in units of `b`'s person height."""
    both = (a[:, 2] > 0.3) & (b[:, 2] > 0)
    if both.sum() < 4:
        return np.inf
    d = np.hypot(*(a[both, :2] - b[both, :2]).T).mean()
    return float(d / max(kpt.person_height(b), 1.0))


def choose_person(
    people: list[PersonCandidate],
    width: int,
    person: int | None,
    annotated: np.ndarray | None = None,
) -> tuple[int | None, list[str]]:
    """Index (into `people`, sorted left to right) of the person to analyse, and warnings.

    `person` (1-based, left to right) forces the choice. With annotations the detected person
    matching them is used (or none, if nobody matches). Otherwise the largest, most central
    person wins; two people about equally large and central is an OperatingRangeError.
    """
    n = len(people)
    if person is not None:
        if not 1 <= person <= max(n, 1) or n == 0:
            raise UsageError(
                f"{person}: the detector found {n} {'person' if n == 1 else 'people'}"
                + (f"; choose 1 to {n} (1 = leftmost)" if n else ""),
                option="person",
            )
        return person - 1, []
    if annotated is not None:
        errors = [_keypoint_error(p.keypoints, annotated) for p in people]
        if not errors or min(errors) > MATCH_TOLERANCE:
            return None, []
        return int(np.argmin(errors)), []
    if n == 0:
        return None, []
    scores = np.array([p.area * _centrality(p, width) for p in people])
    best = int(np.argmax(scores))
    if n == 1:
        return best, []
    runner_up = float(np.sort(scores)[-2])
    if runner_up >= SIMILAR_PEOPLE * scores[best]:
        raise OperatingRangeError(
            f"found {n} people of similar size; pass --person N to choose one "
            f"(1 = leftmost, {n} = rightmost)"
        )
    return best, [
        f"found {n} people; analysing the largest, most central one (number {best + 1} "
        f"from the left, of {n}); pass --person N to choose another"
    ]


def analyze_photo(
    photo: Photo,
    annotations: Annotations | None = None,
    mask: np.ndarray | None = None,
    person: int | None = None,
    backend: PoseBackend | None = None,
    max_side: int = ANALYSIS_SIZE,
) -> Analysis:
    """Analyse a decoded photo; see `analyze` for the file-based entry point."""
    w, h = photo.size
    s = analysis_scale((w, h), max_side)
    warnings: list[str] = []
    mask_source = ""
    if mask is None and annotations is not None and annotations.mask_path is not None:
        mask = read_mask(annotations.mask_path, (w, h))
        mask_source = f"mask file {annotations.mask_path.name}"
    elif mask is not None:
        mask_source = "mask file"
    alpha = photo.alpha if mask is None and meaningful_alpha(photo.alpha) else None

    people: list[PersonCandidate] = []
    chosen: int | None = None
    work = None
    need_detection = annotations is None or (mask is None and alpha is None)
    if need_detection:
        work = resize(photo.image, s)
        backend = backend or default_backend()
        people = sorted(backend.detect(work), key=lambda p: p.centre[0])
        annotated = kpt.scaled(annotations.keypoints, s) if annotations is not None else None
        chosen, notes = choose_person(people, work.shape[1], person, annotated)
        warnings += notes
        if chosen is None and annotations is None:
            raise OperatingRangeError(
                "no person found in the photo; Photo Wake-Up needs one whole, fairly frontal "
                "person (for drawings or hard photos, give --annotations and/or --mask)"
            )

    if annotations is not None:
        keypoints = annotations.keypoints.copy()
        keypoint_source = f"annotations ({annotations.layout})"
    else:
        keypoints = kpt.scaled(people[chosen].keypoints, 1.0 / s)
        keypoint_source = getattr(backend, "name", type(backend).__name__)

    if mask is not None:
        final = np.asarray(mask, bool)
    elif alpha is not None:
        final = mk.clean(alpha >= 0.5, keypoints)
        mask_source = "alpha channel"
    else:
        kp_work = kpt.scaled(keypoints, s)
        if chosen is not None:
            cand = people[chosen]
            refined = mk.grabcut_refine(work, cand.probability, kp_work)
            refined = mk.clean(refined, kp_work, cand.probability)
            mask_source = f"{getattr(backend, 'name', 'detector')} + GrabCut"
        elif mk.looks_like_paper(work):
            refined = mk.segment_drawing(work, kp_work)
            mask_source = "drawing strokes"
            warnings.append(
                "the detector found no person matching the annotations; the mask was "
                "segmented as a drawing on plain paper (pass --mask if it is wrong)"
            )
        else:
            refined = mk.clean(mk.grabcut_from_skeleton(work, kp_work), kp_work)
            mask_source = "GrabCut from the annotated skeleton"
            warnings.append(
                "the detector found no person matching the annotations; the mask was "
                "cut from the annotated skeleton alone (pass --mask if it is wrong)"
            )
        final = mk.upsample(refined, (w, h))

    keypoints = kpt.estimate_head_top(keypoints, final)
    warnings += check_operating_range(keypoints, final)
    subject = Subject(
        image=photo.image,
        mask=final,
        keypoints=keypoints.astype(np.float32),
        source=f"keypoints: {keypoint_source}; mask: {mask_source}",
        warnings=tuple(warnings),
    )
    return Analysis(
        subject,
        len(people),
        None if chosen is None else chosen + 1,
        keypoint_source,
        mask_source,
    )


def analyze(
    photo: str | Path,
    annotations: str | Path | None = None,
    mask: str | Path | None = None,
    person: int | None = None,
    backend: PoseBackend | None = None,
    max_side: int = ANALYSIS_SIZE,
    work_side: int | None = None,
) -> Analysis:
    """Analyse the photo file `photo`: person mask, keypoints and operating-range warnings.

    `annotations` (any layout `read_annotations` knows) replaces detected keypoints, `mask`
    (white = person) replaces the automatic mask, `person` (1 = leftmost) picks one of
    several people. With `work_side`, a photo longer than that is analysed as a copy
    downscaled to it (`Subject.full_image` keeps the photo). Raises InputError for unreadable
    files, OperatingRangeError when the photo is outside the method's range.
    """
    p = read_photo(photo)
    ann = read_annotations(annotations, p.size, person) if annotations is not None else None
    m = read_mask(mask, p.size) if mask is not None else None
    factor = 1.0 if work_side is None else analysis_scale(p.size, work_side)
    if factor == 1.0:
        return analyze_photo(p, ann, m, person if ann is None else None, backend, max_side)
    full, p = p.image, downscaled(p, factor)
    if ann is not None:
        ann = dataclasses.replace(ann, keypoints=kpt.scaled(ann.keypoints, factor))
    m = None if m is None else shrunk_mask(m, factor)
    found = analyze_photo(p, ann, m, person if ann is None else None, backend, max_side)
    subject = dataclasses.replace(found.subject, full_image=full, full_scale=factor)
    return dataclasses.replace(found, subject=subject)
