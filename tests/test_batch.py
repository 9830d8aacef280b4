"""`wakeup batch`: the local pool and a real local Ray cluster on the issue's small set (the
sample, three shared photos, a broken photo, a missing file), a worker killed mid-item,
resuming, `batch validate` against `wakeup validate`, manifests, and the one-writer lock.

The builds use cheap options (small atlas and mesh, one clip, no validation): what is tested
is the batch around them.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from testdata import PHOTOS

from exporter.batch.report import JUNIT, ROWS, read_rows
from exporter.cli import main
from exporter.errors import OutputError
from exporter.lock import folder_lock, lock_path

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
CHEAP = ["--texture-size", "256", "--triangles", "3000", "--clips", "idle", "--no-validate"]
GOOD = {
    "person": SAMPLE,
    "pixabay_woman_standing_render": PHOTOS / "pixabay_woman_standing_render",
    "coco_000000000785_skier": PHOTOS / "coco_000000000785_skier",
    "pifu_ryota": PHOTOS / "pifu_ryota",
}
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
WAKEUP = [sys.executable, "-c", "import sys; from exporter.cli import main; sys.exit(main())"]
#: Seconds into an item at which the test kills its worker (mid-build: analysis or fit).
KILL_AFTER_S = 2.0


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> list[str]:
    folder = tmp_path_factory.mktemp("sources")
    broken = folder / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(4000))  # a PNG signature, then noise
    return [*map(str, GOOD.values()), str(broken), str(folder / "missing.jpg")]


def rows_by_name(out: Path) -> dict[str, dict]:
    return {r["name"]: r for r in read_rows(out / ROWS)}


def check_first_run(out: Path, code: int, killed_pid: int) -> None:
    """4 built, 2 failed rows with their reasons, exit 1; the killed item built on retry."""
    assert code == 1
    rows = rows_by_name(out)
    assert sorted(rows) == sorted([*GOOD, "broken", "missing"])
    for name in GOOD:
        r = rows[name]
        assert (r["status"], r["exit_code"], r["skipped"]) == ("ok", 0, False), r
        assert (out / name / "character.usdz").is_file() and (out / name / "report.json").is_file()
        assert r["metrics"]["silhouette_iou"] > 0.9 and r["metrics"]["psnr_db"] > 15
    broken, missing = rows["broken"], rows["missing"]
    assert (broken["status"], broken["exit_code"], broken["stage"]) == ("failed", 3, "analyze")
    assert "cannot be read as an image" in broken["message"]
    assert (missing["status"], missing["exit_code"], missing["stage"]) == ("failed", 3, "input")
    assert "does not exist" in missing["message"]
    assert not (out / "broken").exists() and not (out / "missing").exists()
    person = rows["person"]
    assert person["worker"]["pid"] != killed_pid
    assert person["took_over_from"]["pid"] == killed_pid  # the retry found the dead one's lock
    # nothing half-written: no temporaries or locks left beside the item folders
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
    suite = ET.parse(out / JUNIT).getroot().find("testsuite")
    assert (suite.get("tests"), suite.get("failures")) == ("6", "2")


def check_rerun(out: Path, code: int) -> None:
    assert code == 1  # the broken and missing ones still fail
    rows = rows_by_name(out)
    assert all(rows[n]["skipped"] and rows[n]["status"] == "ok" for n in GOOD)
    assert not rows["broken"]["skipped"] and rows["broken"]["status"] == "failed"


def kill_when_started(out: Path, name: str) -> dict:
    """In the background: wait for `name`'s item lock (its worker's pid), let the build run
    KILL_AFTER_S, then SIGKILL that pid. Returns a dict that gets "pid"."""
    seen: dict = {}

    def watch() -> None:
        lock = lock_path(out / name)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            try:
                seen["pid"] = json.loads(lock.read_text())["pid"]
                break
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        else:
            return
        time.sleep(KILL_AFTER_S)
        os.kill(seen["pid"], signal.SIGKILL)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    seen["thread"] = thread
    return seen


@pytest.mark.slow
def test_local_pool(sources, tmp_path):
    out = tmp_path / "out"
    cmd = [*WAKEUP, "batch", "build", *sources, "--out", str(out)]
    cmd += [*CHEAP, "--workers", "2", "--progress", "json"]
    killed = kill_when_started(out, "person")
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    killed["thread"].join(timeout=5)
    assert "pid" in killed, proc.stderr[-2000:]
    check_first_run(out, proc.returncode, killed["pid"])
    assert rows_by_name(out)["person"]["attempts"] == 2
    events = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    starts = [e["pid"] for e in events if e["event"] == "start" and e["name"] == "person"]
    assert killed["pid"] in starts and len(starts) == 2
    done = [e for e in events if e["event"] == "done"]
    assert done[-1]["done"] == done[-1]["total"] == 6 and done[-1]["per_minute"] > 0
    assert "6 item(s): 4 ok (0 up to date), 2 failed" in proc.stderr

    rerun = subprocess.run([*cmd[:-2], "--quiet"], env=ENV, capture_output=True, text=True)
    check_rerun(out, rerun.returncode)


@pytest.fixture(scope="module")
def ray_cluster():
    """A real Ray cluster on this machine (2 CPUs, loopback only), stopped afterwards."""
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=2**29)
    assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_cluster(ray_cluster, sources, tmp_path):
    out = tmp_path / "out"
    argv = ["batch", "build", *sources, "--out", str(out), *CHEAP, "--engine", "ray", "--quiet"]
    killed = kill_when_started(out, "person")
    code = main(argv)
    killed["thread"].join(timeout=5)
    assert "pid" in killed
    check_first_run(out, code, killed["pid"])
    check_rerun(out, main(argv))

    collected = tmp_path / "collected"
    argv = ["batch", "build", str(SAMPLE), "--out", str(collected), *CHEAP]
    assert main([*argv, "--engine", "ray", "--collect", "--quiet"]) == 0
    tree = lambda d: sorted(str(p.relative_to(d)) for p in d.rglob("*"))  # noqa: E731
    assert tree(collected / "person") == tree(out / "person")
    assert rows_by_name(collected)["person"]["status"] == "ok"


def corpus() -> list[str]:
    root = REPO / "tests" / "fixtures" / "validate"
    man = json.loads((root / "manifest.json").read_text())
    files = [root / p for p in man["good"]]
    files += [root / e["path"] for e in man["rules"].values() if not e.get("generated")]
    files += [root / "malformed" / m for m in man["malformed"]]
    return [str(f) for f in files]


def comparable(asset: dict) -> dict:
    """An asset's result without timings."""
    keep = ("path", "format", "status", "io_error", "profiles")
    issues = [(i["rule"], i["severity"], i["message"], i.get("prim")) for i in asset["issues"]]
    return {**{k: asset.get(k) for k in keep}, "issues": sorted(issues)}


