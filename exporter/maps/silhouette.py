"""The silhouette agreement of a mesh and a person mask: one IoU for the fit, the build's
metrics and the tests."""

from __future__ import annotations

import numpy as np

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one size (0 when both are empty).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((4, 4), bool); a[:2] = True
    >>> mask_iou(a, np.ones((4, 4), bool))
    0.5
    """
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


def silhouette_iou(
    points: np.ndarray, faces: np.ndarray, camera: PhotoCamera, mask: np.ndarray
) -> float:
    """IoU of the closed mesh seen through `camera` and the person `mask` (the camera's
    image size).

    Examples
    --------
    >>> from exporter.body.template import load_template
    >>> body = load_template().shape()
    >>> mesh = body.mesh()  # doctest: +SKIP
    >>> silhouette_iou(mesh.points, mesh.faces, camera, mask)  # doctest: +SKIP
    0.98
    """
    seen = rasterize(points, faces, camera, closed=True).mask
    return mask_iou(seen, mask)
