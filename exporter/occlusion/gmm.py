"""Small full-covariance Gaussian mixtures of pixel colours (EM in numpy), as in GrabCut.

One mixture per body label models the colours of that label's pixels; −log of its density is
the refinement MRF's data term (Photo Wake-Up §4.2). Deterministic: k-means++ seeding from a
fixed generator, a fixed number of EM iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Covariance floor (colour units², 0..255 scale) so flat-coloured regions stay well posed.
REG = 4.0


@dataclass(frozen=True)
class GMM:
    """Mixture weights (K,), means (K, D), covariances (K, D, D)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def log_density(self, x: np.ndarray) -> np.ndarray:
        """(N,) log p(x) under the mixture."""
        return _logsumexp(_component_logp(self, np.asarray(x, np.float64).T))


def _logsumexp(a: np.ndarray) -> np.ndarray:
    """(N,) log Σ_k exp(a[k]) of a (K, N) array."""
    m = a.max(axis=0)
    m = np.where(np.isfinite(m), m, 0.0)
    return m + np.log(np.exp(a - m).sum(axis=0))


def _component_logp(g: GMM, xt: np.ndarray) -> np.ndarray:
    """(K, N) log(w_k N(x | μ_k, Σ_k)) of the samples `xt` (D, N).

    Components along the first axis, samples along the last, so every sum over components
    or colour channels runs along whole sample rows (numpy reduces a short last axis slowly);
    the whitened offsets y_k = L_k⁻¹ (x − μ_k) (Σ_k = L_k L_kᵀ) of every component come from
    one (K·D, D) @ (D, N) product instead of K triangular solves.
    """
    k, d = g.means.shape
    chol = np.linalg.cholesky(g.covariances)  # (K, D, D)
    inv = np.linalg.inv(chol)
    y = inv.reshape(k * d, d) @ xt - np.einsum("kba,ka->kb", inv, g.means).reshape(k * d, 1)
    maha = (y * y).reshape(k, d, -1).sum(axis=1)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return (np.log(g.weights) - 0.5 * (logdet + d * np.log(2 * np.pi)))[:, None] - 0.5 * maha


def _kmeans_pp(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    centres = [x[rng.integers(len(x))]]
    d2 = ((x - centres[0]) ** 2).sum(1)
    for _ in range(1, k):
        total = d2.sum()
        if total <= 0:
            break
        centres.append(x[rng.choice(len(x), p=d2 / total)])
        d2 = np.minimum(d2, ((x - centres[-1]) ** 2).sum(1))
    return np.array(centres)


def fit_gmm(
    x: np.ndarray, components: int = 5, iterations: int = 10, max_samples: int = 20_000
) -> GMM:
    """EM fit of a `components`-Gaussian mixture to samples `x` (N, D) (subsampled, seeded)."""
    x = np.asarray(x, np.float64)
    if len(x) == 0:
        raise ValueError("cannot fit a colour model to no pixels")
    rng = np.random.default_rng(0)
    if len(x) > max_samples:
        x = x[rng.choice(len(x), max_samples, replace=False)]
    d = x.shape[1]
    k = max(1, min(components, len(x) // (d + 1)))
    means = _kmeans_pp(x, k, rng)
    k = len(means)
    eye = np.eye(d) * REG
    cov = (
        np.tile(np.cov(x.T).reshape(d, d) + eye, (k, 1, 1))
        if len(x) > 1
        else np.tile(eye, (k, 1, 1))
    )
    g = GMM(np.full(k, 1.0 / k), means, cov)
    xt = np.ascontiguousarray(x.T)
    for _ in range(iterations):
        logp = _component_logp(g, xt)
        resp = np.exp(logp - _logsumexp(logp))  # (K, N)
        nk = resp.sum(axis=1) + 1e-9
        means = (resp @ x) / nk[:, None]
        cov = np.empty((k, d, d))
        for j in range(k):
            c = xt - means[j][:, None]
            cov[j] = (c * resp[j]) @ c.T / nk[j] + eye
        g = GMM(nk / nk.sum(), means, cov)
    return g
