"""three.js in headless Chromium: the viewer loads our .glb, animates it, shows the plate."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from characters import posed_points, synthetic_character, template_character

from exporter.gltf import write_glb
from exporter.viewer import ViewerServer, prepare

pytestmark = pytest.mark.consumers
REPO = Path(__file__).resolve().parents[1]
CLEAR = np.array([255, 0, 255])  # the clear colour tools/browser_viewer.mjs asks for (BGR)


def drive(node: str, chromium: Path, asset: Path, out: Path) -> dict:
    server = ViewerServer(prepare(asset))
    server.start_background()
    try:
        proc = subprocess.run(
            [node, str(REPO / "tools" / "browser_viewer.mjs"), server.url, str(out), str(chromium)],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=180,
        )
    finally:
        server.shutdown()
        server.server_close()
    assert proc.returncode == 0, proc.stderr
    (out / "result.json").write_text(proc.stdout)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def character_pixels(path: str) -> np.ndarray:
    """Mask of pixels that are not the clear colour, outside the control panel."""
    img = cv2.imread(path).astype(np.int16)
    mask = np.abs(img - CLEAR).sum(axis=2) > 30
    mask[:210, :190] = False  # the control panel
    return mask


@pytest.fixture(scope="module")
def synthetic_run(node, chromium, tmp_path_factory, debug_dir):
    folder = tmp_path_factory.mktemp("viewer")
    c = synthetic_character()
    asset = write_glb(c, folder / "synthetic.glb")
    cv2.imwrite(str(folder / "background.png"), cv2.cvtColor(c.background, cv2.COLOR_RGB2BGR))
    result = drive(node, chromium, asset, debug_dir / "browser_synthetic")
    assert result["status"] == "loaded", result
    return result


def test_viewer_reports_bones_and_clips(synthetic_run):
    c = synthetic_character()
    v = synthetic_run["viewer"]
    assert v["bones"] == len(c.skeleton.names)
    assert v["clips"] == len(c.clips)
    assert v["clipNames"] == [k.name for k in c.clips]
    assert v["photoCamera"] and v["background"]
    assert f"wakeup-viewer: loaded bones={v['bones']} clips={v['clips']}" in " ".join(
        synthetic_run["console"]
    )
    assert not [m for m in synthetic_run["console"] if m.startswith(("error", "pageerror"))]


def test_character_is_drawn_and_moves(synthetic_run):
    a = character_pixels(synthetic_run["shots"]["a"])
    b = character_pixels(synthetic_run["shots"]["b"])
    assert a.sum() > 5000 and b.sum() > 5000  # the figure covers ~3% of 640x720
    assert (a ^ b).sum() > 200  # it moved between 1.0 s and 1.3 s
    assert synthetic_run["times"]["a"]["time"] == pytest.approx(1.0)


def silhouette(character, clip_time: float, shape: tuple[int, int]) -> np.ndarray:
    """The mesh at `clip_time` of its first clip, seen letterboxed through its photo camera."""
    cam, clip = character.camera, character.clips[0]
    frame = round(clip_time * clip.fps) % clip.frame_count
    h, w = shape
    s = min(w / cam.width, h / cam.height)
    off = np.array([(w - cam.width * s) / 2, (h - cam.height * s) / 2])
    px = cam.project(posed_points(character, clip, frame)) * s + off
    mask = np.zeros(shape, np.uint8)
    for tri in np.round(px[character.mesh.faces] * 16).astype(np.int32):
        cv2.fillConvexPoly(mask, tri, 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool), off


def test_photo_view_lines_up_with_the_photo_camera(synthetic_run):
    """Paused at a known time, the figure covers what PhotoCamera.project predicts."""
    c = synthetic_character()
    times = synthetic_run["times"]
    for shot in ("a", "b"):
        seen = character_pixels(synthetic_run["shots"][shot])
        expected, off = silhouette(c, times[shot]["clipTime"], seen.shape)
        expected[:210, :190] = False
        iou = (seen & expected).sum() / (seen | expected).sum()
        assert iou > 0.95, f"{shot}: IoU {iou:.3f} with the predicted silhouette"
    # with the plate shown, the letterboxed photo area is covered by the plate
    photo = cv2.imread(synthetic_run["shots"]["photo"]).astype(np.int16)
    h = photo.shape[0]
    inside = np.abs(photo[h // 2, int(off[0]) + 5] - CLEAR).sum()
    outside = np.abs(photo[h // 2, max(int(off[0]) - 5, 0)] - CLEAR).sum()
    assert inside > 30 and outside < 10


def test_template_character_in_the_browser(node, chromium, tmp_path, debug_dir):
    c = template_character()
    asset = write_glb(c, tmp_path / "template.glb")
    result = drive(node, chromium, asset, debug_dir / "browser_template")
    assert result["status"] == "loaded", result
    assert result["viewer"]["bones"] == len(c.skeleton.names) == 53
    assert result["viewer"]["clips"] == len(c.clips)
    a = character_pixels(result["shots"]["a"])
    b = character_pixels(result["shots"]["b"])
    assert a.sum() > 3000 and (a ^ b).sum() > 100
    expected, _ = silhouette(c, result["times"]["a"]["clipTime"], a.shape)
    expected[:210, :190] = False
    iou = (a & expected).sum() / (a | expected).sum()
    assert iou > 0.93, f"IoU {iou:.3f} between three.js's and our skinning"


def test_broken_asset_reports_an_error(node, chromium, tmp_path):
    bad = tmp_path / "bad.glb"
    shutil.copy(write_glb(synthetic_character(), tmp_path / "ok.glb"), bad)
    data = bytearray(bad.read_bytes())
    data[12:40] = b"\x00" * 28  # destroy the JSON chunk header and start
    bad.write_bytes(bytes(data))
    result = drive(node, chromium, bad, tmp_path / "shots")
    assert result["status"] == "error"
