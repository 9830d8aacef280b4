"""Occlusion room units: α-expansion against brute force, GMM, outline completion pieces."""

from __future__ import annotations

import itertools

import numpy as np

from exporter.occlusion.arm_roots import lead_to_root
from exporter.occlusion.completion import (
    complete_outline,
    complete_region,
    occluded_runs,
    similarity_onto,
)
from exporter.occlusion.gmm import fit_gmm
from exporter.occlusion.labels import grabcut_beta, initial_labels, refine_labels
from exporter.occlusion.mrf import alpha_expansion, grid_edges, potts_energy


def test_grid_edges_are_the_8_neighbourhood():
    p, _, length = grid_edges(np.ones((3, 3), bool))
    assert len(p) == 20  # 6 horizontal + 6 vertical + 8 diagonal
    assert np.isclose(length.max(), np.sqrt(2)) and length.min() == 1.0


def test_alpha_expansion_matches_brute_force_on_small_grids():
    rng = np.random.default_rng(3)
    p, q, _ = grid_edges(np.ones((3, 3), bool))
    for _ in range(3):
        unary = rng.random((9, 3)) * 3
        w = rng.random(len(p)) * 1.5
        lab = alpha_expansion(unary, p, q, w)
        best = min(
            potts_energy(unary, p, q, w, np.array(c)) for c in itertools.product(range(3), repeat=9)
        )
        # α-expansion is within a factor 2 of the optimum for Potts; on these it is exact.
        assert potts_energy(unary, p, q, w, lab) <= best + 1e-9


def test_alpha_expansion_smooths_noise_and_respects_forbidden_labels():
    mask = np.ones((20, 20), bool)
    p, q, _ = grid_edges(mask)
    truth = np.zeros((20, 20), int)
    truth[:, 10:] = 1
    rng = np.random.default_rng(0)
    noisy = np.where(rng.random((20, 20)) < 0.2, 1 - truth, truth).ravel()
    unary = np.stack([(noisy != 0) * 1.0, (noisy != 1) * 1.0, np.full(400, np.inf)], 1)
    lab = alpha_expansion(unary, p, q, np.full(len(p), 0.6), init=noisy)
    assert (lab == truth.ravel()).mean() > 0.97
    assert not (lab == 2).any()


def test_initial_labels_follow_the_template_shape():
    mask = np.zeros((40, 40), bool)
    mask[5:35, 5:35] = True
    template = np.full((40, 40), -1, np.int16)
    template[4:36, 4:20] = 0
    template[4:36, 20:36] = 1
    lab = initial_labels(mask, template, 2, reference_px=None)
    assert (lab[mask][:, None] >= 0).all()
    assert (lab[5:35, 5:18] == 0).all() and (lab[5:35, 22:35] == 1).all()
    assert (lab[~mask] == -1).all()


def test_gmm_separates_colour_clusters():
    rng = np.random.default_rng(1)
    red = rng.normal([200, 30, 30], 6, (2000, 3))
    green = rng.normal([30, 200, 30], 6, (2000, 3))
    g = fit_gmm(np.r_[red, green], components=3)
    assert g.log_density(red[:50]).min() > g.log_density(np.array([[30.0, 30.0, 200.0]]))[0] + 50
    assert np.isclose(g.weights.sum(), 1.0)


def test_refinement_moves_a_label_edge_onto_the_colour_edge():
    h, w = 40, 60
    img = np.zeros((h, w, 3))
    img[:, :30] = [200, 40, 40]
    img[:, 30:] = [40, 40, 200]
    img += np.random.default_rng(2).normal(0, 5, img.shape)
    mask = np.ones((h, w), bool)
    init = np.zeros((h, w), np.int16)
    init[:, 24:] = 1  # label edge 6 px off the colour edge
    occ = np.zeros((h, w), bool)
    occ[:, 15:40] = True
    assert grabcut_beta(img, occ) > 0
    lab = refine_labels(img, mask, init, occ)
    assert (lab[:, :30] == 0).mean() > 0.98 and (lab[:, 30:] == 1).mean() > 0.98


def test_runs_and_similarity():
    inside = np.array([1, 1, 0, 0, 1, 1, 1, 0, 1], bool)
    assert occluded_runs(inside) == [(4, 6), (8, 1)]
    assert occluded_runs(np.zeros(4, bool)) == []
    src = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    out = similarity_onto(src, np.array([10.0, 10.0]), np.array([10.0, 14.0]))
    assert np.allclose(out[0], [10, 10]) and np.allclose(out[-1], [10, 14])
    assert np.isclose(np.linalg.norm(out[1] - out[0]), 2 * np.sqrt(2))  # scaled by 2


