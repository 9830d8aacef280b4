"""The template with closed eyes: a closed surface whose front view sees the lids, not the
sockets 3 cm behind them."""

from __future__ import annotations

import numpy as np

from exporter.body.eyes import closed_template_faces, template_eye_caps
from exporter.body.fit_landmarks import template_landmarks
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize
from exporter.photo.keypoints import INDEX


def _edge_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, once = np.unique(directed, axis=0, return_counts=True)
    _, twice = np.unique(np.sort(directed, 1), axis=0, return_counts=True)
    return once, twice


def test_closed_eyes_keep_a_closed_consistently_oriented_surface():
    template = load_template()
    closed = closed_template_faces()
    once, twice = _edge_counts(closed)
    assert np.all(once == 1) and np.all(twice == 2)
    removed = np.setdiff1d(np.unique(template.faces), np.unique(closed))
    assert len(removed) > 100  # the sockets' inner vertices
    assert np.all(template.part_labels[removed] == PART_INDEX["head"])
    left = template.shape().points[removed, 0] > 0
    assert left.sum() == (~left).sum()  # one socket per eye, mirror images


def test_front_view_sees_the_lids_not_the_sockets():
    template = load_template()
    points = template.shape().points
    eyes = template_landmarks().vertex[[INDEX["left_eye"], INDEX["right_eye"]]]
    pose = np.eye(4)
    pose[:3, 3] = [0.0, points[eyes, 1].mean(), 3.0]
    camera = PhotoCamera(400, 400, 4000.0, (200.0, 200.0), pose)
    px = np.floor(camera.project(points[eyes])).astype(int)
    # The eye points lie on the lower lids' margins: 3 mm above them is the lid opening.
    rows, cols = px[:, 1] - 4, px[:, 0]
    lid = camera.depth(points[eyes])
    for faces, behind in ((template.faces, (0.02, 0.05)), (closed_template_faces(), (0, 0.005))):
        depth = rasterize(points, faces, camera).depth[rows, cols]
        assert np.all((depth - lid > behind[0]) & (depth - lid < behind[1]))


def test_shipped_caps_are_those_found_on_the_template():
    """The sockets and caps in the template data are what `template_eye_caps` finds now."""
    template = load_template()
    sockets, caps = template_eye_caps(template)
    assert sockets.tobytes() == template.eye_sockets.tobytes()
    assert caps.tobytes() == template.eye_caps.tobytes()
    assert len(sockets) == 2 * 657 and len(caps) == 2 * 29  # tools/BENCHMARKS.md
