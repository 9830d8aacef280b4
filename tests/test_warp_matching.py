"""DP boundary matching: exact against trying every start, monotone, right start on circles."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.warp.matching import match_boundaries


def _brute_force(p, q, kappa):
    """Every start s, plain DP over unwrapped offsets u in [0, n]; returns the best cost."""
    m, n = len(p), len(q)
    d = np.linalg.norm(p[:, None] - q[None], axis=2)
    best = np.inf
    for s in range(n):
        c = np.full(n + 1, np.inf)
        c[0] = d[0, s]
        for i in range(1, m):
            win = np.array([c[max(0, u - kappa) : u + 1].min() for u in range(n + 1)])
            c = win + d[i, (s + np.arange(n + 1)) % n]
        best = min(best, c[n - kappa :].min())
    return best


def _check_valid(phi, m, n, kappa):
    steps = np.diff(np.concatenate([phi, phi[:1]])) % n
    assert np.all(steps <= kappa)
    assert steps.sum() == n  # goes around the template exactly once


@pytest.mark.parametrize("seed", range(5))
def test_exact_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    m, n = rng.integers(14, 26, size=2)
    kappa = int(rng.integers(2, 5))
    t = np.sort(rng.uniform(0, 2 * np.pi, m))
    p = np.c_[np.cos(t), np.sin(t)] * rng.uniform(1, 2)
    t2 = np.sort(rng.uniform(0, 2 * np.pi, n))
    q = np.c_[1.3 * np.cos(t2), np.sin(t2)] + rng.normal(0, 0.2, (n, 2))
    phi, cost = match_boundaries(p, q, kappa)
    assert np.isclose(cost, _brute_force(p, q, kappa), rtol=1e-9)
    assert np.isclose(cost, np.linalg.norm(p - q[phi], axis=1).sum())
    _check_valid(phi, m, n, kappa)


def test_circle_to_shifted_scaled_rotated_circle_finds_the_start():
    n = 300
    t = 2 * np.pi * np.arange(n) / n
    p = np.c_[np.cos(t), np.sin(t)] * 100 + 200
    shift = 77  # q's index 0 sits at p's angle of index 77: the right start is 223 (= -77)
    q = np.c_[np.cos(t + t[shift]), np.sin(t + t[shift])] * 80 + 200  # concentric, smaller
    phi, _ = match_boundaries(p, q, kappa=8)
    _check_valid(phi, n, n, 8)
    assert phi[0] == n - shift
    expected = (np.arange(n) - shift) % n
    assert np.abs((phi - expected + n // 2) % n - n // 2).max() <= 1
    # Different sampling densities: every p maps close to the same angle on q.
    q2 = q[::2] + np.array([6.0, -4.0])  # and off-centre
    phi2, _ = match_boundaries(p, q2, kappa=8)
    _check_valid(phi2, n, n // 2, 8)
    ang_p = np.arctan2(p[:, 1] - 200, p[:, 0] - 200)
    ang_q = np.arctan2(q2[phi2, 1] - 196, q2[phi2, 0] - 206)
    assert np.abs(np.angle(np.exp(1j * (ang_p - ang_q)))).max() < 0.1


def test_kappa_limits_and_errors():
    t = 2 * np.pi * np.arange(40) / 40
    p = np.c_[np.cos(t), np.sin(t)]
    q = np.c_[np.cos(t), np.sin(t)].repeat(4, axis=0)  # 160 points
    with pytest.raises(ValueError):
        match_boundaries(p, q, kappa=3)  # 40 * 3 < 160
    phi, _ = match_boundaries(p, q, kappa=4)
    assert np.all(np.diff(np.concatenate([phi, phi[:1]])) % 160 == 4)
