"""The stretch metric of a written asset: known elongations of a hand-made two-bone mesh, in
every clip, whatever the stage's units and axes; seam splits welded into one vertex."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from characters import synthetic_character

from exporter.character import Character, Clip, Material, Mesh, Skeleton, Skin
from exporter.errors import InputError
from exporter.usd import ExportOptions, write_character
from exporter.usd.stretch import OVER_CM, SAMPLES, measure_stretch, welded_edges

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

L = 0.5  # metres, the arm's and the body's edge length


def _turn(name: str, degrees: np.ndarray, fps: float) -> Clip:
    """The arm turns about +Z by `degrees[f]` at frame f; Root stays."""
    half = np.radians(degrees) / 2
    frames = len(degrees)
    rot = np.zeros((frames, 2, 4), np.float32)
    rot[:, 0, 0] = 1.0
    rot[:, 1, 0], rot[:, 1, 3] = np.cos(half), np.sin(half)
    return Clip(name, fps, rot, np.zeros((frames, 2, 3), np.float32))


def two_bones() -> Character:
    """Vertex 1 at (L, 0, 0) follows the arm, the others the Root (both joints at the origin).
    Vertex 3 is a seam split of vertex 0 (same place, other UV): the second triangle uses it.
    Turning the arm by a about +Z makes edge 1-2 (bind L sqrt 2) L sqrt(2 - 2 sin a) long."""
    points = np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, 0], [0, -L, 0]], np.float32)
    uvs = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0.5], [0, 0.2]], np.float32)
    mesh = Mesh(
        points=points,
        faces=np.array([[0, 1, 2], [3, 4, 1]], np.int32),
        normals=np.tile(np.float32([0, 0, 1]), (5, 1)),
        uvs=uvs,
        part_labels=np.array([0, 2, 0, 0, 0], np.int16),  # torso, arm_l
    )
    skin = Skin(np.array([[0], [1], [0], [0], [0]], np.int32), np.ones((5, 1), np.float32))
    eye = np.repeat(np.eye(4)[None], 2, axis=0)
    skeleton = Skeleton(("Root", "arm"), np.array([-1, 0], np.int32), eye, eye.copy())
    clips = (
        _turn("down", np.array([0.0, -90.0]), 30.0),
        _turn("lift", np.array([0.0, -15.0, -30.0]), 10.0),
    )
    return Character("two_bones", mesh, skin, skeleton, Material(), clips)


def expected_cm(degrees: float) -> float:
    a = np.radians(degrees)
    return 100 * L * (np.sqrt(2 - 2 * np.sin(a)) - np.sqrt(2))


@pytest.mark.parametrize(
    "options",
    [ExportOptions(), ExportOptions(up_axis="Z", meters_per_unit=0.01)],
    ids=["Y-m", "Z-cm"],
)
def test_known_elongation_in_every_clip(options, tmp_path):
    path = write_character(two_bones(), tmp_path / "two.usda", options)
    before = path.read_bytes()
    report = measure_stretch(path)
    assert path.read_bytes() == before  # bound on the session layer only
    down, lift = report.clips
    assert (down.clip, lift.clip) == ("down", "lift")
    assert down.max_edge_elongation_cm == pytest.approx(expected_cm(-90.0), abs=1e-3)
    assert lift.max_edge_elongation_cm == pytest.approx(expected_cm(-30.0), abs=1e-3)
    assert expected_cm(-30.0) > OVER_CM  # so each clip has exactly edge 1-2 over
    assert down.edges_over_5cm == lift.edges_over_5cm == 1
    assert down.edges == 5  # 0-1, 0-2, 1-2, 0-4, 1-4: the seam split 3 is vertex 0
    # the worst is the clip's last frame: time code 1 at 30 fps; 2 frames at 10 fps on a
    # 30-time-codes-per-second stage
    assert (down.time_code, down.clip_time) == pytest.approx((1.0, 1 / 30))
    assert (lift.time_code, lift.clip_time) == pytest.approx((6.0, 0.2))
    assert down.bones == ("arm", "Root")
    assert down.parts == ("arm_l", "torso")
    assert report.worst() is down
    line = report.warning(limit_cm=20.0)
    assert "down 29.3 cm" in line and "lift" not in line and "arm_l/torso" in line
    assert report.warning(limit_cm=30.0) is None
    d = report.to_dict()
    assert list(d) == ["down", "lift"]
    assert d["down"]["edges_over_5cm"] == 1
    assert d["lift"]["max_edge_elongation_cm"] == round(expected_cm(-30.0), 2)


def test_samples_cover_the_clip(tmp_path):
    """An arm going down and back up peaks mid-clip: the samples must catch it."""
    ch = two_bones()
    degrees = np.concatenate([np.linspace(0.0, -90.0, 25), np.linspace(-90.0, 0.0, 25)[1:]])
    clip = _turn("swing", degrees, 24.0)
    path = write_character(
        Character(ch.name, ch.mesh, ch.skin, ch.skeleton, ch.material, (clip,)),
        tmp_path / "swing.usda",
    )
    worst = measure_stretch(path).clips[0]
    assert worst.max_edge_elongation_cm > expected_cm(-85.0)
    assert 24 - 48 / (SAMPLES - 1) < worst.time_code < 24 + 48 / (SAMPLES - 1)


def test_seam_splits_are_welded():
    """The synthetic cylinder is split at its UV seam and its caps have their own rims;
    welded it is one closed surface (V - E + F = 2) with no zero-length edge."""
    mesh = synthetic_character().mesh
    pts = np.asarray(mesh.points, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    edges = welded_edges(pts, np.full(len(faces), 3), faces.reshape(-1))
    used = np.unique(edges)
    assert len(used) < len(pts)  # some vertices were merged away
    assert len(used) - len(edges) + len(faces) == 2
    assert np.linalg.norm(pts[edges[:, 0]] - pts[edges[:, 1]], axis=1).min() > 1e-3


def test_weld_drops_edges_between_split_copies():
    """A polygon touching both copies of a split vertex gives no zero-length edge, and two
    copies of one edge count once; a quad gives its four sides, not a diagonal."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], np.float64)
    edges = welded_edges(pts, np.array([4, 3]), np.array([0, 1, 2, 3, 4, 3, 2]))
    assert edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]


def test_no_skinned_mesh(tmp_path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "plain.usda"))
    UsdGeom.Mesh.Define(stage, "/M")
    stage.Save()
    with pytest.raises(InputError, match="no mesh is skinned"):
        measure_stretch(tmp_path / "plain.usda")


def test_tool_prints_json(tmp_path, capsys):
    from measure_stretch import main

    path = write_character(two_bones(), tmp_path / "two.usdz")
    assert main([str(path), str(tmp_path / "missing.usda")]) == InputError.exit_code
    out = json.loads(capsys.readouterr().out)
    clips = out[str(path)]["clips"]
    assert list(clips) == ["down", "lift"] and clips["down"]["edges_over_5cm"] == 1
    assert "down" in out[str(path)]["warning"]
    assert "does not exist" in out[str(tmp_path / "missing.usda")]["error"]
