"""The template body data shipped with the package: layout, damage, independence from anny."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from exporter.body import assets
from exporter.errors import InputError


@pytest.fixture(scope="module")
def shipped():
    return assets.load_assets()


def test_layout(shipped):
    assert shipped.points.shape[0] == shipped.source_vertex.shape[0] > assets.BODY_VERTEX_COUNT
    assert np.array_equal(shipped.source_vertex[:13380], np.arange(13380))
    assert shipped.faces.shape == (26756, 3)  # 13,378 quads of the body group, two triangles each
    assert len(shipped.bone_names) == 53
    assert shipped.end_weights.sum(axis=2) == pytest.approx(np.ones((53, 2)))
    assert shipped.weight_indices.shape == (13380, assets.MAX_STORED_INFLUENCES)
    assert len(shipped.target_names) == len(shipped.target_offsets) - 1 > 300
    targets = shipped.targets()
    idx, delta = targets["universal-male-young-maxmuscle-maxweight"]
    assert len(idx) == len(delta) > 1000 and idx.max() < len(shipped.points)
    # one offset per vertex and target (shaping adds them with fancy indexing)
    assert all(len(np.unique(v)) == len(v) for v, _ in targets.values())
    assert targets["universal-female-young-averagemuscle-averageweight"][0].size == 0
    assert "t-pose" in shipped.poses and {"gender", "age", "height"} <= set(shipped.macro_sliders)


def test_dtypes_and_read_only(shipped):
    """The dtypes the shaping code was written for; nothing can write into the package data."""
    for name, stored in assets.STORED_DTYPES.items():
        a = getattr(shipped, name)
        expected = {"target_vertex": "int32", "target_delta": "float32"}.get(name, stored)
        assert a.dtype == np.dtype(expected) and type(a) is np.ndarray, name
        assert not a.flags.writeable, name
    assert shipped.target_delta.shape == (len(shipped.target_vertex), 3)


def test_decode_delta_is_exact():
    """Codes decode to what parsing the files' 3-decimal text as float64, then float32, gives."""
    codes = np.array([[1, -16, 0, 10670], [5, 13, -4, 7202], [999, -1, 333, -10670]], np.int16)
    text = [f"{k / 1000:.3f}" for k in codes.T.ravel()]  # e.g. "0.001", "-0.016"
    parsed = np.array(text, dtype=np.float64).astype(np.float32).reshape(-1, 3)
    assert assets.decode_delta(codes).tobytes() == parsed.tobytes()


@pytest.fixture
def copy(tmp_path):
    folder = tmp_path / "template"
    shutil.copytree(assets.DATA_DIR, folder)
    return folder


def test_missing_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="missing"):
        assets.load_assets(tmp_path / "nowhere")


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda f: (f / "manifest.json").write_text("{not json"), "unreadable"),
        (lambda f: _edit_manifest(f, format=assets.FORMAT_VERSION + 1), "of format 3"),
        (lambda f: _drop(f, "bone_names"), "lacks 'bone_names'"),
        (lambda f: (f / "roll.npy").unlink(), "damaged .roll.npy"),
        (lambda f: _truncate(f / "target_delta.npy"), "damaged .target_delta.npy"),
        (lambda f: np.save(f / "faces.npy", np.zeros((3, 3), np.int64)), "faces.npy is int64"),
    ],
)
def test_damaged_data_is_an_input_error(copy, damage, message):
    damage(copy)
    with pytest.raises(InputError, match=message):
        assets.load_assets(copy)


def _edit_manifest(folder, **changes):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest.update(changes)
    path.write_text(json.dumps(manifest))


def _drop(folder, key):
    path = folder / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest[key]
    path.write_text(json.dumps(manifest))


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # e.g. an interrupted copy


BLOCK_ANNY = """
import importlib.util
import sys

class Block:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] == "anny":
            raise ModuleNotFoundError("anny is hidden by the test")

sys.meta_path.insert(0, Block())
try:
    importlib.util.find_spec("anny")  # finds the installed wheel unless hidden
    raise SystemExit("the blocker did not hide anny")
except ModuleNotFoundError:
    pass
from exporter.body.template import load_template

t = load_template()
body = t.shape()
t.pose_rotations("t-pose")
assert "anny" not in sys.modules
print(body.points.shape[0], len(body.names))
"""


def test_template_loads_without_anny():
    out = subprocess.run(
        [sys.executable, "-c", BLOCK_ANNY], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["13380", "53"]