def test_completion_restores_a_covered_rectangle():
    # B: a rectangle with a bite taken out of its side by an "arm"; the template is the
    # whole rectangle, slightly shifted; O covers the bite.
    shape = (80, 80)
    full = np.zeros(shape, bool)
    full[10:70, 20:60] = True
    arm = np.zeros(shape, bool)
    arm[35:45, 45:80] = True
    region = full & ~arm
    template = np.zeros(shape, bool)
    template[11:71, 21:61] = True
    occ = np.zeros(shape, bool)
    occ[30:50, 40:64] = True
    sil = full | arm
    done, outlines, curves = complete_region(region, occ, template, sil)
    assert curves and len(outlines) == 1
    assert (done & full).sum() / (done | full).sum() > 0.97
    assert (done[35:45, 45:58]).all()
    poly, _ = complete_outline(
        outlines[0], outlines[0], np.arange(len(outlines[0])), np.zeros(len(outlines[0]), bool)
    )
    assert len(poly) == len(outlines[0])


def test_split_part_drops_pieces_too_thin_to_mesh():
    from exporter.occlusion.layout import Part, split_part

    mask = np.zeros((80, 80), bool)
    mask[5:45, 5:45] = True  # the arm: 1600 px
    mask[55:61, 5:45] = True  # a second, meshable piece of 240 px
    mask[70, 5:75] = True  # a one-pixel sliver of 70 px (3.5 %): nothing to mesh
    pieces = split_part(Part("arm_l", mask, (2,)))
    assert [p.name for p in pieces] == ["arm_l", "arm_l.2"]
    assert pieces[1].mask.sum() == 240


def test_thin_pieces_are_the_strips_beside_the_body_not_a_hand():
    from exporter.occlusion.layout import thin_pieces

    body = np.zeros((80, 80), bool)
    body[30:70, 30:70] = True
    strip, hand, away = (np.zeros_like(body) for _ in range(3))
    strip[30:70, 26:30] = True  # a 4 px strip along the body's side (radius 2): a stroke
    hand[40:56, 70:78] = True  # a 16 x 8 hand beside the body (radius 4)
    away[75:79, 5:20] = True  # a strip away from the body: stays with the arm
    pieces = [strip, hand, away]
    np.testing.assert_array_equal(thin_pieces(pieces, 3.0, body), strip)
    np.testing.assert_array_equal(thin_pieces(pieces, 5.0, body), strip | hand)


def _arm_beside_torso():
    """A torso block with an arm strip on its right whose label covers only its lower half."""
    labels = np.full((40, 40), -1, np.int16)
    labels[5:35, 5:30] = 0  # torso
    labels[20:35, 30:35] = 2  # arm_l, the upper half (rows 5-19) lost to the torso
    labels[5:20, 30:35] = 0
    silhouette = np.zeros((40, 40), bool)
    silhouette[5:35, 29:35] = True  # the template's arm, a little wider
    root = np.zeros((40, 40), bool)
    root[5, 29:35] = True  # its seam with the torso at the shoulder
    return labels, silhouette, root


def test_an_arm_short_of_its_shoulder_is_led_up_to_it():
    labels, silhouette, root = _arm_beside_torso()
    out = lead_to_root(labels, 2, silhouette, root)
    assert (out[5:20, 30:35] == 2).all() and (out[20:35, 30:35] == 2).all()
    assert (out[:, :29] == labels[:, :29]).all()  # nothing outside the template's arm
    assert (out[20:35, 29] == 0).all()  # beside the arm's own piece the torso stays
    # an arm reaching its root, a user's pixel, an arm with no path to its root: unchanged
    assert (lead_to_root(out, 2, silhouette, root) == out).all()
    keep = np.zeros((40, 40), bool)
    keep[10, 30:35] = True
    assert (lead_to_root(labels, 2, silhouette, root, keep)[10, 30:35] == 0).all()
    apart = silhouette.copy()
    apart[19] = False
    assert (lead_to_root(labels, 2, apart, root) == labels).all()


def test_stray_islands_join_what_surrounds_them():
    from exporter.occlusion.layout import stray_islands

    labels = np.full((80, 80), -1, np.int16)
    labels[10:70, 10:50] = 0  # torso
    labels[10:40, 50:60] = 2  # arm_l, at the shoulder
    labels[42:60, 20:40] = 3  # arm_r's hand across the torso
    labels[45:57, 28:38] = 2  # arm_l's hand over it, apart from arm_l: an island
    labels[62:66, 20:40] = 2  # a strip of arm_l below it: stays (`thin_pieces`)
    out = stray_islands(labels, (2, 3), 3.0, labels == 0)
    want = labels.copy()
    want[45:57, 28:38] = 3  # most of its border is arm_r
    np.testing.assert_array_equal(out, want)
    given = np.zeros(labels.shape, bool)
    given[50, 33] = True  # the user painted it: it stays
    np.testing.assert_array_equal(stray_islands(labels, (2, 3), 3.0, labels == 0, given), labels)
