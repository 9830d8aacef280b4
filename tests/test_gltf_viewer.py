"""The viewer's server (routes, MIME types, path safety) and asset preparation."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import cv2
import pytest
from characters import synthetic_character

from exporter.cli import main
from exporter.errors import InputError
from exporter.gltf import glb_bytes, read_glb, write_glb
from exporter.usd import write_character
from exporter.viewer import ViewerServer, find_three, prepare

MODULES = (
    "build/three.module.js",
    "build/three.core.js",
    "examples/jsm/loaders/GLTFLoader.js",
    "examples/jsm/controls/OrbitControls.js",
)


def get(url: str) -> tuple[int, str, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.headers.get("Content-Type", ""), r.read()
    except urllib.error.HTTPError as e:
        return e.code, "", b""


@pytest.fixture(scope="module")
def served(tmp_path_factory, three):
    folder = tmp_path_factory.mktemp("served")
    c = synthetic_character()
    asset = write_glb(c, folder / "hero.glb")
    cv2.imwrite(str(folder / "background.png"), c.background[..., ::-1])
    server = ViewerServer(prepare(asset))
    server.start_background()
    yield server, asset
    server.shutdown()
    server.server_close()


def test_routes(served):
    server, asset = served
    url = server.url
    assert url.startswith("http://127.0.0.1:")
    status, kind, body = get(url)
    assert status == 200 and kind.startswith("text/html") and b"importmap" in body
    status, kind, _ = get(url + "viewer.js")
    assert status == 200 and kind.startswith("text/javascript")
    status, kind, body = get(url + "asset.glb")
    assert status == 200 and kind == "model/gltf-binary" and body == asset.read_bytes()
    status, _, body = get(url + "info.json")
    assert json.loads(body) == {"name": "hero", "background": True}
    status, kind, body = get(url + "background.png")
    assert status == 200 and kind == "image/png" and body[:4] == b"\x89PNG"
    for module in MODULES:
        status, kind, _ = get(url + "three/" + module)
        assert status == 200 and kind.startswith("text/javascript"), module


def test_no_files_outside_the_served_set(served):
    server, _ = served
    for path in ("three/package.json", "three/build/../../../../etc/passwd", "three/%2e%2e/x",
                 "../pyproject.toml", "etc/passwd", "three/src/Three.js"):  # fmt: skip
        assert get(server.url + path)[0] == 404, path


def test_no_background_without_plate(tmp_path):
    asset = write_glb(synthetic_character(), tmp_path / "a.glb")
    assert prepare(asset).background is None


def test_usd_is_shown_through_its_glb_sibling(tmp_path):
    c = synthetic_character()
    usdz = write_character(c, tmp_path / "hero.usdz")
    sibling = write_glb(c, tmp_path / "hero.glb")
    assert prepare(usdz).glb == sibling.read_bytes()
    sibling.unlink()
    converted = prepare(usdz)  # no sibling: converted in memory from the USD
    assert converted.name == "hero" and converted.glb[:4] == b"glTF"
    (tmp_path / "conv.glb").write_bytes(converted.glb)
    assert read_glb(tmp_path / "conv.glb").skeleton.names == c.skeleton.names


def test_bad_assets(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        prepare(tmp_path / "missing.glb")
    (tmp_path / "a.obj").write_text("o x\n")
    with pytest.raises(InputError, match=r"shows \.glb and USD"):
        prepare(tmp_path / "a.obj")


def test_three_is_found(three):
    assert find_three() == three and (three / "build" / "three.module.js").is_file()


def test_three_missing_is_a_clear_error(monkeypatch, tmp_path):
    import exporter.viewer.server as server

    monkeypatch.setattr(server, "VENDORED_THREE", tmp_path / "none")
    monkeypatch.setattr(server, "__file__", str(tmp_path / "pkg" / "server.py"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("WAKEUP_THREE_DIR", raising=False)
    with pytest.raises(InputError, match="npm ci"):
        server.find_three()


def test_cli_view_errors(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing.glb"), "--no-open"]) == InputError.exit_code
    assert "does not exist" in capsys.readouterr().err
    asset = tmp_path / "a.glb"
    asset.write_bytes(glb_bytes(synthetic_character()))
    assert main(["view", str(asset), "--no-open", "--port", "70000"]) == 2


def test_build_folder(tmp_path):
    write_glb(synthetic_character(), tmp_path / "character.glb")
    assert prepare(tmp_path).name == "character"
    (tmp_path / "character.glb").rename(tmp_path / "a.glb")
    write_glb(synthetic_character(), tmp_path / "b.glb")
    with pytest.raises(InputError, match=r"name the \.glb"):
        prepare(tmp_path)


def test_cli_view_prints_the_url_and_serves(tmp_path, three):
    import subprocess
    import sys

    asset = write_glb(synthetic_character(), tmp_path / "hero.glb")
    code = "import sys; from exporter.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", code, "view", str(asset), "--port", "0", "--no-open"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("wakeup view: http://127.0.0.1:"), line + proc.stderr.read()
        url = line.split()[2]
        status, _, body = get(url + "asset.glb")
        assert status == 200 and body == asset.read_bytes()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_vendored_three_serves_the_page(tmp_path, monkeypatch, three):
    """`python -m exporter.viewer.vendor` copies every module the page imports."""
    import re

    from exporter.viewer.vendor import vendor

    target = vendor(find_three(), tmp_path / "three")
    # every relative import of every copied module is copied too
    for js in target.rglob("*.js"):
        for rel in re.findall(r"""from\s+['"](\.{1,2}/[^'"]+)['"]""", js.read_text()):
            assert (js.parent / rel).resolve().is_file(), f"{js.name} imports missing {rel}"
    monkeypatch.setenv("WAKEUP_THREE_DIR", str(target))
    server = ViewerServer(prepare(write_glb(synthetic_character(), tmp_path / "a.glb")))
    assert server.three == target
    server.start_background()
    try:
        for module in (*MODULES, "examples/jsm/utils/BufferGeometryUtils.js"):
            assert get(server.url + "three/" + module)[0] == 200, module
    finally:
        server.shutdown()
        server.server_close()
