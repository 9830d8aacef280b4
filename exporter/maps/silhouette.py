"""The silhouette agreement of a mesh and a person mask: one IoU for the fit, the build's
metrics and the tests."""

from __future__ import annotations

import numpy as np

from exporter.character import PhotoCamera
from exporter.maps.raster import rasterize_box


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
    A 2 m square 2 m in front of a 64 px camera (focal 32 px) covers the middle 32 px:

    >>> import numpy as np
    >>> from exporter.character import PhotoCamera
    >>> camera = PhotoCamera(64, 64, 32.0, (32.0, 32.0), np.eye(4))
    >>> square = np.array([[-1, -1, -2], [1, -1, -2], [1, 1, -2], [-1, 1, -2.0]])
    >>> faces = np.array([[0, 1, 2], [0, 2, 3]])
    >>> mask = np.zeros((64, 64), bool)
    >>> mask[16:48, 16:32] = True
    >>> silhouette_iou(square, faces, camera, mask)
    0.5
    """
    raster, (x0, y0) = rasterize_box(points, faces, camera, closed=True)
    seen = raster.mask  # the box the mesh projects into
    both = np.count_nonzero(seen & mask[y0 : y0 + seen.shape[0], x0 : x0 + seen.shape[1]])
    union = np.count_nonzero(seen) + np.count_nonzero(mask) - both
    return float(both / union) if union else 0.0
