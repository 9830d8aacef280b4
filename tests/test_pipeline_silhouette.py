"""Silhouette IoU of the reconstructed bind-pose mesh against the input mask, seen through the
fitted `PhotoCamera` at full resolution: at least 0.97 on the shipped sample and on every photo
and drawing of tests/data (shipped annotations and masks where present, else the photo
room's detector).

The mesh is the reconstruction's (`exporter.pipeline.reconstruct` with the photo, so arms in
front of the body take the occlusion path, and the head pose correction runs), taken from the
session's shared build of the item (tests/built.py); for the item `build` refuses, only the
geometry path runs (analyze, fit, reconstruct). Each item prints
its IoU at full and at working resolution; the last test prints them all as one table
(`pytest -n 0 -s` shows them; they also go to the JUnit XML as properties).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from built import built, per_item
from testdata import items

from exporter.body.checks import check_fit_matches_mask
from exporter.body.fit import fit_body
from exporter.body.template import load_template
from exporter.errors import OperatingRangeError
from exporter.maps.silhouette import silhouette_iou
from exporter.photo.analyze import analyze
from exporter.photo.checks import check_person_mask
from exporter.pipeline import BuildOptions, reconstruct
from exporter.progress import Progress

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
ITEMS = {"sample/person": REPO / "samples" / "person"} | {
    f"{p.parent.name}/{p.name}": p for p in items()
}
MIN_IOU = 0.97
RESULTS: dict[str, dict] = {}
#: Items whose feet the picture frame cuts (the man's shoes run into the bottom row): `build`
#: refuses them as outside the operating range; the geometry is still measured here.
FEET_CUT = {"photos/mpii_060754485_man_by_truck"}


def geometry(folder: Path, feet_cut: bool = False):
    ann, mask = folder / "keypoints.json", folder / "mask.png"
    if not feet_cut:  # `build` runs the same analysis, fit and reconstruction, and its checks
        result = built(folder)
        return result.subject, result.fit, result.recon, ann.is_file(), mask.is_file()
    image = next(p for p in sorted(folder.glob("image.*")))
    subject = analyze(
        image, ann if ann.is_file() else None, mask if mask.is_file() else None
    ).subject
    template = load_template()
    with pytest.raises(OperatingRangeError, match="bottom edge"):
        check_person_mask(subject.mask, subject.keypoints)
    fit = fit_body(subject, template)
    check_fit_matches_mask(fit)
    recon = reconstruct(
        subject.mask,
        fit,
        template,
        BuildOptions(),
        Progress(mode="quiet"),
        subject.image,
        keypoints=subject.keypoints,
    )
    return subject, fit, recon, ann.is_file(), mask.is_file()


def test_data_is_there():
    assert len(ITEMS) >= 10, f"expected the sample + 9 items of tests/data, got {list(ITEMS)}"


@pytest.mark.parametrize("name", per_item(ITEMS, ITEMS.get))
def test_silhouette_iou(name, capsys, record_property):
    subject, fit, recon, has_ann, has_mask = geometry(ITEMS[name], name in FEET_CUT)
    s = recon.surface
    full = silhouette_iou(s.points, s.faces, fit.camera, subject.mask)
    work = silhouette_iou(s.points, s.faces, recon.frame.camera, recon.mask)
    fit_iou = fit.residuals.get("silhouette_iou", float("nan"))
    RESULTS[name] = {
        "full": full,
        "work": work,
        "fit": fit_iou,
        "size": f"{subject.mask.shape[1]}x{subject.mask.shape[0]}",
        "inputs": ("annotations" if has_ann else "detector") + (" + mask" if has_mask else ""),
        "parts": "per part" if recon.layout is not None and recon.layout.occluded else "whole",
    }
    record_property("silhouette_iou_full", round(full, 4))
    record_property("silhouette_iou_working", round(work, 4))
    with capsys.disabled():
        line = f"IoU {full:.4f} (working {work:.4f}, template fit {fit_iou:.3f})"
        print(f"\n[silhouette] {name:40s} {line}")
    assert full >= MIN_IOU, f"{name}: IoU {full:.4f} (working resolution {work:.4f})"
    # The head pose correction ran (or said why not) and, when it ran, met the fiducials.
    face = recon.face.report()
    record_property("face_alignment", face)
    assert face["applied"] or face["skipped"]
    if face["applied"]:
        assert max(face["after_px"]) < 0.05, face


def test_table(capsys):
    """All IoUs of this process in one table (runs last in this module; under xdist the items
    run on other workers, so the whole table needs `-n 0`)."""
    if not RESULTS:
        pytest.skip("no silhouette results in this process (run the whole module with -n 0)")
    with capsys.disabled():
        print("\n\nsilhouette IoU of the bind-pose mesh through PhotoCamera vs. the input mask")
        print(f"{'item':42s} {'size':>9s} {'full':>7s} {'working':>8s} {'fit':>6s}  body  inputs")
        for k, r in RESULTS.items():
            print(
                f"{k:42s} {r['size']:>9s} {r['full']:7.4f} {r['work']:8.4f} {r['fit']:6.3f}  "
                f"{r['parts']:5s} {r['inputs']}"
            )
        print(f"minimum {min(r['full'] for r in RESULTS.values()):.4f} (bound {MIN_IOU})")
