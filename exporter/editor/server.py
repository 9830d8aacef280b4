"""The editor's local web server: the static page and a small JSON API over `EditorSession`.

Binds 127.0.0.1 only. GET routes: `/` (the page), `/editor.js`, `/api/state`, `/api/photo.jpg`,
`/api/mask.png`, `/api/labels.png`, `/api/posed.png`, `/api/side.png`, `/api/preview.png`
(after a build).
POST routes take and return JSON (the new state): `/api/keypoints`, `/api/paint`, `/api/undo`,
`/api/fit`, `/api/drag`, `/api/pose/reset`, `/api/options`, `/api/save`, `/api/build`.
A request the editor cannot honour gets 400 and {"error": message}. POSTs must be
`application/json` and name this server as Host, so other web pages cannot drive it.
"""

from __future__ import annotations

import io
import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import cv2

from exporter.editor.session import EditorSession
from exporter.errors import OutputError, UsageError, WakeupError
from exporter.viewer.server import TYPES

STATIC = Path(__file__).resolve().parent / "static"
MAX_BODY = 16 << 20
HOST = "127.0.0.1"


def open_session(
    photo: str | Path,
    out: str | Path,
    annotations: str | Path | None = None,
    mask: str | Path | None = None,
    person: int | None = None,
) -> EditorSession:
    """Run the automatic analysis (from the user's annotations / mask when given) and start
    an editing session that saves into `out`."""
    from exporter.photo.analyze import analyze

    result = analyze(photo, annotations, mask, person)
    return EditorSession(Path(photo), Path(out), result.subject)


class _Handler(BaseHTTPRequestHandler):
    server: EditorServer

    def log_message(self, format: str, *args) -> None:
        if self.server.verbose:
            super().log_message(format, *args)

    # -- GET ------------------------------------------------------------------------------
    def do_GET(self) -> None:
        route = unquote(urlsplit(self.path).path)
        s = self.server.session
        try:
            if route in ("/", "/index.html"):
                self._send((STATIC / "index.html").read_bytes(), ".html")
            elif route == "/editor.js":
                self._send((STATIC / "editor.js").read_bytes(), ".js")
            elif route == "/api/state":
                self._json(s.state())
            elif route == "/api/photo.jpg":
                self._send(self.server.photo_jpeg(), ".jpg")
            elif route == "/api/mask.png":
                self._send(s.mask_overlay(), ".png")
            elif route == "/api/labels.png":
                self._send(s.labels_overlay(), ".png")
            elif route == "/api/posed.png":
                self._send(s.posed_overlay(), ".png")
            elif route == "/api/side.png":
                self._send(s.posed_overlay("side"), ".png")
            elif route == "/api/preview.png":
                preview = s.out / "build" / "preview.png"
                if not preview.is_file():
                    raise UsageError("no preview yet: run a build first")
                self._send(preview.read_bytes(), ".png")
            elif route == "/favicon.ico":
                self._send(b"", ".ico", HTTPStatus.NO_CONTENT)
            else:
                self.send_error(HTTPStatus.NOT_FOUND)
        except WakeupError as exc:
            self._json({"error": str(exc)}, HTTPStatus.BAD_REQUEST)

    # -- POST -----------------------------------------------------------------------------
    def do_POST(self) -> None:
        route = unquote(urlsplit(self.path).path)
        action = self.server.actions.get(route)
        if action is None:
            self._json({"error": f"no such endpoint: POST {route}"}, HTTPStatus.NOT_FOUND)
            return
        try:
            body = self._body()
            result = action(body) or {}
            self._json({**result, "state": self.server.session.state()})
        except WakeupError as exc:
            self._json({"error": str(exc)}, HTTPStatus.BAD_REQUEST)
        except Exception as exc:  # a bug: say so, keep serving
            self._json({"error": f"internal error: {type(exc).__name__}: {exc}"}, 500)

    def _body(self) -> dict:
        if self.headers.get("Host", "") not in self.server.hosts:
            raise UsageError("requests must be addressed to this editor (Host header)")
        ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise UsageError("POST bodies must be JSON (Content-Type: application/json)")
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError as exc:
            raise UsageError("bad Content-Length") from exc
        if not 0 <= length <= MAX_BODY:
            raise UsageError(f"request body must be at most {MAX_BODY} bytes")
        raw = self.rfile.read(length) if length else b"{}"
        try:
            body = json.loads(raw)
        except ValueError as exc:
            raise UsageError(f"request body is not valid JSON ({exc})") from exc
        if not isinstance(body, dict):
            raise UsageError("request body must be a JSON object")
        return body

    def _json(self, doc: dict, status: int = HTTPStatus.OK) -> None:
        self._send(json.dumps(doc).encode(), ".json", status)

    def _send(self, body: bytes, suffix: str, status: int = HTTPStatus.OK) -> None:
        self.send_response(status)
        ctype = "image/jpeg" if suffix == ".jpg" else TYPES.get(suffix, "application/octet-stream")
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)


