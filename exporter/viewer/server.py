"""A small local web server for the viewer page: the page, three.js, the asset, its plate.

Routes (GET only, bound to 127.0.0.1 by default):
    /, /index.html, /viewer.js   the page (exporter/viewer/static)
    /three/build/…, /three/examples/jsm/…   three.js modules from the npm package
    /asset.glb                   the character as glTF binary
    /background.png              the photo's background plate, when the asset has one
    /info.json                   {"name", "background"} for the page
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from exporter.errors import InputError, OutputError

STATIC = Path(__file__).resolve().parent / "static"
VENDORED_THREE = Path(__file__).resolve().parent / "vendor" / "three"
THREE_ROUTES = ("build/", "examples/jsm/")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".json": "application/json",
    ".glb": "model/gltf-binary",
    ".png": "image/png",
}


@dataclass(frozen=True)
class ViewerAsset:
    """What the page shows: glb bytes, a display name, the background plate file if any."""

    name: str
    glb: bytes
    background: Path | None


def find_three() -> Path:
    """The three.js npm package folder (the one holding build/three.module.js).

    Looked up in $WAKEUP_THREE_DIR, then a copy vendored into this package
    (`python -m exporter.viewer.vendor`), then node_modules/three beside the checkout the
    package runs from, then in the current folder and its parents.
    """
    candidates = []
    if os.environ.get("WAKEUP_THREE_DIR"):
        candidates.append(Path(os.environ["WAKEUP_THREE_DIR"]))
    candidates.append(VENDORED_THREE)
    here = Path(__file__).resolve()
    candidates += [p / "node_modules" / "three" for p in here.parents]
    cwd = Path.cwd().resolve()
    candidates += [p / "node_modules" / "three" for p in (cwd, *cwd.parents)]
    for c in candidates:
        if (c / "build" / "three.module.js").is_file():
            return c
    raise InputError(
        "three.js was not found: run `npm ci` in the wakeup checkout, or set WAKEUP_THREE_DIR "
        "to a folder holding the npm package `three` (build/three.module.js)"
    )


def prepare(asset: str | Path) -> ViewerAsset:
    """Load `asset` for the page: a .glb, a USD file (shown through its .glb sibling, else
    converted in memory), or a build folder holding character.glb."""
    from exporter.gltf import glb_bytes

    path = Path(asset)
    if not path.exists():
        raise InputError(f"{path} does not exist")
    if path.is_dir():  # a build folder: its character.glb, or its only .glb
        glbs = sorted(path.glob("*.glb"))
        named = [g for g in glbs if g.name == "character.glb"]
        if not (named or len(glbs) == 1):
            found = ", ".join(g.name for g in glbs) or "none"
            raise InputError(f"{path} is a folder; name the .glb to show (found: {found})")
        path = (named or glbs)[0]
    background = path.parent / "background.png"
    background = background if background.is_file() else None
    suffix = path.suffix.lower()
    if suffix == ".glb":
        return ViewerAsset(path.stem, path.read_bytes(), background)
    if suffix in USD_SUFFIXES:
        sibling = path.with_suffix(".glb")
        if sibling.is_file():
            return ViewerAsset(path.stem, sibling.read_bytes(), background)
        from exporter.usd.reader import read_character  # converts on the fly, in memory

        return ViewerAsset(path.stem, glb_bytes(read_character(path)), background)
    raise InputError(f"{path}: the viewer shows .glb and USD (.usda/.usdc/.usdz) assets")


class _Handler(BaseHTTPRequestHandler):
    server: ViewerServer

    def log_message(self, format: str, *args) -> None:
        if self.server.verbose:
            super().log_message(format, *args)

    def do_GET(self) -> None:
        route = unquote(urlsplit(self.path).path)
        asset = self.server.asset
        if route in ("/", "/index.html"):
            self._send((STATIC / "index.html").read_bytes(), ".html")
        elif route == "/viewer.js":
            self._send((STATIC / "viewer.js").read_bytes(), ".js")
        elif route == "/info.json":
            body = {"name": asset.name, "background": asset.background is not None}
            self._send(json.dumps(body).encode(), ".json")
        elif route == "/asset.glb":
            self._send(asset.glb, ".glb")
        elif route == "/background.png" and asset.background is not None:
            self._send(asset.background.read_bytes(), ".png")
        elif route.startswith("/three/"):
            self._three(route[len("/three/") :])
        else:
            self.send_error(HTTPStatus.NOT_FOUND)

    def _three(self, rel: str) -> None:
        root = self.server.three
        target = (root / rel).resolve()
        inside = target.is_relative_to(root.resolve())
        if not (rel.startswith(THREE_ROUTES) and inside and target.is_file()):
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        self._send(target.read_bytes(), target.suffix)

    def _send(self, body: bytes, suffix: str) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", TYPES.get(suffix, "application/octet-stream"))
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)


class ViewerServer(ThreadingHTTPServer):
    """The viewer's HTTP server; `url` is where the page is."""

    daemon_threads = True

    def __init__(self, asset: ViewerAsset, host: str = "127.0.0.1", port: int = 0,
                 verbose: bool = False) -> None:  # fmt: skip
        self.asset = asset
        self.three = find_three()
        self.verbose = verbose
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            raise OutputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from exc

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def start_background(self) -> threading.Thread:
        """Serve from a daemon thread (tests, notebooks); stop with `shutdown()`."""
        thread = threading.Thread(target=self.serve_forever, name="wakeup-viewer", daemon=True)
        thread.start()
        return thread
