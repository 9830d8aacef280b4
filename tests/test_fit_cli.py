"""`wakeup fit` on the shipped sample: files, schema, truth recovery, determinism, errors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import jsonschema
import numpy as np

from exporter.body.fit_io import fit_schema
from exporter.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "person"


def _fit(out: Path, *extra: str) -> int:
    return main(
        [
            "fit",
            str(SAMPLE / "image.png"),
            "--annotations",
            str(SAMPLE / "keypoints.json"),
            "--mask",
            str(SAMPLE / "mask.png"),
            "--out",
            str(out),
            *extra,
        ]
    )


def test_fit_cli_writes_valid_deterministic_outputs(tmp_path, capsys):
    out = tmp_path / "fit"
    assert _fit(out) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.json", "fit_overlay.png"]
    doc = json.loads((out / "fit.json").read_text())
    jsonschema.validate(doc, fit_schema())
    truth = json.loads((SAMPLE / "truth.json").read_text())
    assert doc["image"] == {**truth["image"], "path": doc["image"]["path"]}
    assert doc["residuals"]["mean_percent_height"] < 1.0
    assert doc["residuals"]["silhouette_iou"] > 0.85
    # the sample's clothes are wider than the body: the body must stay mostly inside
    assert doc["residuals"]["template_outside_mask"] < 0.05
    # the camera looks at the body from the front, about as far as the true one
    fitted = np.array(doc["camera"]["world_from_camera"])
    true = np.array(truth["camera"]["world_from_camera"])
    assert fitted[:3, 2] @ true[:3, 2] > np.cos(np.radians(10))
    overlay = cv2.imread(str(out / "fit_overlay.png"))
    assert overlay.shape[:2] == (truth["image"]["height"], truth["image"]["width"])
    assert "keypoint error" in capsys.readouterr().out
    again = tmp_path / "again"
    assert _fit(again) == 0
    for name in ("fit.json", "fit_overlay.png"):
        assert (out / name).read_bytes() == (again / name).read_bytes(), name


def test_fit_cli_errors(tmp_path):
    out = tmp_path / "fit"
    out.mkdir()
    assert _fit(out) == 4  # exists without --overwrite
    bad = tmp_path / "few.json"
    bad.write_text(
        json.dumps({"format": "coco17", "joints": {"nose": [10, 10], "left_hip": [5, 50]}})
    )
    code = main(
        ["fit", str(SAMPLE / "image.png"), "--annotations", str(bad), "--mask",
         str(SAMPLE / "mask.png"), "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert code == 5  # too few keypoints: outside the operating range
    assert not (tmp_path / "o").exists()
    assert main(["fit", str(tmp_path / "missing.png"), "--out", str(tmp_path / "p")]) == 3
