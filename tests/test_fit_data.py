"""Fit on every photo and drawing of tests/data: error printed, overlay written to look at.

Keypoints come from the shipped annotations (`keypoints.json`: coco17 / mpii16 /
animated_drawings_char_cfg, read by the photo room's importer) and masks from the shipped
`mask.png`; where a photo ships neither, the photo room's detector supplies them.
"""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from testdata import items

from exporter.body.fit import fit_body
from exporter.body.fit_io import draw_fit_overlay, fit_schema, fit_to_dict
from exporter.photo.analyze import analyze
from exporter.png import encode_png

FOLDERS = items()
#: Mean keypoint error bound (% of the person's height): the adult template cannot follow a
#: child's drawing as closely as a photo.
BOUND = {"photos": 3.0, "drawings": 8.0}
#: Least silhouette IoU: a stick figure's thin strokes, a skier's poles and skis are in the
#: mask but not in any body.
IOU = {"photos": 0.55, "drawings": 0.45}


@pytest.mark.slow
@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_fit_shared_data(folder: Path, tmp_path_factory, capsys):
    image = next(folder.glob("image.*"))
    ann = folder / "keypoints.json"
    mask = folder / "mask.png"
    subject = analyze(
        image, ann if ann.is_file() else None, mask if mask.is_file() else None
    ).subject
    fit = fit_body(subject)
    r = fit.residuals
    out = Path("/tmp/fit_data")
    out.mkdir(exist_ok=True)
    png = out / f"{folder.parent.name}_{folder.name}.png"
    png.write_bytes(encode_png(draw_fit_overlay(subject.image, fit, subject.keypoints)))
    with capsys.disabled():
        print(
            f"\n[fit {folder.parent.name}/{folder.name}] keypoints: "
            f"{'annotations' if ann.is_file() else 'detector'}, "
            f"keypoint error {r['mean_px']:.1f} px"
            f" = {r['mean_percent_height']:.2f} % of height (max {r['max_percent_height']:.1f} %),"
            f" silhouette IoU {r.get('silhouette_iou', float('nan')):.2f}, {r['seconds']:.2f} s,"
            f" overlay {png}"
        )
    doc = fit_to_dict(fit, subject.keypoints)
    jsonschema.validate(json.loads(json.dumps(doc)), fit_schema())
    assert np.isfinite(fit.points).all()
    assert r["mean_percent_height"] < BOUND[folder.parent.name]
    assert r["silhouette_iou"] > IOU[folder.parent.name]
