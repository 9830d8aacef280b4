"""The geometry path on synthetic ground truth: the template itself, posed and shaped, rendered
through a known camera with no clothing inflation (`tools/make_synthetic.py`).

The reconstruction gets the true shape, pose and camera as its `BodyFit`, so what is measured
is maps → warp → surface as joined by `exporter.pipeline.reconstruct`: the front surface lies
within 1.5 cm (mean) of the true body, and the integrated depth is not flatter than the truth
through the head and torso (the paper's Fig. 3 argument).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from exporter.body.fit import BodyFit
from exporter.body.macros import ShapeParams
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.maps import label_map, render
from exporter.maps.silhouette import silhouette_iou
from exporter.pipeline import BuildOptions, reconstruct
from exporter.progress import Progress

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import make_synthetic as ms

pytestmark = pytest.mark.slow
MAX_MEAN_M = 0.015
#: "Not flatter": the integrated depth range along a row may lose at most this fraction of the
#: true range (pixel quantisation of the rim and boundary smoothing), the surface room's bound.
MIN_RANGE_RATIO = 0.93
CASES = {
    "natural": ShapeParams(),
    "walk": ShapeParams(gender=0.8, weight=0.65, height=0.6),
    "arms_raised": ShapeParams(gender=0.2, age=0.4, muscle=0.4),
}


def dense_surface_samples(points: np.ndarray, faces: np.ndarray, per_face: int = 10):
    """Points on every triangle (a fixed barycentric pattern plus the vertices)."""
    rng = np.random.default_rng(0)
    b = rng.dirichlet(np.ones(3), size=per_face)
    tri = points[faces]  # (F, 3, 3)
    return np.vstack([np.einsum("sk,fkd->fsd", b, tri).reshape(-1, 3), points])


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    template = load_template()
    s = ms.synthetic(request.param, CASES[request.param], size=(768, 1152))
    recon = reconstruct(s.mask, ms.true_fit(s), template, BuildOptions(), Progress(mode="quiet"))
    return request.param, s, template, recon


def test_front_surface_distance(case, capsys, record_property):
    name, s, template, recon = case
    m = recon.surface
    front = np.asarray(m.points[m.vertex_side == 0], np.float64)
    tree = cKDTree(dense_surface_samples(np.asarray(s.points, np.float64), template.faces))
    dist, _ = tree.query(front)
    iou = silhouette_iou(m.points, m.faces, s.camera, s.mask)
    record_property("front_distance_mm_mean", round(float(dist.mean() * 1000), 2))
    with capsys.disabled():
        print(
            f"\n[synthetic {name}] front surface to truth: mean {dist.mean() * 1000:.1f} mm, "
            f"median {np.median(dist) * 1000:.1f} mm, 95% {np.percentile(dist, 95) * 1000:.1f} "
            f"mm ({len(front)} front vertices); silhouette IoU {iou:.4f}"
        )
    assert iou >= 0.97
    assert dist.mean() < MAX_MEAN_M


def depth_range_ratio(s, template, recon, part: str) -> float:
    """Depth range along every image row through `part` (pixels the true template labels so,
    both depth maps defined, off the rim), averaged over the rows: ours / the truth's."""
    cam = recon.frame.camera
    truth = render(s.points, template.faces, cam, side="front")
    labels = label_map(truth, template.part_labels)
    got = recon.surface.front_depth
    inner = cv2.erode(recon.surface.domain.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    core = (labels == PART_INDEX[part]) & np.isfinite(got) & inner
    rows = np.flatnonzero(core.sum(axis=1) >= 5)
    ours = np.mean([np.ptp(got[r, core[r]]) for r in rows])
    true = np.mean([np.ptp(truth.depth[r, core[r]]) for r in rows])
    return float(ours / true)


def test_torso_depth_not_flatter_than_truth(case, capsys):
    name, s, template, recon = case
    ratio = depth_range_ratio(s, template, recon, "torso")
    with capsys.disabled():
        print(f"\n[synthetic {name}] torso depth range per row, ours / truth: {ratio:.3f}")
    assert ratio >= MIN_RANGE_RATIO


def test_head_depth_not_flatter_than_truth(case, capsys):
    name, s, template, recon = case
    ratio = depth_range_ratio(s, template, recon, "head")
    with capsys.disabled():
        print(f"\n[synthetic {name}] head depth range per row, ours / truth: {ratio:.3f}")
    assert ratio >= MIN_RANGE_RATIO


def nose_tip_error_px(recon, keypoints: np.ndarray) -> float:
    """Pixel distance from the photo's nose to the frontmost point of the integrated front
    depth within 12 working pixels of it (the geometry's nose tip in a frontal view)."""
    from exporter.photo.keypoints import KEYPOINT_NAMES

    depth = np.asarray(recon.surface.front_depth, np.float64)
    p = recon.frame.to_working(keypoints[[KEYPOINT_NAMES.index("nose")], :2])[0]
    yy, xx = np.mgrid[: depth.shape[0], : depth.shape[1]]
    near = (np.hypot(xx + 0.5 - p[0], yy + 0.5 - p[1]) < 12) & np.isfinite(depth)
    i, j = np.unravel_index(np.argmin(np.where(near, depth, np.inf)), depth.shape)
    return float(np.hypot(j + 0.5 - p[0], i + 0.5 - p[1]))


@pytest.mark.parametrize("tilt", [(0.2, 0.0, 0.0), (0.0, -0.25, 0.0)], ids=["pitch", "yaw"])
def test_head_pose_correction_puts_the_nose_under_the_photo_nose(tilt, capsys):
    """A fit whose head is turned away from the photo's (by 11-14 degrees): without the
    correction the geometry's nose tip lands 6-11 px from the photo's nose, with it where the
    true pose puts it (0.6 px: the pixel grid)."""
    template = load_template()
    s = ms.synthetic("natural", ShapeParams(), size=(768, 1152))
    pose = dict(ms.POSES["natural"])
    pose["head"] = tilt
    body, rot, world, points = ms.posed(ShapeParams(), pose)
    wrong = BodyFit(
        params=s.params,
        body=body,
        rotations=rot,
        root_translation=np.zeros(3),
        posed_world=world,
        points=points,
        camera=s.camera,
    )
    plain = reconstruct(s.mask, wrong, template, BuildOptions(), Progress(mode="quiet"))
    fixed = reconstruct(
        s.mask, wrong, template, BuildOptions(), Progress(mode="quiet"), keypoints=s.keypoints
    )
    before, after = nose_tip_error_px(plain, s.keypoints), nose_tip_error_px(fixed, s.keypoints)
    report = fixed.face.report()
    with capsys.disabled():
        print(f"\n[head pose {tilt}] nose tip error {before:.2f} px -> {after:.2f} px; {report}")
    assert report["applied"] and max(report["after_px"]) < 0.05
    assert before > 4.0  # the test can fail: the turned head really misplaces the nose
    assert after < 1.5
