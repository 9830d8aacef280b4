"""The occlusion stage on the template posed with its right forearm across the torso.

The "photo" is the truth (heavier shape, forearm across the torso, per-part colours with
noise); the "fit" is the default shape with the arm a little off, so the label maps have
work to do. The scene comes from `tools/bench_occlusion.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage as ndi

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from bench_occlusion import crossed_forearm_scene, iou

from exporter.body.parts import PART_INDEX
from exporter.body.template import load_template
from exporter.maps import label_map, render
from exporter.occlusion import body_layout
from exporter.surface import reconstruct_parts

ARM_R = PART_INDEX["arm_r"]
TORSO = PART_INDEX["torso"]
BODY = [PART_INDEX[n] for n in ("torso", "head", "leg_l", "leg_r")]


class _Options:
    triangles = 12_000
    max_influences = 4


@pytest.fixture(scope="module")
def scene():
    return crossed_forearm_scene()


@pytest.fixture(scope="module")
def layout(scene):
    return body_layout(scene.image, scene.mask, scene.front, load_template().part_labels)


@pytest.fixture(scope="module")
def mesh(scene, layout):
    t = load_template()
    return reconstruct_parts(
        layout,
        scene.front,
        scene.back,
        scene.fit_points,
        t.faces,
        t.part_labels,
        scene.camera,
        scene.skin,
        t.names,
        _Options,
    ).mesh


def test_label_maps_match_the_true_part_labels(scene, layout):
    m, o = scene.mask, layout.occlusion
    truth = scene.truth_labels
    acc_init = (layout.initial[m] == truth[m]).mean()
    acc = (layout.labels[m] == truth[m]).mean()
    acc_o_init = (layout.initial[o] == truth[o]).mean()
    acc_o = (layout.labels[o] == truth[o]).mean()
    print(
        f"label accuracy: init {acc_init:.4f} final {acc:.4f}; in O {acc_o_init:.4f} -> {acc_o:.4f}"
    )
    assert acc_init > 0.95
    assert acc > 0.97 and acc >= acc_init
    assert acc_o > 0.95 and acc_o > acc_o_init  # the colour MRF is what fixes O
    assert (layout.labels[~m] == -1).all()


def test_occlusion_mask_covers_the_forearm_over_the_torso(scene, layout):
    # True occlusion boundary: right-arm pixels next to torso pixels, lying inside the true
    # torso silhouette (the arm in front of the body), away from the shoulder.
    truth = scene.truth_labels
    torso_near = ndi.binary_dilation(truth == TORSO, structure=np.ones((3, 3)))
    rows = np.arange(truth.shape[0])[:, None]
    shoulder = np.flatnonzero((truth == ARM_R).any(axis=1))[0] + 40
    edge = (truth == ARM_R) & torso_near & scene.truth_body & (rows > shoulder)
    assert edge.sum() > 50
    covered = layout.occlusion[edge].mean()
    print(f"true forearm/torso boundary px {edge.sum()}, covered by O {covered:.3f}")
    assert covered > 0.9
    assert layout.occlusion.sum() < 0.25 * scene.mask.sum()  # O stays local
    assert layout.occluded


def test_completed_body_covers_the_hidden_torso(scene, layout):
    body = layout.parts[0]
    assert body.name == "body" and set(BODY) <= set(body.labels)
    visible = np.isin(layout.labels, BODY)
    hidden = scene.truth_body & (scene.truth_labels == ARM_R)
    got, before = iou(layout.completed, scene.truth_body), iou(visible, scene.truth_body)
    print(
        f"body IoU: visible {before:.4f} completed {got:.4f}; hidden px covered "
        f"{layout.completed[hidden].mean():.3f}"
    )
    assert got > 0.95 and got > before + 0.02
    assert layout.completed[hidden].mean() > 0.9 and body.mask[hidden].mean() > 0.9
    assert not (body.mask & ~scene.mask).any()
    names = [p.name for p in layout.parts]
    assert "arm_r" in names


def test_assembled_mesh_matches_the_silhouette_with_the_arm_in_front(scene, layout, mesh):
    seen = render(mesh.points.astype(np.float64), mesh.faces, scene.camera)
    sil = iou(seen.mask, scene.mask)
    nearest = label_map(seen, mesh.part_labels)
    over = scene.truth_body & (scene.truth_labels == ARM_R)
    inner = ndi.binary_erosion(over, iterations=2)
    front = (nearest[inner] == ARM_R).mean()
    print(f"mesh silhouette IoU {sil:.4f}; arm nearest over the torso {front:.3f}")
    assert sil >= 0.95
    assert front > 0.9
    n = len(mesh.points)
    assert mesh.skin.indices.shape == (n, 4) and mesh.pixel.shape == (n, 2)
    assert len(mesh.face_side) == len(mesh.faces) and len(mesh.vertex_side) == n
    assert np.allclose(mesh.skin.weights.sum(1), 1.0, atol=1e-5)
    assert mesh.front_depth.shape == scene.mask.shape


def test_no_crossing_arm_keeps_the_single_part_path():
    import bench_occlusion as b

    t = load_template()
    _, _, _, pts = b.posed(
        b.ShapeParams(), {"upperarm_l": (0.0, 0.0, 0.3), "upperarm_r": (0.0, 0.0, -0.3)}
    )
    cam = b.camera_for(pts, 160, 320)
    view = render(pts, t.faces, cam)
    labels = label_map(view, t.part_labels)
    img = np.where((labels >= 0)[..., None], b.PART_COLOURS[np.maximum(labels, 0)], 235)
    lay = body_layout(img.astype(np.uint8), view.mask, view, t.part_labels)
    assert not lay.occluded
    assert len(lay.parts) == 1 and np.array_equal(lay.parts[0].mask, view.mask)
    assert lay.parts[0].labels == tuple(range(6))
    mesh = reconstruct_parts(
        lay,
        view,
        render(pts, t.faces, cam, "back"),
        pts,
        t.faces,
        t.part_labels,
        cam,
        t.shape().skin,
        t.names,
        _Options,
    ).mesh
    seen = render(mesh.points.astype(np.float64), mesh.faces, cam).mask
    assert iou(seen, view.mask) > 0.95


def test_layout_is_deterministic(scene, layout):
    again = body_layout(scene.image, scene.mask, scene.front, load_template().part_labels)
    assert np.array_equal(again.labels, layout.labels)
    assert np.array_equal(again.occlusion, layout.occlusion)
    assert [p.name for p in again.parts] == [p.name for p in layout.parts]
    assert all(
        np.array_equal(a.mask, b.mask) for a, b in zip(again.parts, layout.parts, strict=True)
    )


def test_both_arms_crossed_over_the_chest():
    from make_synthetic import POSES

    truth = dict(POSES["arms_crossed"])
    fit = {k: tuple(0.9 * np.asarray(v)) for k, v in truth.items()}
    s = crossed_forearm_scene(truth_pose=truth, fit_pose=fit)
    lay = body_layout(s.image, s.mask, s.front, load_template().part_labels)
    m, o = s.mask, lay.occlusion
    assert (lay.labels[m] == s.truth_labels[m]).mean() > 0.97
    assert (lay.labels[o] == s.truth_labels[o]).mean() > (
        lay.initial[o] == s.truth_labels[o]
    ).mean()
    assert {p.name for p in lay.parts} >= {"body", "arm_l", "arm_r"}
    assert iou(lay.completed, s.truth_body) > iou(np.isin(lay.labels, BODY), s.truth_body) + 0.05
