"""The face-depth prior's weight on the template: 1 over the face, no step anywhere."""

from __future__ import annotations

import numpy as np

from exporter.body.fit_landmarks import INDEX, template_landmarks
from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.geometry import edge_face_pairs
from exporter.surface.face_prior import FACE_INNER, FACE_OUTER, NECK_FADE, face_weights


def test_face_weight_is_one_on_the_face_and_fades_to_zero_off_the_head():
    template = load_template()
    body = template.shape()
    labels = template.part_labels
    w = face_weights(body.points, labels)
    vertex = template_landmarks().vertex
    assert np.all(w[vertex[[INDEX[n] for n in ("nose", "left_eye", "right_eye")]]] == 1.0)
    assert np.all(w[labels != PART_INDEX["head"]] == 0.0)
    assert np.count_nonzero((w > 0.0) & (w < 1.0)) > 100  # a fade, not a cut
    # no step: along every mesh edge, also at the neck, the weight changes no faster than the
    # two smoothsteps allow (slope 1.5 over each fade's width)
    eyes = body.points[vertex[[INDEX["left_eye"], INDEX["right_eye"]]]]
    eye_distance = np.linalg.norm(eyes[0] - eyes[1])
    slope = 1.5 / (FACE_OUTER - FACE_INNER) + 1.5 / NECK_FADE
    edges, _ = edge_face_pairs(np.asarray(template.faces))
    length = np.linalg.norm(np.diff(body.points[edges], axis=1)[:, 0], axis=1) / eye_distance
    assert np.all(np.abs(np.diff(w[edges], axis=1))[:, 0] <= slope * length + 1e-9)
