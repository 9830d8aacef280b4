"""Body label maps (Photo Wake-Up §4.2): the initial MRF L_init and its colour refinement L.

Labels are the template part indices of `exporter.body.parts.PART_NAMES`; -1 outside S.

* `initial_labels`: U(ℓ, p) = distance from p to the nearest template pixel labelled ℓ
  (one Euclidean distance transform per label of L_SMPL), Potts V with γ = 16 over the
  8-neighbourhood inside S, α-expansion.
* `refine_labels`: inside the occlusion mask O only, U(ℓ, p) = −log GMM_ℓ(I(p)) and
  V = γ · [ℓ_p ≠ ℓ_q] / ‖p − q‖ · exp(−β‖I(p) − I(q)‖²) with γ = 8 and GrabCut's
  β = (2⟨‖ΔI‖²⟩)^−1 over the neighbour pairs in O; iterated α-expansion, re-fitting the
  per-label GMMs to the latest labelling, starting from L_init. Pixels outside O keep their
  label and enter as fixed neighbours.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi

from exporter.occlusion.gmm import fit_gmm
from exporter.occlusion.mrf import alpha_expansion, grid_edges

GAMMA_INIT = 16.0
GAMMA_REFINE = 8.0
#: The unary distances are measured in pixels of a photo where the person is this tall, so
#: the balance between U (grows with resolution) and γ (does not) is the same at any
#: working resolution; the paper works on full photos, where people are ~1000 px tall.
REFERENCE_PERSON_PX = 1024.0


def initial_labels(
    mask: np.ndarray,
    template_labels: np.ndarray,
    n_labels: int,
    gamma: float = GAMMA_INIT,
    reference_px: float | None = REFERENCE_PERSON_PX,
) -> np.ndarray:
    """L_init (H, W) int16 over `mask` from the template label map L_SMPL (-1 = empty).

    Distances are rescaled to a person `reference_px` tall (None: raw working pixels).
    """
    mask = np.asarray(mask, bool)
    template_labels = np.asarray(template_labels)
    if not mask.any():
        raise ValueError("empty person mask: nothing to label")
    rows, cols = np.nonzero(mask)
    scale = 1.0 if reference_px is None else reference_px / (rows.max() - rows.min() + 1)
    unary = np.full((len(rows), n_labels), np.inf)
    for lab in range(n_labels):
        present = template_labels == lab
        if present.any():
            unary[:, lab] = scale * ndi.distance_transform_edt(~present)[rows, cols]
    p, q, _ = grid_edges(mask)
    weights = np.full(len(p), float(gamma))
    lab = alpha_expansion(unary, p, q, weights, init=np.argmin(unary, axis=1))
    out = np.full(mask.shape, -1, np.int16)
    out[rows, cols] = lab
    return out


def grabcut_beta(image: np.ndarray, region: np.ndarray) -> float:
    """β = (2⟨‖I(p) − I(q)‖²⟩)^−1 over 8-neighbour pairs inside `region`."""
    img = np.asarray(image, np.float64)
    rows, cols = np.nonzero(region)
    p, q, _ = grid_edges(region)
    colours = img[rows, cols]
    mean = float(((colours[p] - colours[q]) ** 2).sum(1).mean()) if len(p) else 0.0
    return 1.0 / (2.0 * mean) if mean > 0 else 0.0


def refine_labels(
    image: np.ndarray,
    mask: np.ndarray,
    init: np.ndarray,
    occlusion: np.ndarray,
    gamma: float = GAMMA_REFINE,
    iterations: int = 4,
    components: int = 5,
) -> np.ndarray:
    """The final label map L: `init` re-labelled inside `occlusion` ∩ `mask` (see module doc).

    Only labels that `init` uses inside the occlusion mask compete there.
    """
    mask = np.asarray(mask, bool)
    region = np.asarray(occlusion, bool) & mask
    labels = np.asarray(init).astype(np.int16).copy()
    if not region.any():
        return labels
    allowed = np.unique(labels[region])
    allowed = allowed[allowed >= 0]
    if len(allowed) < 2:
        return labels
    img = np.asarray(image, np.float64)
    beta = grabcut_beta(img, region)

    # Graph over S; free nodes are the pixels of O, the rest are fixed neighbours.
    rows, cols = np.nonzero(mask)
    p, q, length = grid_edges(mask)
    colours = img[rows, cols]
    w = gamma / length * np.exp(-beta * ((colours[p] - colours[q]) ** 2).sum(1))
    free = region[rows, cols]
    free_id = np.full(len(rows), -1, np.int64)
    free_id[free] = np.arange(int(free.sum()))
    both = free[p] & free[q]
    p_only = free[p] & ~free[q]
    q_only = ~free[p] & free[q]
    cur = labels[rows, cols].astype(np.int64)
    column = {int(v): k for k, v in enumerate(allowed)}

    # Fixed neighbours: w · [ℓ ≠ L_q] on the free pixel, per allowed label.
    fixed_cost = np.zeros((int(free.sum()), len(allowed)))
    for sel, fp, fq in ((p_only, p, q), (q_only, q, p)):
        node = free_id[fp[sel]]
        other = cur[fq[sel]]
        for k, lab in enumerate(allowed):
            np.add.at(fixed_cost[:, k], node, w[sel] * (other != lab))

    ep, eq, ew = free_id[p[both]], free_id[q[both]], w[both]
    fr, fc = rows[free], cols[free]
    state = np.array([column.get(int(v), 0) for v in cur[free]], dtype=np.int64)
    colour = np.empty((len(fr), len(allowed)))
    members = np.zeros((len(allowed), len(rows)), bool)
    for it in range(iterations):
        # Re-estimate one colour model per label from the latest labelling (all of S); a
        # label whose pixels did not change keeps its model (the fit is deterministic).
        lab_now = labels[mask]
        for k, lab in enumerate(allowed):
            now = lab_now == lab
            if it and np.array_equal(now, members[k]):
                continue
            members[k] = now
            samples = colours[now]
            colour[:, k] = (
                np.inf
                if len(samples) < 8
                else -fit_gmm(samples, components).log_density(img[fr, fc])
            )
        unary = colour + fixed_cost
        new = alpha_expansion(unary, ep, eq, ew, init=state)
        changed = int((new != state).sum())
        state = new
        labels[fr, fc] = allowed[state]
        if changed == 0:
            break
    return labels
