"""Texture of a body part hidden behind another (the paper's occluded regions, Sec. 4.3).

The synthetic scene of `tools/bench_occlusion.py`: the right forearm crosses the torso, every
part has its own colour. The occlusion stage rebuilds the arm as its own part mesh, so the
torso's front continues behind the arm; the photo shows the arm there, and the torso's
texture must not: with the arm mesh taken away, the torso behind it shows torso colours
(what an animation shows once the arm swings away).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from bench_occlusion import PART_COLOURS, crossed_forearm_scene

from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.occlusion import body_layout
from exporter.surface import reconstruct_parts
from exporter.texture import texture_mesh
from exporter.texture.metrics import render_unlit

ARM_R, TORSO = PART_INDEX["arm_r"], PART_INDEX["torso"]


class _Options:
    triangles = 12_000
    max_influences = 4


@pytest.fixture(scope="module")
def textured():
    s = crossed_forearm_scene()
    t = load_template()
    layout = body_layout(s.image, s.mask, s.front, t.part_labels)
    mesh = reconstruct_parts(
        layout,
        s.front,
        s.back,
        s.fit_points,
        t.faces,
        t.part_labels,
        s.camera,
        s.skin,
        t.names,
        _Options,
    ).mesh
    return s, texture_mesh(mesh, s.image, s.mask, s.camera, s.camera, size=1024)


def test_the_body_behind_the_arm_is_not_arm_coloured(textured):
    s, tx = textured
    m = tx.mesh
    owner = tx.sides.face_owner  # part mesh of each face (the split mesh keeps face order)
    assert owner is not None and owner.max() >= 1, "the forearm should be its own part mesh"
    assert tx.sides.hidden is not None
    # The part mesh holding most torso faces is the body; draw it alone.
    labels = np.asarray(m.part_labels)[m.faces[:, 0]]
    body = np.bincount(owner[labels == TORSO]).argmax()
    keep = owner == body
    image, seen = render_unlit(
        m.points, m.faces[keep], m.uvs, tx.material.base_color_texture, s.camera
    )
    behind = seen & s.truth_body & (s.truth_labels == ARM_R)  # torso pixels the arm covers
    assert behind.sum() > 200
    px = image[behind].astype(np.float64)
    to_torso = np.linalg.norm(px - PART_COLOURS[TORSO], axis=1)
    to_arm = np.linalg.norm(px - PART_COLOURS[ARM_R], axis=1)
    share = float((to_torso < to_arm).mean())
    print(f"torso behind the arm: {share:.1%} of {int(behind.sum())} pixels torso-coloured")
    # Measured 0.82 (the rest: the body's rim tucked under the upper arm and the hand);
    # 0.015 when the hidden region reads the photo, as it did before.
    assert share > 0.75


def test_mirrored_back_does_not_repeat_the_arm_on_the_body():
    """The same scene built as one part (no occlusion handling: the forearm is part of the
    body's height field). The back mirrors the front, but not where the front shows the arm
    and the back behind it is the torso: there the back is the torso's own colours."""
    from exporter.surface import build_surface
    from exporter.surface.adapters import side_input
    from exporter.warp import warp_part

    s = crossed_forearm_scene()
    t = load_template()
    wf = warp_part(s.front, s.mask)
    wb = warp_part(s.back, s.mask, reuse=wf)
    mesh = build_surface(
        side_input(wf, s.front, s.skin, t.part_labels, 4),
        side_input(wb, s.back, s.skin, t.part_labels, 4),
        s.camera,
        triangles=12_000,
    )
    tx = texture_mesh(mesh, s.image, s.mask, s.camera, s.camera, size=512)
    assert tx.sides.hidden is None  # one part mesh
    over = s.truth_body & (s.truth_labels == ARM_R)  # the forearm over the torso
    inner = over & (np.abs(np.gradient(over.astype(float))[0]) == 0)  # off its outline
    px = tx.sides.back[inner].astype(np.float64)
    to_torso = np.linalg.norm(px - PART_COLOURS[TORSO], axis=1)
    to_arm = np.linalg.norm(px - PART_COLOURS[ARM_R], axis=1)
    share = float((to_torso < to_arm).mean())
    print(f"back behind the forearm: {share:.1%} of {int(inner.sum())} pixels torso-coloured")
    assert inner.sum() > 200
    assert share > 0.8  # measured 0.87 (0.29 with sources up to the label border)
