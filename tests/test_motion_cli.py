"""`wakeup motion info|preview`: output, exit codes, nothing written on errors."""

from __future__ import annotations

import json

import cv2
import pytest
from testdata import MOCAP

from exporter.cli import main


def test_info_text(capsys):
    assert main(["motion", "info", str(MOCAP / "cmu_131_03_hop.bvh")]) == 0
    out = capsys.readouterr().out
    for needle in (
        "joints:    31",
        "fps:       120",
        "frames:    1102",
        "dialect:   cmu_3dsmax",
        "units:     cmu (0.05644 m per unit, assumed",
        "up axis:   y",
        "thigh_l<-LeftHip",
        "sliding",
    ):
        assert needle in out, needle


def test_info_json(capsys):
    assert main(["motion", "info", str(MOCAP / "fair_dab.bvh"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["dialect"] == "fair" and d["up_axis"] == "z" and d["frames"] == 339
    assert d["joint_map"]["head"] == "Head"
    assert set(d["retargeted_feet_at_30fps"]) >= {
        "sliding_cm_per_contact_frame",
        "penetration_cm_max",
    }


def test_preview_writes_a_strip(tmp_path):
    out = tmp_path / "strip.png"
    assert (
        main(
            [
                "motion",
                "preview",
                str(MOCAP / "cmu_12_01_walk.bvh"),
                "--out",
                str(out),
                "--frames",
                "5",
            ]
        )
        == 0
    )
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] == 5 * 220 and img.shape[0] > 400
    assert (img < 250).mean() > 0.01  # something drawn
    # both colours: source (blue) and retargeted (orange)
    blue = ((img[..., 0] > 150) & (img[..., 2] < 100)).sum()
    orange = ((img[..., 2] > 180) & (img[..., 0] < 100)).sum()
    assert blue > 100 and orange > 100
    assert main(["motion", "preview", "walk", "--out", str(tmp_path / "walk.png")]) == 0
    # existing output without --overwrite: refused, file untouched
    before = out.read_bytes()
    assert main(["motion", "preview", "run", "--out", str(out)]) == 4
    assert out.read_bytes() == before
    assert (
        main(
            ["motion", "preview", "run", "--out", str(out), "--overwrite", "--root", "root-motion"]
        )
        == 0
    )


@pytest.mark.parametrize(
    "args, code, message",
    [
        (["info", "MISSING.bvh"], 3, "cannot read BVH"),
        (["preview", "MISSING.bvh", "--out", "x.png"], 3, "cannot read BVH"),
        (["preview", "run", "--out", "x.jpg"], 2, "must be a .png"),
        (["preview", "run", "--out", "x.png", "--fix-joints", "tail"], 2, "not a joint"),
        (["preview", "run", "--out", "x.png", "--fps", "0"], 2, "frame rate"),
    ],
)
def test_errors(args, code, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["motion", *args]) == code
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written


def test_bad_bvh_exit_code_and_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text(
        (MOCAP / "fair_dab.bvh").read_text().replace("Frame Time:\t0.0333333", "Frame Time: 0")
    )
    out = tmp_path / "strip.png"
    assert main(["motion", "preview", str(bad), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "bad.bvh, line 167: Frame Time is 0" in err
    assert not out.exists()
