"""The fit's sanity check: a body fitted to the keypoints must cover the person mask."""

from __future__ import annotations

from exporter.body.fit import BodyFit
from exporter.errors import OperatingRangeError

#: Below this silhouette IoU between the fitted template and the mask, the mask and the
#: keypoints describe different things (a blob, a line, another person): nothing to warp.
MIN_FIT_IOU = 0.25


def check_fit_matches_mask(fit: BodyFit) -> None:
    """The fitted body and the mask must overlap: else the mask or keypoints are wrong."""
    iou = fit.residuals.get("silhouette_iou")
    if iou is not None and iou < MIN_FIT_IOU:
        raise OperatingRangeError(
            f"the person mask does not match the keypoints (the body fitted to the keypoints "
            f"covers the mask with IoU {iou:.2f}, at least {MIN_FIT_IOU} needed); check the "
            "mask and the keypoints",
            see=("mask", "annotations"),
        )
