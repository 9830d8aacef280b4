"""Debug pictures of the occlusion stage (for ``--debug-dir`` and by-eye checks)."""

from __future__ import annotations

import cv2
import numpy as np

from exporter.occlusion.layout import PartLayout

#: RGB colour per part label (PART_NAMES order): torso, head, arm_l, arm_r, leg_l, leg_r.
PALETTE = np.array(
    [[200, 60, 60], [200, 200, 80], [80, 80, 200], [80, 200, 80], [200, 60, 200], [60, 200, 200]],
    np.uint8,
)


def label_image(labels: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB picture of a label map; white where the label is -1."""
    labels = np.asarray(labels)
    out = PALETTE[np.clip(labels, 0, len(PALETTE) - 1)]
    return np.where((labels >= 0)[..., None], out, 255).astype(np.uint8)


def layout_images(layout: PartLayout) -> dict[str, np.ndarray]:
    """RGB pictures of a layout: the template label map L_SMPL, L_init, the occlusion mask O
    (lightened, occlusion pixels black) over L_init, the final L, and the parts (each a grey
    level, completed ∂B outlines in red)."""
    occ = label_image(layout.initial)
    o = layout.occlusion
    occ[o] = (occ[o] * 0.5 + 127).astype(np.uint8)
    occ[layout.boundary] = 0
    parts = np.full((*layout.labels.shape, 3), 255, np.uint8)
    for k, part in enumerate(layout.parts):
        parts[part.mask] = 90 + (120 * k) // max(len(layout.parts), 1)
    for outline in layout.outlines:
        pts = np.round(outline - 0.5).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(parts, [pts], True, (255, 0, 0), 1)
    return {
        "contacts": contact_image(layout),
        "labels_template": label_image(layout.template_labels),
        "labels_initial": label_image(layout.initial),
        "occlusion_mask": occ,
        "labels_final": label_image(layout.labels),
        "parts": parts,
    }


#: Colour of contact pixels, and of the pixels cut away inside a part.
CONTACT_COLOUR = (0, 0, 0)
CUT_COLOUR = (255, 230, 0)


def contact_image(layout: PartLayout) -> np.ndarray:
    """L_init with every contact's pixels in black and the cut pixels in yellow: where the
    photo shows parts touching that the character keeps apart."""
    out = label_image(layout.initial)
    for contact in layout.contacts:
        out[contact.pixels] = CONTACT_COLOUR
    if layout.cut is not None:
        out[layout.cut] = CUT_COLOUR
    return out
