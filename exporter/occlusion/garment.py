"""Garments spanning both legs: a dress, a skirt, a long coat.

Cutting the legs apart (`contacts`) is right for legs pressed together in trousers and wrong
for a skirt: the cloth between the legs would split into two trouser legs. A garment shows
as a silhouette much wider than the fitted template's legs over the thighs (the cloth flares
past them), so rows below the template's crotch are compared: where the body (arms left out)
is at least `GARMENT_FLARE` times as wide as the template's legs, down from the crotch, the
person wears a garment over those rows (the *band*). There the legs are not cut apart, and the
skin weights are blended smoothly between pelvis and legs (`exporter.surface.relax`), so the
cloth stretches evenly as the legs move. A painted label map decides instead: torso painted
over the band means a garment, legs painted there mean legs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.body.parts import PART_INDEX

#: Silhouette width over template leg width (median over the thighs) that makes a garment.
GARMENT_FLARE = 1.3
#: Share of the band the painted labels must cover for them to decide.
PAINTED_SHARE = 0.5


@dataclass(frozen=True)
class Garment:
    """The band of the silhouette a garment covers and how much it flares."""

    band: np.ndarray  # (H, W) bool, body pixels in the garment's rows
    flare: float  # median silhouette / template leg width over the thighs
    painted: bool  # decided by the user's label map

    def report(self) -> dict:
        rows = np.flatnonzero(self.band.any(axis=1))
        return {
            "rows_px": int(rows[-1] - rows[0] + 1) if rows.size else 0,
            "flare": round(self.flare, 3),
            "painted": self.painted,
        }


def find_garment(
    mask: np.ndarray,
    labels: np.ndarray,
    template_legs: np.ndarray,
    given: np.ndarray | None = None,
    flare: float = GARMENT_FLARE,
) -> Garment | None:
    """The garment over the legs of a person (`mask`, label map `labels`), or None.

    `template_legs`: (H, W) bool silhouette of the fitted template's legs alone. `given`:
    (H, W) bool pixels whose labels the user painted (they decide when they cover the band).
    """
    arms = np.isin(labels, (PART_INDEX["arm_l"], PART_INDEX["arm_r"]))
    body = mask & ~arms
    rows = np.flatnonzero(template_legs.any(axis=1))
    if rows.size < 4:
        return None
    ratio = np.zeros(len(rows))
    for k, r in enumerate(rows):
        legs, person = np.flatnonzero(template_legs[r]), np.flatnonzero(body[r])
        if person.size:
            ratio[k] = (person[-1] - person[0] + 1) / (legs[-1] - legs[0] + 1)
    thighs = ratio[: len(rows) // 2]
    median = float(np.median(thighs))
    hem = _hem(ratio >= flare)
    band = np.zeros_like(mask)
    band[rows[0] : rows[0] + max(hem, 1)] = True
    band &= body
    if given is not None:
        painted = given & body
        painted[: rows[0]] = False
        torso = painted & (labels == PART_INDEX["torso"])
        if painted.sum() >= PAINTED_SHARE * max(band.sum(), 1):
            if not torso.any() or torso.sum() < PAINTED_SHARE * (painted & band).sum():
                return None  # legs painted over the band: legs, not cloth
            lowest = int(np.flatnonzero(torso.any(axis=1))[-1])
            band = np.zeros_like(mask)
            band[rows[0] : lowest + 1] = True
            return Garment(band & body, median, True)
    if median < flare or hem == 0:
        return None
    return Garment(band, median, False)


def _hem(wide: np.ndarray) -> int:
    """Rows (from the template's crotch down) the garment covers: to the end of the longest
    run of wide rows that starts in the upper half of the legs (0 when there is none)."""
    best, start = (0, 0), None
    for k, w in enumerate(np.append(wide, False)):
        if w and start is None:
            start = k
        elif not w and start is not None:
            if start < len(wide) // 2 and k - start > best[1] - best[0]:
                best = (start, k)
            start = None
    return best[1]