def _fields(body: dict, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """The named fields of a request body; unknown or missing ones are a UsageError."""
    unknown = set(body) - set(required) - set(optional)
    if unknown:
        raise UsageError(f"unknown field(s): {', '.join(sorted(unknown))}")
    missing = [k for k in required if k not in body]
    if missing:
        raise UsageError(f"missing field(s): {', '.join(missing)}")
    return {k: body[k] for k in (*required, *optional) if k in body}


class EditorServer(ThreadingHTTPServer):
    """The editor's HTTP server on 127.0.0.1; `url` is where the page is."""

    daemon_threads = True

    def __init__(self, session: EditorSession, port: int = 0, verbose: bool = False) -> None:
        self.session = session
        self.verbose = verbose
        self._jpeg: bytes | None = None
        self.actions = {
            "/api/keypoints": lambda b: session.set_keypoints(**_fields(b, ("keypoints",))),
            "/api/paint": lambda b: session.paint(
                **_fields(b, ("target", "mode", "radius", "points"), ("label",))
            ),
            "/api/undo": lambda b: session.undo(**_fields(b, ("target",))),
            "/api/fit": lambda b: session.run_fit(**_fields(b, ())),
            "/api/drag": lambda b: session.drag_joint(
                **_fields(b, ("joint", "target"), ("begin", "view"))
            ),
            "/api/pose/reset": lambda b: session.reset_pose(**_fields(b, ())),
            "/api/options": lambda b: session.set_options(
                **_fields(b, (), ("fix_joints", "clips", "back"))
            ),
            "/api/save": lambda b: {"written": session.save(**_fields(b, ()))},
            "/api/build": lambda b: start_build(session, **_fields(b, ())),
        }
        try:
            super().__init__((HOST, port), _Handler)
        except OSError as exc:
            raise OutputError(f"cannot listen on {HOST}:{port}: {exc.strerror or exc}") from exc
        p = self.server_address[1]
        self.hosts = {f"127.0.0.1:{p}", f"localhost:{p}"}

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"

    def photo_jpeg(self) -> bytes:
        """The photo at the page's view size, encoded once."""
        if self._jpeg is None:
            s = self.session
            img = cv2.resize(s.subject.image, s.view_size, interpolation=cv2.INTER_AREA)
            _ok, data = cv2.imencode(
                ".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92]
            )
            self._jpeg = data.tobytes()
        return self._jpeg

    def start_background(self) -> threading.Thread:
        """Serve from a daemon thread (tests); stop with `shutdown()` then `server_close()`."""
        thread = threading.Thread(target=self.serve_forever, name="wakeup-editor", daemon=True)
        thread.start()
        return thread


class _Events(io.TextIOBase):
    """A text stream collecting the build's JSON progress lines into a list."""

    def __init__(self, events: list) -> None:
        self.events = events

    def write(self, text: str) -> int:
        for line in text.splitlines():
            if line.strip():
                try:
                    self.events.append(json.loads(line))
                except ValueError:
                    self.events.append({"event": "info", "message": line})
        return len(text)


def start_build(session: EditorSession) -> dict:
    """Save, then run `wakeup build` on the saved corrections in a background thread,
    writing DIR/build/; progress events appear in the state's "build" entry."""
    if session.build_state.get("status") == "running":
        raise UsageError("a build is already running; wait for it to finish")
    session.save()
    events: list = []
    session.build_state = {"status": "running", "events": events}

    def work() -> None:
        from exporter.motion import MotionOptions
        from exporter.output import SaveOptions, save_build
        from exporter.pipeline import BuildOptions, build
        from exporter.progress import Progress

        out = session.out
        try:
            options = BuildOptions(
                annotations=out / "subject.json",
                mask=out / "mask.png",
                clip_names=tuple(session.clips),
                motion=MotionOptions(fix_joints=tuple(session.fix_joints)),
                back=session.back,
            )
            progress = Progress(mode="json", stream=_Events(events))
            result = build(session.photo, options, progress)
            report = save_build(result, out / "build", SaveOptions(overwrite=True), progress)
            session.build_state = {
                "status": "done",
                "events": events,
                "assets": report.get("assets", []),
                "metrics": report.get("metrics", {}),
            }
        except Exception as exc:  # shown on the page; a WakeupError's message is for users
            msg = str(exc) if isinstance(exc, WakeupError) else f"{type(exc).__name__}: {exc}"
            session.build_state = {"status": "failed", "events": events, "error": msg}

    threading.Thread(target=work, name="wakeup-editor-build", daemon=True).start()
    return {}
