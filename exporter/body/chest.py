"""How deep the built chest is against the fitted body's, in the photo's camera.

A frontal photo shows no depth: the reconstruction integrates the fitted template's normals
warped onto the silhouette, so its chest should be as deep as the fitted body's, scaled by how
much wider the silhouette is than the template. `chest_depths` measures both in the working
frame: the largest front-to-back thickness over the chest band (from a tenth to half of the
way from the shoulder keypoints' midpoint to the hips', within a quarter of the shoulder span
either side of that line), each at its own keypoints (the photo's for the built surface, the
fitted body's projected ones for the template's front and back views).
"""

from __future__ import annotations

import numpy as np

from exporter.photo.keypoints import INDEX

#: The chest band: rows between these shares of the shoulders → hips way.
BAND = (0.1, 0.5)
#: Half-width of the band, as a share of the distance between the shoulder keypoints.
HALF_WIDTH = 0.25


def chest_thickness(front: np.ndarray, back: np.ndarray, keypoints: np.ndarray) -> float:
    """Largest back − front camera depth (m) over the chest band of `keypoints` (K, 2+)
    (image coordinates of the depth maps; non-finite depth is outside the body)."""
    kp = np.asarray(keypoints, np.float64)
    ls, rs = kp[INDEX["left_shoulder"], :2], kp[INDEX["right_shoulder"], :2]
    s = 0.5 * (ls + rs)
    h = 0.5 * (kp[INDEX["left_hip"], :2] + kp[INDEX["right_hip"], :2])
    half = HALF_WIDTH * float(np.linalg.norm(ls - rs))
    rows, cols = np.mgrid[: front.shape[0], : front.shape[1]] + 0.5
    t = (rows - s[1]) / (h[1] - s[1]) if h[1] != s[1] else np.full(rows.shape, np.nan)
    centre = s[0] + t * (h[0] - s[0])
    band = (t >= BAND[0]) & (t <= BAND[1]) & (np.abs(cols - centre) <= half)
    f, b = np.asarray(front, np.float64)[band], np.asarray(back, np.float64)[band]
    inside = np.isfinite(f) & np.isfinite(b)
    thick = b[inside] - f[inside]
    return float(thick.max()) if thick.size else float("nan")


def chest_depths(recon, fit, keypoints: np.ndarray) -> dict[str, float] | None:
    """The built surface's and the fitted body's chest thickness (m) and their ratio (None
    without both shoulder and hip keypoints).

    `recon` is the pipeline's `Reconstruction`, `fit` the `BodyFit`, `keypoints` (K, 3) the
    photo's (photo pixels).
    """
    from exporter.body.fit import posed_keypoints

    needed = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
    if any(keypoints[INDEX[k], 2] <= 0 for k in needed):
        return None
    frame = recon.frame
    photo_kp = frame.to_working(np.asarray(keypoints)[:, :2])
    fit_kp = frame.camera.project(posed_keypoints(fit))
    surface = recon.surface
    built = chest_thickness(surface.front_depth, surface.back_depth, photo_kp)
    fitted = chest_thickness(recon.front.depth, recon.back.depth, fit_kp)
    return {
        "built_m": round(built, 4),
        "fitted_m": round(fitted, 4),
        "ratio": round(built / fitted, 4),
    }
