"""The editor's Build button: saves, runs `wakeup build` on the corrections in a thread,
streams stage events into the state, and serves the build's preview.png."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest
from test_editor_api import Client, _session

pytestmark = pytest.mark.slow


def test_build_from_the_editor(tmp_path):
    c = Client(_session(tmp_path / "edit"))
    try:
        assert c.get("/api/preview.png")[0] == 400  # nothing built yet
        c.ok("/api/options", {"clips": ["walk"]})
        c.ok("/api/build", {})
        status, doc = c.post("/api/build", {})
        assert status == 400 and "already running" in doc["error"]
        deadline = time.time() + 600
        while True:
            state = json.loads(c.get("/api/state")[1])
            if state["build"]["status"] != "running" or time.time() > deadline:
                break
            time.sleep(1)
        build = state["build"]
        assert build["status"] == "done", build
        stages = [e["stage"] for e in build["events"] if e.get("event") == "done"]
        assert stages[:2] == ["analyze", "fit"] and "export" in stages
        out = c.session.out / "build"
        assert {"character.usdz", "character.glb", "report.json", "preview.png"} <= {
            p.name for p in out.iterdir()
        }
        report = json.loads((out / "report.json").read_text())
        assert list(report["metrics"]["clip_max_deviation_m"]) == ["walk"]  # the chosen clip
        assert build["metrics"]["silhouette_iou"] > 0.9
        status, body, ctype = c.get("/api/preview.png")
        img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
        assert status == 200 and ctype == "image/png" and img.shape[0] > 100
    finally:
        c.close()
