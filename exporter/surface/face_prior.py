"""Where the face's depth follows the template's: a smooth weight over the warped face.

Integrating the warped normals alone can flatten a face: where hair makes the head's outline
much wider than the template's head, the least-squares integration tilts and flattens the
face between the rims (the woman's integrated nose stood 7.0 mm ahead of her eyes, the warped
template depth's 22.7 mm). The surface stage therefore pulls the front's log-depth
*differences* towards the warped template depth's (`SideInput.prior`, `_prior_steps` in
`exporter.surface.build`) by a weight that is 1 over the template's face and forehead and
fades smoothly to 0 around them, so no step appears at their border.

The weight lives on the template's vertices (the fitted, posed body), on head vertices only:
a smoothstep in the distance from the nose landmark (1 within `FACE_INNER`, 0 beyond
`FACE_OUTER` eye distances, the distance between the eye landmarks) times a smoothstep in
the distance to the nearest vertex off the head (`NECK_FADE`). Each pixel takes it at its
warped template point f(x) (barycentric, 0 in the warp's holes), so it follows the face
wherever the warp and the head pose correction put it, with or without facial keypoints.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from exporter.body.fit_landmarks import INDEX, template_landmarks
from exporter.body.parts import PART_INDEX
from exporter.geometry import smoothstep
from exporter.maps.views import View
from exporter.warp.part import PartWarp

#: Distance from the nose (eye distances) within which the weight is 1, and beyond
#: which it is 0 (tools/BENCHMARKS.md).
FACE_INNER = 2.0
FACE_OUTER = 3.5
#: Distance (eye distances) from the head's border with the neck over which the weight
#: fades in.
NECK_FADE = 0.8


def face_weights(points: np.ndarray, vertex_labels: np.ndarray) -> np.ndarray:
    """(V,) prior weight of each template vertex (`points` (V, 3), posed), see module docstring."""
    p = np.asarray(points, np.float64)
    vertex = template_landmarks().vertex
    nose, left, right = (p[vertex[INDEX[n]]] for n in ("nose", "left_eye", "right_eye"))
    eye_distance = float(np.linalg.norm(left - right))
    head = np.asarray(vertex_labels) == PART_INDEX["head"]
    face = smoothstep(
        (FACE_OUTER - np.linalg.norm(p - nose, axis=1) / eye_distance) / (FACE_OUTER - FACE_INNER)
    )
    # and to 0 at the head's border with the neck, so the weight has no step there either
    border = cKDTree(p[~head]).query(p[head])[0] / eye_distance
    out = np.zeros(len(p))
    out[head] = face[head] * smoothstep(border / NECK_FADE)
    return out


def warped_weight(warp: PartWarp, view: View, weights: np.ndarray) -> np.ndarray:
    """(H, W) the vertex `weights` at each pixel's warped template point f(x); 0 outside the
    warp's mask and in its holes."""
    out = np.zeros(warp.mask.shape)
    known = warp.mask & (warp.tri >= 0) & ~warp.holes
    corners = view.faces[warp.tri[known]]
    out[known] = np.einsum("ij,ij->i", weights[corners], warp.bary[known].astype(np.float64))
    return out
