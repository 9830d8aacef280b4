"""The editor's JSON API over HTTP (urllib against a server on port 0 in a thread)."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exporter.body.parts import PART_INDEX, PART_NAMES
from exporter.cli import main
from exporter.editor import EditorServer, open_session, read_labels, read_pose
from exporter.editor import pose as ps
from exporter.errors import InputError
from exporter.occlusion import label_image as lab
from exporter.photo import keypoints as kpt
from exporter.photo import load_subject, read_mask
from exporter.photo.annotations import read_annotations, subject_schema

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"


def _session(out: Path):
    return open_session(SAMPLE / "image.png", out, SAMPLE / "keypoints.json", SAMPLE / "mask.png")


class Client:
    def __init__(self, session) -> None:
        self.server = EditorServer(session)
        self.server.start_background()
        self.url = self.server.url.rstrip("/")
        self.session = session

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()

    def get(self, route: str) -> tuple[int, bytes, str]:
        try:
            with urllib.request.urlopen(self.url + route, timeout=60) as r:
                return r.status, r.read(), r.headers["Content-Type"]
        except urllib.error.HTTPError as e:
            return e.code, e.read(), e.headers["Content-Type"]

    def post(self, route: str, body, ctype="application/json", host=None) -> tuple[int, dict]:
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        req = urllib.request.Request(self.url + route, data=data, method="POST")
        req.add_header("Content-Type", ctype)
        if host:
            req.add_header("Host", host)
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def ok(self, route: str, body) -> dict:
        status, doc = self.post(route, body)
        assert status == 200, doc
        return doc


@pytest.fixture
def client(tmp_path):
    c = Client(_session(tmp_path / "edit"))
    yield c
    c.close()


def test_load_shows_photo_mask_and_keypoints(client):
    assert client.server.server_address[0] == "127.0.0.1"
    status, body, ctype = client.get("/api/state")
    assert status == 200 and ctype == "application/json"
    s = json.loads(body)
    assert s["keypoint_names"] == list(kpt.KEYPOINT_NAMES)
    ann = read_annotations(SAMPLE / "keypoints.json")
    np.testing.assert_allclose(np.array(s["keypoints"])[:17, :2], ann.keypoints[:17, :2], atol=1e-2)
    assert (s["width"], s["height"]) == (512, 768)
    assert s["mask_pixels"] == int(read_mask(SAMPLE / "mask.png", (512, 768)).sum())
    assert not s["fitted"] and not s["has_labels"]
    for route, ext in (("/", b"<!doctype html"), ("/editor.js", b'"use strict"')):
        status, body, _ = client.get(route)
        assert status == 200 and ext in body[:200]
    status, body, _ = client.get("/api/photo.jpg")
    img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
    assert status == 200 and img.shape[:2] == (768, 512)
    status, body, _ = client.get("/api/mask.png")
    rgba = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_UNCHANGED)
    assert rgba.shape == (768, 512, 4)
    # the overlay is opaque-ish exactly on the person
    person = read_mask(SAMPLE / "mask.png", (512, 768))
    assert (rgba[..., 3] > 0)[person].mean() > 0.99 and (rgba[..., 3] > 0)[~person].mean() < 0.02


def test_edit_keypoints_and_mask_then_save(client, tmp_path):
    c, out = client, client.session.out
    s0 = json.loads(c.get("/api/state")[1])
    wrist = s0["keypoints"][kpt.INDEX["left_wrist"]]
    moved = [wrist[0] + 25.0, wrist[1] - 10.0, 1.0]
    s = c.ok("/api/keypoints", {"keypoints": {"left_wrist": moved, "right_toe": [0, 0, 0]}})
    kp = np.array(s["state"]["keypoints"])
    np.testing.assert_allclose(kp[kpt.INDEX["left_wrist"]], moved, atol=1e-3)
    assert kp[kpt.INDEX["right_toe"], 2] == 0

    before = client.session.mask.copy()
    stroke = {"target": "mask", "mode": "erase", "radius": 8, "points": [[220, 400], [290, 400]]}
    s = c.ok("/api/paint", stroke)["state"]
    erased = before & ~client.session.mask
    assert s["mask_pixels"] == before.sum() - erased.sum() and erased.sum() > 500
    rows, cols = np.nonzero(erased)
    assert abs(rows.mean() + 0.5 - 400) < 1.5 and cols.min() >= 220 - 9 and cols.max() <= 290 + 9
    assert not client.session.mask[396:404, 225:286].any()  # the whole stroke is gone
    c.ok("/api/paint", {**stroke, "mode": "paint", "points": [[30, 30]]})
    assert client.session.mask[25:35, 25:35].all() and not before[25:35, 25:35].any()
    c.ok("/api/undo", {"target": "mask"})
    assert not client.session.mask[25:35, 25:35].any()
    assert s["undo"]["mask"] == 1

    doc = c.ok("/api/save", {})
    assert sorted(Path(p).name for p in doc["written"]) == ["mask.png", "subject.json"]
    assert sorted(p.name for p in out.iterdir()) == ["mask.png", "subject.json"]  # no temporaries
    data = json.loads((out / "subject.json").read_text())
    jsonschema.validate(data, subject_schema())
    subject = load_subject(out / "subject.json")  # finds the photo through the relative path
    np.testing.assert_allclose(subject.keypoints[kpt.INDEX["left_wrist"]], moved, atol=1e-3)
    assert subject.keypoints[kpt.INDEX["right_toe"], 2] == 0
    np.testing.assert_array_equal(subject.mask, client.session.mask)
    np.testing.assert_array_equal(read_mask(out / "mask.png", subject.size), client.session.mask)
    assert doc["state"]["command"].startswith(
        f"wakeup build {SAMPLE / 'image.png'} --annotations {out / 'subject.json'} "
        f"--mask {out / 'mask.png'} --out {out / 'build'}"
    )


def test_save_is_all_or_nothing(client, monkeypatch):
    out = client.session.out
    client.ok("/api/save", {})
    first = (out / "subject.json").read_bytes()
    client.ok("/api/keypoints", {"keypoints": {"nose": [1, 2, 1]}})

    def broken(*_):
        raise OSError("disk full")

    monkeypatch.setattr("exporter.editor.session.encode_png", broken)
    status, doc = client.post("/api/save", {})
    assert status == 500 and "disk full" in doc["error"]
    assert (out / "subject.json").read_bytes() == first  # nothing half-saved
    assert sorted(p.name for p in out.iterdir()) == ["mask.png", "subject.json"]


@pytest.mark.parametrize(
    ("route", "body", "words"),
    [
        ("/api/keypoints", {"keypoints": {"elbow": [1, 2, 1]}}, "unknown keypoint"),
        ("/api/keypoints", {"keypoints": {"nose": [1, 2]}}, "[x, y, confidence]"),
        ("/api/keypoints", {"keypoints": {"nose": [1, "a", 1]}}, "finite number"),
        ("/api/keypoints", {"keypoints": {"nose": [1e6, 2, 1]}}, "outside"),
        ("/api/keypoints", {"keypoints": {"nose": [1, 2, 3]}}, "confidence"),
        ("/api/keypoints", {}, "missing field"),
        ("/api/keypoints", {"keypoints": {}, "x": 1}, "unknown field"),
        (
            "/api/paint",
            {"target": "sky", "mode": "paint", "radius": 3, "points": [[1, 1]]},
            "target",
        ),
        ("/api/paint", {"target": "mask", "mode": "blur", "radius": 3, "points": [[1, 1]]}, "mode"),
        (
            "/api/paint",
            {"target": "mask", "mode": "paint", "radius": 0, "points": [[1, 1]]},
            "radius",
        ),
        ("/api/paint", {"target": "mask", "mode": "paint", "radius": 3, "points": []}, "points"),
        ("/api/paint", {"target": "mask", "mode": "paint", "radius": 3, "points": [[1]]}, "[x, y]"),
        (
            "/api/paint",
            {
                "target": "labels",
                "mode": "paint",
                "radius": 3,
                "points": [[1, 1]],
                "label": "torso",
            },
            "fit the template first",
        ),
        ("/api/undo", {"target": "mask"}, "nothing to undo"),
        ("/api/drag", {"joint": "hand_l", "target": [1, 1]}, "fit the template first"),
        ("/api/options", {"clips": ["swim"]}, "clips"),
        ("/api/options", {"back": "paint"}, "back"),
    ],
)
def test_bad_requests_are_400(client, route, body, words):
    status, doc = client.post(route, body)
    assert status == 400 and words in doc["error"], doc


def test_malformed_requests(client):
    assert client.post("/api/save", b"{not json")[0] == 400
    assert client.post("/api/save", b"[1, 2]")[0] == 400
    status, doc = client.post("/api/save", {}, ctype="text/plain")
    assert status == 400 and "JSON" in doc["error"]
    status, doc = client.post("/api/save", {}, host="evil.example:80")
    assert status == 400 and "Host" in doc["error"]
    assert client.post("/api/nothing", {})[0] == 404
    assert client.get("/api/nothing")[0] == 404
    status, body, _ = client.get("/api/labels.png")
    assert status == 400 and b"fit the template" in body
    assert not client.session.out.exists()  # nothing was saved by any of it


def test_options_go_into_the_command(client):
    s = client.ok("/api/options", {"clips": ["walk", "run"], "fix_joints": ["arm_r"],
                                   "back": "inpaint"})["state"]  # fmt: skip
    assert "--clips run,walk --fix-joints arm_r --back inpaint" in s["command"]


def test_label_palette_round_trip(tmp_path):
    labels = np.full((20, 30), -1, np.int16)
    for i in range(len(PART_NAMES)):
        labels[2 + 3 * i : 5 + 3 * i, 5:25] = i
    path = tmp_path / "labels.png"
    path.write_bytes(lab.encode_labels(labels))
    np.testing.assert_array_equal(read_labels(path, (30, 20)), labels)
    rgb = lab.labels_to_rgb(labels).astype(np.int16)
    rgb[0, 0] = (200, 0, 200)  # no palette colour is near magenta
    with pytest.raises(InputError, match="palette"):
        lab.rgb_to_labels(rgb.astype(np.uint8))
    noisy = np.clip(lab.labels_to_rgb(labels).astype(int) + 12, 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(lab.rgb_to_labels(noisy), labels)
    with pytest.raises(InputError, match="photo is"):
        read_labels(path, (31, 20))


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    c = Client(_session(tmp_path_factory.mktemp("fit") / "edit"))
    c.ok("/api/fit", {})
    yield c
    c.close()


def test_fit_gives_a_body_label_map_over_the_mask(fitted):
    s = fitted.session
    st = json.loads(fitted.get("/api/state")[1])
    assert st["fitted"] and st["has_labels"] and st["unlabelled"] == 0
    labels = s.labels
    assert (labels[~s.mask] == -1).all() and (labels[s.mask] >= 0).all()
    rows = {n: np.nonzero(labels == PART_INDEX[n])[0].mean() for n in PART_NAMES}
    assert rows["head"] < rows["torso"] < rows["leg_l"]
    cols = {n: np.nonzero(labels == PART_INDEX[n])[1].mean() for n in ("arm_l", "arm_r")}
    assert cols["arm_l"] > 256 > cols["arm_r"]  # the person's left is the picture's right
    status, body, _ = fitted.get("/api/labels.png")
    assert status == 200 and cv2.imdecode(np.frombuffer(body, np.uint8), -1).shape == (768, 512, 4)
    # a label stroke only paints the person
    stroke = {"target": "labels", "mode": "paint", "radius": 6, "label": "head",
              "points": [[256, 300], [256, 330]]}  # fmt: skip
    before = labels.copy()
    fitted.ok("/api/paint", stroke)
    changed = s.labels != before
    assert changed.any() and (s.labels[changed] == PART_INDEX["head"]).all()
    assert s.mask[changed].all()
    fitted.ok("/api/undo", {"target": "labels"})
    np.testing.assert_array_equal(s.labels, before)


def test_drag_joint_turns_its_bone_and_saves_pose(fitted):
    s = fitted.session
    names = s.template.names
    zero = np.repeat(np.eye(3)[None], len(names), axis=0)
    np.testing.assert_allclose(ps.posed_world(s.fit, s.template.parents, zero), s.fit.posed_world,
                               atol=1e-6)  # fmt: skip
    sk = json.loads(fitted.get("/api/state")[1])["skeleton"]
    i = sk["names"].index("lowerarm_l")
    elbow, shoulder = (
        np.array(sk["xy"][i]),
        np.array(sk["xy"][sk["index"].index(names.index("upperarm_l"))]),
    )
    target = shoulder + np.array([90.0, -40.0])
    sk2 = fitted.ok("/api/drag", {"joint": "lowerarm_l", "target": target.tolist()})["state"][
        "skeleton"
    ]
    new = np.array(sk2["xy"][i])
    want, got = target - shoulder, new - shoulder
    cos = want @ got / np.linalg.norm(want) / np.linalg.norm(got)
    assert cos > 0.9999  # the bone points at the cursor
    assert abs(np.linalg.norm(got) - np.linalg.norm(elbow - shoulder)) < 0.25 * np.linalg.norm(got)
    assert sk2["edited"] == ["upperarm_l"]
    # joints elsewhere did not move
    for n in ("lowerarm_r", "calf_l", "head"):
        j = sk["names"].index(n)
        np.testing.assert_allclose(sk2["xy"][j], sk["xy"][j], atol=1e-3)
    status, body, _ = fitted.get("/api/posed.png")
    posed = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_UNCHANGED)
    mid = ((shoulder + new) / 2).astype(int)  # the turned upper arm is drawn where it now is
    assert status == 200 and posed[mid[1], mid[0], 3] > 0

    doc = fitted.ok("/api/save", {})
    out = s.out
    assert {Path(p).name for p in doc["written"]} == {"subject.json", "mask.png", "labels.png",
                                                     "pose.json"}  # fmt: skip
    delta = read_pose(out / "pose.json", names)
    np.testing.assert_allclose(delta, s.delta, atol=1e-5)
    edited = [
        n for n, d in zip(names, delta, strict=True) if not np.allclose(d, np.eye(3), atol=1e-5)
    ]
    assert edited == ["upperarm_l"]
    angle = Rotation.from_matrix(delta[names.index("upperarm_l")]).magnitude()
    assert np.degrees(angle) > 10
    labels = read_labels(out / "labels.png", (512, 768))
    np.testing.assert_array_equal(labels, np.where(s.mask, s.labels, -1))
    pose_doc = json.loads((out / "pose.json").read_text())
    assert pose_doc["format"] == "wakeup.pose" and pose_doc["clips"] == ["run"]
    bad = out / "bad.json"
    bad.write_text(json.dumps({**pose_doc, "joints": {"elbow": [1, 0, 0, 0]}}))
    with pytest.raises(InputError, match="unknown joint"):
        read_pose(bad, names)
    # the photo-view drag kept every joint's depth; a side-view drag changes the hand's
    w1 = ps.posed_world(s.fit, s.template.parents, s.delta)[:, :3, 3]
    w0 = s.fit.posed_world[:, :3, 3]
    np.testing.assert_allclose(s.fit.camera.depth(w1), s.fit.camera.depth(w0), atol=1e-6)
    side = np.array(sk2["side_xy"])
    elbow_side = side[sk2["names"].index("lowerarm_l")]
    fitted.ok(
        "/api/drag",
        {"joint": "hand_l", "target": [elbow_side[0] + 80.0, elbow_side[1]], "view": "side"},
    )
    w2 = ps.posed_world(s.fit, s.template.parents, s.delta)[:, :3, 3]
    hand = names.index("hand_l")
    assert (
        abs(s.fit.camera.depth(w2[hand : hand + 1]) - s.fit.camera.depth(w1[hand : hand + 1]))
        > 0.05
    )
    np.testing.assert_allclose(
        w2[names.index("lowerarm_l")], w1[names.index("lowerarm_l")], atol=1e-9
    )
    fitted.ok("/api/undo", {"target": "pose"})
    assert fitted.post("/api/drag", {"joint": "hand_l", "target": [1, 1], "view": "top"})[0] == 400
    status, doc = fitted.post("/api/drag", {"joint": "pelvis", "target": [1, 1]})
    assert status == 400 and "draggable" in doc["error"]
    fitted.ok("/api/undo", {"target": "pose"})
    np.testing.assert_allclose(s.delta, zero, atol=1e-9)


def test_cli_rejects_bad_options(tmp_path, capsys):
    photo = str(SAMPLE / "image.png")
    assert main(["edit", photo, "--out", str(tmp_path / "e"), "--port", "70000", "--no-open"]) == 2
    assert "--port" in capsys.readouterr().err
    assert (
        main(["edit", str(tmp_path / "none.png"), "--out", str(tmp_path / "e"), "--no-open"]) == 3
    )