@pytest.mark.slow
def test_batch_validate_matches_validate(tmp_path):
    from exporter.validate import validate

    files = corpus()
    want = {a.path: comparable(a.to_dict()) for a in validate(files, jobs=2).assets}
    out = tmp_path / "val"
    argv = ["batch", "validate", *files, "--out", str(out), "--workers", "2", "--quiet"]
    code = main(argv)
    rows = rows_by_name(out)
    assert {n: comparable(r["asset"]) for n, r in rows.items()} == want
    assert code == 1 and any(r["status"] == "ok" for r in rows.values())
    assert main(argv) == 1  # a rerun reuses every result
    again = rows_by_name(out)
    assert all(r["skipped"] for r in again.values())
    assert {n: comparable(r["asset"]) for n, r in again.items()} == want


def test_manifest_rows_become_items(tmp_path):
    """CSV and JSONL rows: side files relative to the manifest, per-row options over the
    batch-wide ones, lists, unique names; a bad value fails its row only."""
    import argparse

    from exporter.cli.batch import build_tasks

    (tmp_path / "a.png").write_bytes((SAMPLE / "image.png").read_bytes())
    (tmp_path / "walk.bvh").write_text("x")
    (tmp_path / "m.csv").write_text(
        "photo,name,mask,texture_size,motion,foot_lock\n"
        "a.png,hero,mask.png,512,walk.bvh;walk.bvh,yes\n"
        "a.png,hero,,,,\n"
        "a.png,bad,,100,,\n"
    )
    rows = [{"photo": "a.png", "clips": "walk,idle", "split_clips": True}, {"photo": "b.png"}]
    (tmp_path / "m.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    from exporter.cli import batch

    batch.add(sub)
    args = parser.parse_args(["batch", "build", str(tmp_path / "m.csv"), str(tmp_path / "m.jsonl"),
                              "--out", str(tmp_path / "out"), "--texture-size", "256"])  # fmt: skip
    tasks, early, names = build_tasks(args)
    by = {t.name: t for t in tasks}
    assert sorted(by) == ["a", "hero", "hero-2"] and sorted(early) == ["b", "bad"]
    assert names == ["hero", "hero-2", "bad", "a", "b"]
    hero = by["hero"].build
    assert hero.mask == tmp_path / "mask.png" and hero.texture_size == 512
    assert hero.motion_paths == (tmp_path / "walk.bvh",) * 2 and hero.motion.foot_lock
    assert by["hero-2"].build.texture_size == 256 and by["hero-2"].build.mask is None
    assert by["a"].build.clip_names == ("walk", "idle") and by["a"].save.split_clips
    assert by["hero"].key != by["hero-2"].key
    assert early["bad"]["exit_code"] == 2 and "line 4" in early["bad"]["message"]
    assert early["b"]["exit_code"] == 3 and early["b"]["stage"] == "input"
    (tmp_path / "bad.jsonl").write_text('{"photo": "a.png", "colour": "red"}\n')
    args.sources = [str(tmp_path / "bad.jsonl")]
    _, early, _ = build_tasks(args)
    assert "unknown option 'colour'" in early["a"]["message"]


def test_lock_one_writer_and_stale(tmp_path):
    folder = tmp_path / "out"
    with folder_lock(folder) as stale:
        assert stale is None
        with pytest.raises(OutputError, match=f"pid {os.getpid()}"), folder_lock(folder):
            pass
    assert not lock_path(folder).exists()
    # a writer killed while holding it leaves the file, but no flock: stale, taken over
    lock_path(folder).write_text(json.dumps({"pid": 999999, "host": "h", "since": 0}))
    with folder_lock(folder) as stale:
        assert stale["pid"] == 999999


def test_build_and_batch_refuse_a_held_folder(tmp_path):
    """Another process writes the folder: `build` and `batch` fail at once with exit 4."""
    out = tmp_path / "out"
    with folder_lock(out):
        argv = [str(SAMPLE / "image.png"), "--out", str(out), *CHEAP]
        build = subprocess.run([*WAKEUP, "build", *argv], env=ENV, capture_output=True, text=True)
        argv = [str(SAMPLE), "--out", str(out), *CHEAP]
        batch = subprocess.run([*WAKEUP, "batch", "build", *argv], env=ENV, capture_output=True,
                               text=True)  # fmt: skip
    for proc in (build, batch):
        assert proc.returncode == 4, proc.stderr
        assert "being written by another wakeup process" in proc.stderr
    assert not out.exists()


@pytest.mark.slow
def test_two_builds_into_one_folder(tmp_path):
    """The issue's measurement: two builds 0.3 s apart, same --out, different photos (the
    second started once the first is under way). The second fails with exit 4; the folder
    holds the first one's character."""
    out = tmp_path / "out"
    first = [*WAKEUP, "build", str(SAMPLE / "image.png"), "--annotations",
             str(SAMPLE / "keypoints.json"), "--mask", str(SAMPLE / "mask.png")]  # fmt: skip
    other = PHOTOS / "pifu_ryota"
    second = [*WAKEUP, "build", str(other / "image.png"), "--mask", str(other / "mask.png")]
    a = subprocess.Popen([*first, "--out", str(out), *CHEAP], env=ENV, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120  # the first is under way: it holds the folder's lock
    while not lock_path(out).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    b = subprocess.run([*second, "--out", str(out), *CHEAP], env=ENV, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert a.wait(timeout=300) == 0
    assert b.returncode == 4, b.stderr
    sha = hashlib.sha256((SAMPLE / "image.png").read_bytes()).hexdigest()
    assert f'inputSha256 = "{sha}"' in (out / "character.usda").read_text()[:5000]


@pytest.mark.slow
def test_ctrl_c_keeps_what_finished(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) after the first
    item: exit 130, that item's folder complete, the next one (in flight or not yet started)
    an interrupted row with nothing written; a rerun skips the first and builds the other."""
    out = tmp_path / "out"
    cmd = [*WAKEUP, "batch", "build", str(SAMPLE), str(GOOD["pifu_ryota"]), "--out", str(out)]
    cmd += [*CHEAP, "--workers", "1", "--progress", "json"]
    proc = subprocess.Popen(cmd, env=ENV, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    for line in proc.stderr:
        if line.startswith("{") and json.loads(line)["event"] == "done":
            os.killpg(proc.pid, signal.SIGINT)
            break
    rest = proc.stderr.read()
    assert proc.wait(timeout=120) == 130, rest
    assert "interrupted" in rest
    rows = rows_by_name(out)
    assert rows["person"]["status"] == "ok" and rows["pifu_ryota"]["status"] == "interrupted"
    assert (out / "person" / "character.usdz").is_file() and not (out / "pifu_ryota").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no lock, temporaries
    rerun = subprocess.run(cmd[:-2], env=ENV, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    rows = rows_by_name(out)
    assert rows["person"]["skipped"] and not rows["pifu_ryota"]["skipped"]


@pytest.mark.slow
def test_ray_validate(ray_cluster, tmp_path):
    """`batch validate` as Ray tasks gives `wakeup validate`'s results (a slice of the corpus:
    good, failing and malformed assets)."""
    from exporter.validate import validate

    files = corpus()[::8]
    want = {a.path: comparable(a.to_dict()) for a in validate(files).assets}
    out = tmp_path / "val"
    code = main(["batch", "validate", *files, "--out", str(out), "--engine", "ray", "--quiet"])
    assert code == 1
    assert {n: comparable(r["asset"]) for n, r in rows_by_name(out).items()} == want
