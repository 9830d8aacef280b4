"""Parsing the anny/MakeHuman files and the on-disk cache."""

from __future__ import annotations

import numpy as np
import pytest

from exporter.body import assets
from exporter.body.template import Template


@pytest.fixture(scope="module")
def parsed():
    return assets.parse_assets()


def test_parsed_layout(parsed):
    assert parsed.points.shape[0] == parsed.source_vertex.shape[0] > assets.BODY_VERTEX_COUNT
    assert np.array_equal(parsed.source_vertex[:13380], np.arange(13380))
    assert parsed.faces.shape == (26756, 3)  # 13,378 quads of the body group, two triangles each
    assert len(parsed.bone_names) == 53
    assert parsed.end_weights.sum(axis=2) == pytest.approx(np.ones((53, 2)))
    assert parsed.weight_indices.shape == (13380, assets.MAX_STORED_INFLUENCES)
    assert len(parsed.target_names) == len(parsed.target_offsets) - 1 > 300
    targets = parsed.targets()
    idx, delta = targets["universal-male-young-maxmuscle-maxweight"]
    assert len(idx) == len(delta) > 1000 and idx.max() < len(parsed.points)
    # one offset per vertex and target (shaping adds them with fancy indexing)
    assert all(len(np.unique(v)) == len(v) for v, _ in targets.values())
    assert targets["universal-female-young-averagemuscle-averageweight"][0].size == 0


def test_cache_round_trip(parsed, tmp_path, monkeypatch):
    monkeypatch.setenv("WAKEUP_CACHE_DIR", str(tmp_path))
    path = assets.cache_path()
    assert path.parent == tmp_path and "anny" in path.name
    assets._save(parsed, path)
    loaded = assets.load_assets()
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves no temporary behind
    for field in assets._ARRAY_FIELDS:
        a, b = getattr(parsed, field), getattr(loaded, field)
        assert a.dtype == b.dtype and np.array_equal(a, b), field
    assert loaded.bone_names == parsed.bone_names
    assert loaded.target_names == parsed.target_names
    body_a = Template(parsed).shape()
    body_b = Template(loaded).shape()
    assert np.array_equal(body_a.points, body_b.points)
    assert np.array_equal(body_a.rest_world, body_b.rest_world)


def test_stale_or_broken_cache_is_ignored(parsed, tmp_path, monkeypatch):
    monkeypatch.setenv("WAKEUP_CACHE_DIR", str(tmp_path))
    path = assets.cache_path()
    path.write_bytes(b"not an npz")
    assert assets._load(path) is None
    assets._save(parsed, path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated (e.g. disk full)
    assert assets._load(path) is None
    assets._save(parsed, path)
    monkeypatch.setattr(assets, "FORMAT_VERSION", assets.FORMAT_VERSION + 1)
    assert assets._load(path) is None  # another format version: re-parse


def test_cache_dir_default(monkeypatch, tmp_path):
    monkeypatch.delenv("WAKEUP_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert assets.cache_dir() == tmp_path / "wakeup"


def test_unwritable_cache_is_not_an_error(parsed, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("WAKEUP_CACHE_DIR", str(blocker / "sub"))
    monkeypatch.setattr(assets, "parse_assets", lambda: parsed)
    assert assets.load_assets() is parsed
    assert blocker.read_text().startswith("a file")


def test_second_load_uses_cache(parsed, tmp_path, monkeypatch):
    monkeypatch.setenv("WAKEUP_CACHE_DIR", str(tmp_path))
    calls = []
    monkeypatch.setattr(assets, "parse_assets", lambda: calls.append(1) or parsed)
    assets.load_assets()
    assert assets.cache_path().is_file() and calls == [1]
    again = assets.load_assets()
    assert calls == [1] and again.bone_names == parsed.bone_names
