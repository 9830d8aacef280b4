"""The surface room on the real template: maps -> warp -> surface, with known ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_surface_mesh import check_closed, silhouette_iou

from exporter.surface import build_surface
from exporter.surface.parts import RIM_DEPTH_ITERATIONS
from exporter.surface.synthetic import look_camera
from exporter.surface.working import working_frame

template_mod = pytest.importorskip("exporter.body.template")
maps = pytest.importorskip("exporter.maps")
warp = pytest.importorskip("exporter.warp")
adapters = pytest.importorskip("exporter.surface.adapters")


@pytest.fixture(scope="module")
def scene():
    template = template_mod.load_template()
    body = template.shape()
    photo_cam = look_camera((0.0, 0.9, 4.0), (0.0, 0.9, 0.0), 1400, 2000, 3500.0)
    full = maps.render(body.points, template.faces, photo_cam, "front")
    cam = working_frame(full.mask, photo_cam).camera
    vf = maps.render(body.points, template.faces, cam, "front")
    vb = maps.render(body.points, template.faces, cam, "back")
    return template, body, cam, vf, vb


def _sides(scene, mask):
    template, body, _, vf, vb = scene
    wf = warp.warp_part(vf, mask)
    wb = warp.warp_part(vb, mask, reuse=wf)
    f = adapters.side_input(wf, vf, body.skin, template.part_labels)
    b = adapters.side_input(wb, vb, body.skin, template.part_labels)
    return f, b


#: Rim depth modes: the warped template depth (`build_surface`'s default), and the contour
#: with smoothing along the rim (what the part meshes use), with the row relief each keeps
#: of the truth's (the contour costs some: 0.89 through the pelvis and the waist, measured).
RIM_MODES = {
    "template": ({}, 0.93),
    "contour": ({"anchor_contour": True, "rim_depth_iterations": RIM_DEPTH_ITERATIONS}, 0.87),
}


@pytest.mark.parametrize("mode", list(RIM_MODES))
def test_template_ground_truth(scene, mode, record_property):
    """Known pose/shape/camera, no clothing: front surface within 1.5 cm, not flatter."""
    template, _, cam, vf, _ = scene
    front, back = _sides(scene, vf.mask)
    kw, relief = RIM_MODES[mode]
    m = build_surface(front, back, cam, **kw)
    check_closed(m.points, m.faces)
    iou = silhouette_iou(m.points, m.faces, cam, vf.mask)
    # Front vertices against the true template depth along their pixel ray.
    fv = m.vertex_side == 0
    px = np.floor(m.pixel[fv]).astype(int)
    truth = vf.depth[px[:, 1], px[:, 0]]
    ok = np.isfinite(truth)
    dist = np.abs(cam.depth(m.points[fv][ok].astype(np.float64)) - truth[ok])
    record_property("iou", iou)
    record_property("front_depth_error_mm_mean", float(dist.mean() * 1000))
    assert iou >= 0.97
    assert dist.mean() < 0.015
    # Not flatter than the truth: depth range through the torso and the head rows.
    for name in ("head", "neck_01", "spine_03", "spine_01", "pelvis"):
        r = int(cam.project(scene[1].heads[template.joint_index(name)][None])[0, 1])
        got = m.front_depth[r][np.isfinite(m.front_depth[r])]
        true = vf.depth[r][vf.mask[r]]
        ratio = float(np.ptp(got) / np.ptp(true))
        record_property(f"depth_range_ratio_{name}", ratio)
        assert ratio > relief, (name, ratio)
    # Labels and skin came across.
    assert (m.part_labels >= 0).all()
    assert np.allclose(m.skin.weights.sum(1), 1.0, atol=1e-6)


def test_clothed_silhouette_is_matched_and_not_flat(scene, record_property):
    """A silhouette wider than the body (clothes): mesh matches it, depth is not squashed."""
    _, _, cam, vf, _ = scene
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (17, 17))
    mask = cv2.dilate(vf.mask.astype(np.uint8), k) > 0
    front, back = _sides(scene, mask)
    m = build_surface(front, back, cam)
    check_closed(m.points, m.faces)
    iou = silhouette_iou(m.points, m.faces, cam, mask)
    record_property("iou", iou)
    assert iou >= 0.97
    flat = build_surface(front, back, cam, integrate=False, triangles=5000)
    thick = np.nanmax(m.back_depth - m.front_depth)
    thin = np.nanmax(flat.back_depth - flat.front_depth)
    assert thick >= thin
