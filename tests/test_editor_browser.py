"""The editor page in headless Chromium: drag a keypoint, erase a mask stroke, fit, drag a
rig joint, save; the saved files carry those edits. Screenshots in build/consumers/editor/."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from exporter.editor import EditorServer, open_session, read_labels, read_pose
from exporter.photo import keypoints as kpt
from exporter.photo import load_subject, read_mask

pytestmark = pytest.mark.consumers
REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
STROKE = [[300, 470], [345, 470]]  # across the person's left thigh (photo pixels)


def test_editor_page_edits_and_saves(node, chromium, tmp_path, debug_dir):
    out = tmp_path / "edit"
    session = open_session(
        SAMPLE / "image.png", out, SAMPLE / "keypoints.json", SAMPLE / "mask.png"
    )
    before = session.mask.copy()
    server = EditorServer(session)
    server.start_background()
    shots = debug_dir / "editor"
    try:
        proc = subprocess.run(
            [node, str(REPO / "tools" / "browser_editor.mjs"), server.url, str(shots),
             str(chromium), json.dumps(STROKE)],
            cwd=REPO, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        server.shutdown()
        server.server_close()
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    (shots / "result.json").write_text(json.dumps(result, indent=1))
    assert result["status"] == "ready", result
    assert not [c for c in result["console"] if c.startswith("pageerror")], result["console"]

    subject = load_subject(out / "subject.json")
    moved = subject.keypoints[kpt.INDEX["left_wrist"]]
    np.testing.assert_allclose(moved[:2], result["moved"]["to"], atol=2.0)  # mouse pixels
    assert moved[0] - result["moved"]["from"][0] > 35

    mask = read_mask(out / "mask.png", subject.size)
    erased = before & ~mask
    assert erased.sum() > 300 and not (mask & ~before).any()
    rows, cols = np.nonzero(erased)
    assert abs(rows.mean() - 470) < 3 and 285 < cols.mean() < 360

    names = session.template.names
    delta = read_pose(out / "pose.json", names)
    edited = [
        n for n, d in zip(names, delta, strict=True) if not np.allclose(d, np.eye(3), atol=1e-5)
    ]
    assert sorted(edited) == ["lowerarm_l", "upperarm_l"], edited
    got, want = np.array(result["joint"]["to"]["xy"]), np.array(result["joint"]["target"])
    assert np.linalg.norm(got - want) < 10  # the elbow followed the mouse
    labels = read_labels(out / "labels.png", subject.size)
    assert ((labels >= 0) == mask).all()
    assert result["command"].startswith(f"wakeup build {SAMPLE / 'image.png'} --annotations")
