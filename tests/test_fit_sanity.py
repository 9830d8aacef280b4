"""Camera and depth sanity of the fit on every photo and drawing of tests/data.

A fit may not explain a drawing's big head and short legs by an extreme camera: the vertical
field of view stays at most 60°, the torso within 20° of the image plane, and the mesh the
pipeline reconstructs from the fit stands upright with a body-like torso depth (a camera
looking down on the template turns the front/back reconstruction into a slanted slab).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testdata import items

from exporter.body.fit import fit_body
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.photo.analyze import analyze

FOLDERS = items()
MAX_FOV_DEG = 60.0
MAX_TILT_DEG = 20.0
#: The reconstructed body's long axis (arms left out) from world up.
MAX_MESH_LEAN_DEG = 20.0
#: Torso depth along the body's forward axis over the torso's width across it, both measured
#: on the reconstructed mesh in the same slices: a person's chest is about 0.6 as deep as it
#: is wide; the drawings' round bodies come out up to about 1.6 deep (the template's depth
#: carried out to a silhouette far wider than any body); a slab seen from above or a
#: paper-thin shell falls below, a body stretched far along the camera's rays above.
DEPTH_RATIO = (0.3, 2.0)


def mesh_lean_deg(points: np.ndarray, labels: np.ndarray) -> float:
    """Angle (degrees) of the first principal axis of the non-arm vertices from world up."""
    keep = ~np.isin(labels, [PART_INDEX["arm_l"], PART_INDEX["arm_r"]])
    p = points[keep] - points[keep].mean(0)
    axis = np.linalg.svd(p, full_matrices=False)[2][0]
    return float(np.degrees(np.arccos(min(1.0, abs(axis[1])))))


def torso_depth_ratio(points: np.ndarray, labels: np.ndarray, fit) -> float:
    """Median over slices between pelvis and neck (along the posed chest's up axis) of the
    torso vertices' depth along the chest's forward axis over their width across it."""
    names = fit.body.names
    w, rest = fit.posed_world, fit.body.rest_world
    chest = names.index("spine_03")
    rel = w[chest, :3, :3] @ rest[chest, :3, :3].T
    up, fwd = rel[:, 1], rel[:, 2]
    pel, neck = w[names.index("pelvis"), :3, 3], w[names.index("neck_01"), :3, 3]
    torso = points[labels == PART_INDEX["torso"]] - pel
    h, x, z = torso @ up, torso @ np.cross(up, fwd), torso @ fwd
    top = float((neck - pel) @ up)
    ratios = []
    for c in np.linspace(0.2, 0.8, 5) * top:
        sel = np.abs(h - c) < 0.03 * top
        if sel.sum() > 10:
            ratios.append(np.ptp(z[sel]) / max(np.ptp(x[sel]), 1e-9))
    return float(np.median(ratios))


@pytest.mark.slow
@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_fit_camera_and_depth_are_plausible(folder: Path, tmp_path, capsys):
    from exporter.maps.silhouette import silhouette_iou
    from exporter.pipeline import BuildOptions, reconstruct
    from exporter.progress import Progress
    from exporter.render import grid, shaded

    image = next(folder.glob("image.*"))
    ann, mask = folder / "keypoints.json", folder / "mask.png"
    subject = analyze(
        image, ann if ann.is_file() else None, mask if mask.is_file() else None
    ).subject
    t = load_template()
    fit = fit_body(subject, t)
    r = fit.residuals
    rec = reconstruct(subject.mask, fit, t, BuildOptions(), Progress(mode="quiet"))
    mesh = rec.surface
    lean = mesh_lean_deg(mesh.points, mesh.part_labels)
    depth = torso_depth_ratio(mesh.points, mesh.part_labels, fit)
    iou = silhouette_iou(mesh.points, mesh.faces, fit.camera, subject.mask)
    out = Path("/tmp/fit_sanity")
    out.mkdir(exist_ok=True)
    import cv2

    views = [shaded(mesh.points, mesh.faces, view=v, size=320) for v in ("front", "side")]
    cv2.imwrite(str(out / f"{folder.name}.png"), grid(views, 2)[..., ::-1])
    with capsys.disabled():
        print(
            f"\n[fit sanity {folder.name}] FOV {r['camera_fov_deg']:.1f} deg, camera pitch "
            f"{r['camera_pitch_deg']:.1f}, body tilt {r['body_tilt_deg']:.1f}, lean "
            f"{r['body_lean_deg']:.1f}; keypoint error {r['mean_percent_height']:.2f} %; mesh "
            f"lean {lean:.1f} deg, torso depth {depth:.2f} x its width, mesh IoU {iou:.3f}"
        )
    assert r["camera_fov_deg"] <= MAX_FOV_DEG
    assert r["body_tilt_deg"] <= MAX_TILT_DEG
    assert lean <= MAX_MESH_LEAN_DEG
    assert DEPTH_RATIO[0] <= depth <= DEPTH_RATIO[1]
