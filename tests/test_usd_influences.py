"""Influence limiting: top-k by weight, sorted, rows summing to 1 in float32."""

from __future__ import annotations

import numpy as np

from exporter.character import Skin
from exporter.usd.skel import limit_influences


def test_top_k_sorted_normalised():
    rng = np.random.default_rng(0)
    w = rng.random((500, 8)).astype(np.float32)
    idx = np.stack([rng.permutation(20)[:8] for _ in range(500)]).astype(np.int32)
    out_idx, out_w = limit_influences(Skin(idx, w), 4)
    assert out_idx.shape == out_w.shape == (500, 4)
    assert out_w.dtype == np.float32 and out_idx.dtype == np.int32
    assert np.all(np.diff(out_w, axis=1) <= 0)
    assert np.abs(out_w.sum(axis=1, dtype=np.float32) - 1).max() <= 2e-7
    # the kept joints are the four heaviest, with their relative weights
    order = np.argsort(-w, axis=1)[:, :4]
    np.testing.assert_array_equal(out_idx, np.take_along_axis(idx, order, 1))
    top = np.take_along_axis(w, order, 1).astype(np.float64)
    np.testing.assert_allclose(out_w, top / top.sum(1, keepdims=True), rtol=1e-6)


def test_unused_columns_dropped_and_zero_slots_point_at_joint_zero():
    idx = np.array([[3, 5, 7, 9], [2, 4, 6, 8]], np.int32)
    w = np.array([[0.5, 0.5, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]], np.float32)
    out_idx, out_w = limit_influences(Skin(idx, w), 8)
    np.testing.assert_array_equal(out_idx, [[3, 5], [2, 0]])
    np.testing.assert_array_equal(out_w, [[0.5, 0.5], [1.0, 0.0]])


def test_exact_ties_stay_sorted_after_float32_rounding():
    w = np.full((3, 3), 1 / 3, np.float32)
    idx = np.array([[0, 1, 2]] * 3, np.int32)
    _, out_w = limit_influences(Skin(idx, w), 4)
    assert np.all(np.diff(out_w, axis=1) <= 0)
    assert np.abs(out_w.sum(axis=1, dtype=np.float32) - 1).max() <= 1.2e-7
