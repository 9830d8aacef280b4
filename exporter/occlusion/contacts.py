"""Contacts: where two parts that the skeleton moves apart touch inside the silhouette.

A hand resting on a thigh, an arm hanging against the torso, the armpit, two legs pressed
together: the photo shows the two parts as one region, so a mesh built from the silhouette
would join them with triangles that stretch as soon as the bones move apart. The test is
the occlusion boundary's (Photo Wake-Up §4.2): two neighbouring pixels of different labels
whose template surface points are farther apart on the body surface than `CONTACT_THRESHOLD`
are not neighbours on the body, however close they are in the image. Pixels of the shoulder
or hip seam pass the test (their surface points are a few millimetres apart); a hand beside
a thigh does not.

`exporter.occlusion.pairs.label_pair_distances` measures every label-boundary pixel pair
once; `find_contacts` groups the pairs beyond the threshold by part pair, and the arm-over-body
test (`occlusion_boundary`) reuses the same distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from exporter.body.parts import PART_INDEX, PART_NAMES
from exporter.occlusion.pairs import PairDistances

#: Surface distance (m) beyond which two touching pixels of separable parts are a contact.
#: The armpit of an arm held 20° from the body is ~4-6 cm of skin from the torso's side; the
#: template itself stretches by up to 4 cm there, so shorter shortcuts are left alone.
CONTACT_THRESHOLD = 0.06
#: Contacts shorter than this (working pixels along the boundary) are label noise.
MIN_CONTACT_PX = 4

_ARMS = ("arm_l", "arm_r")
#: Part pairs the skeleton moves apart: an arm against anything but itself, leg against leg.
SEPARABLE: frozenset[tuple[int, int]] = frozenset(
    tuple(sorted((PART_INDEX[a], PART_INDEX[b]))) for a in _ARMS for b in PART_NAMES if b != a
) | {tuple(sorted((PART_INDEX["leg_l"], PART_INDEX["leg_r"])))}


@dataclass(frozen=True)
class Contact:
    """One pair of parts touching: their names, the contact's length and its pixels."""

    parts: tuple[str, str]
    length_px: int  # boundary pixels on one side, working resolution
    pixels: np.ndarray  # (H, W) bool, both sides of the contact

    def report(self, scale: float = 1.0) -> dict:
        """JSON-ready summary; `scale` = working pixels per photo pixel."""
        return {"parts": list(self.parts), "length_px": round(self.length_px / scale, 1)}


def find_contacts(
    distances: PairDistances,
    threshold: float = CONTACT_THRESHOLD,
    min_length: int = MIN_CONTACT_PX,
) -> tuple[Contact, ...]:
    """The contacts of `distances`: per separable part pair, the pixel pairs farther apart on
    the body than `threshold`, when at least `min_length` boundary pixels long. Ordered by
    part pair."""
    far = distances.distance > threshold
    lo = np.minimum(distances.label_p, distances.label_q)
    hi = np.maximum(distances.label_p, distances.label_q)
    out = []
    for a, b in sorted(SEPARABLE):
        sel = far & (lo == a) & (hi == b)
        if not sel.any():
            continue
        side = np.where(distances.label_p[sel] == a, 0, 1)
        rows = np.where(side == 0, distances.p[0][sel], distances.q[0][sel])
        cols = np.where(side == 0, distances.p[1][sel], distances.q[1][sel])
        length = len(np.unique(rows * distances.shape[1] + cols))
        if length < min_length:
            continue
        out.append(Contact((PART_NAMES[a], PART_NAMES[b]), length, distances.pixels(sel)))
    return tuple(out)


def contact_mask(contacts: tuple[Contact, ...], parts: tuple[str, ...] = ()) -> np.ndarray | None:
    """(H, W) bool union of the contacts touching any of `parts` (all when empty); None when
    there is none."""
    chosen = [c.pixels for c in contacts if not parts or set(c.parts) & set(parts)]
    return np.logical_or.reduce(chosen) if chosen else None


def slit(mask: np.ndarray, cut: np.ndarray) -> np.ndarray:
    """`mask` cut open along `cut` (pixels removed), kept only if it stays one 8-connected
    region: a slit that would split the silhouette (a contact running the body's whole
    height) is narrowed to the pixels whose removal keeps it whole, else dropped."""
    out = mask & ~cut
    if _pieces(out) <= _pieces(mask):
        return out
    # Keep the part of the cut reachable from the background: the open end of the slit.
    grown, n = ndi.label(cut, structure=np.ones((3, 3)))
    keep = np.zeros_like(cut)
    for k in range(1, n + 1):
        piece = grown == k
        trial = mask & ~(keep | piece)
        if _pieces(trial) <= _pieces(mask):
            keep |= piece
    return mask & ~keep


def _pieces(mask: np.ndarray) -> int:
    return int(ndi.label(mask, structure=np.ones((3, 3)))[1])
