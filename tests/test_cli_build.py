"""`wakeup demo` / `wakeup build` end to end through `exporter.cli.main`.

A few builds of the shipped sample are made once per module and many things are asserted on
them: the files of the output folder, report.json, the debug pictures, progress output
(`--progress json`, `--quiet`), `--format glb`, and determinism (two builds with the same
input and options are byte-identical apart from timings). Then the bad inputs: each must give
a clear one-line message, the README's exit code, no output folder, no temporary folder left
beside it, and untouched inputs.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from pxr import Usd, UsdGeom

from exporter.cli import main
from exporter.usd.stretch import WARN_CM

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
IMAGE, KEYPOINTS, MASK = SAMPLE / "image.png", SAMPLE / "keypoints.json", SAMPLE / "mask.png"
#: Options that keep a build cheap where the test is not about texture or mesh detail.
CHEAP = ["--texture-size", "256", "--triangles", "3000", "--clips", "idle", "--no-validate"]
DEBUG_PICTURES = ("photo", "mask_skeleton", "fit", "warped_normals_front", "depth_front",
                  "mesh_front", "mesh_side", "mesh_back", "atlas", "animated")  # fmt: skip


@contextlib.contextmanager
def captured():
    """Capture Python-level and file-descriptor-level stdout/stderr of the block.

    Yields a dict that holds "out", "err" (Python streams) and "fd" (anything written to file
    descriptors 1 and 2, e.g. by C++ libraries) once the block ends.
    """
    res: dict[str, str] = {}
    py_out, py_err = io.StringIO(), io.StringIO()
    with tempfile.TemporaryFile() as fd_file:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(fd_file.fileno(), 1)
        os.dup2(fd_file.fileno(), 2)
        try:
            with contextlib.redirect_stdout(py_out), contextlib.redirect_stderr(py_err):
                yield res
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            fd_file.seek(0)
            res["fd"] = fd_file.read().decode("utf-8", "replace")
            res["out"], res["err"] = py_out.getvalue(), py_err.getvalue()


def run_cli(argv: list[str]) -> tuple[int, dict]:
    with captured() as out:
        code = main([str(a) for a in argv])
    return code, out


def build_args(out: Path, *extra) -> list:
    return ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", MASK, "--out", out, *extra]


def file_hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def without_timings(report: dict) -> dict:
    """The report minus wall-clock numbers (stage timings, per-step seconds in metrics)."""

    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if not (k == "seconds" or k.endswith("_s"))}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    return strip(report)


# ---------------------------------------------------------------------------- built once


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`wakeup demo` with JSON progress and a debug folder (validation on)."""
    root = tmp_path_factory.mktemp("demo")
    out, dbg = root / "out", root / "debug"
    code, io_ = run_cli(
        ["demo", "--out", out, "--debug-dir", dbg, "--progress", "json", "--texture-size", "1024"]
    )
    return code, io_, out, dbg


@pytest.fixture(scope="module")
def quiet_build(tmp_path_factory):
    """`wakeup build` of the same sample with the demo's options, `--quiet`, no validation."""
    out = tmp_path_factory.mktemp("quiet") / "out"
    args = build_args(out, "--clips", "run,walk,jump,idle", "--texture-size", "1024", "--quiet")
    code, io_ = run_cli([*args, "--no-validate"])
    return code, io_, out


@pytest.mark.slow
def test_demo_exit_and_files(demo):
    code, io_, out, _ = demo
    assert code == 0, io_["err"] + io_["fd"]
    names = {p.name for p in out.iterdir()}
    expected = {"character.usdz", "character.usda", "character.glb", "textures", "report.json",
                "preview.png", "background.png"}  # fmt: skip
    assert expected <= names, names
    assert not [n for n in names if n.startswith(".")], names  # no temporary leftovers
    textures = list((out / "textures").iterdir())
    assert textures and all(p.stat().st_size > 0 for p in textures)
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out")]
    preview = cv2.imread(str(out / "preview.png"))
    assert preview is not None and preview.std() > 5
    # the background plate: the photo outside the person, the person removed inside
    bg = cv2.imread(str(out / "background.png")).astype(float)
    photo = cv2.imread(str(IMAGE)).astype(float)
    person = cv2.imread(str(MASK), cv2.IMREAD_GRAYSCALE) > 127
    assert bg.shape == photo.shape
    far = cv2.dilate(person.astype(np.uint8), np.ones((25, 25), np.uint8)) == 0
    assert np.abs(bg - photo)[far].mean() < 2.0
    assert np.abs(bg - photo)[person].mean() > 20.0


@pytest.mark.slow
def test_demo_report(demo):
    _, _, out, _ = demo
    report = json.loads((out / "report.json").read_text())
    stages = ("analyze", "fit", "maps", "warp", "surface", "texture", "motion", "export")
    for s in stages:
        assert report["timings_s"][s] >= 0.0, s
    m = report["metrics"]
    assert m["silhouette_iou"] >= 0.97
    assert set(m["clip_max_deviation_m"]) == {"run", "walk", "jump", "idle"}
    assert max(m["clip_max_deviation_m"].values()) < 0.5
    assert m["triangles"] <= 20_000 and m["vertices"] > 1000
    assert m["texture"]["psnr_db"] > 25
    assert set(m["stretch"]) == {"run", "walk", "jump", "idle"}
    assert report["timings_s"]["stretch"] >= 0.0
    assert report["validation"]["passed"] and not report["validation"]["failures"]
    assert sorted(report["assets"]) == ["character.glb", "character.usda", "character.usdz"]


@pytest.mark.slow
def test_demo_progress_json(demo):
    _, io_, out, _ = demo
    events = [json.loads(line) for line in io_["err"].splitlines() if line.startswith("{")]
    done = [e["stage"] for e in events if e["event"] == "done"]
    # the design's stages, in the flow's order (other stages may sit between them)
    flow = ["analyze", "fit", "maps", "warp", "surface", "texture", "motion", "export",
            "validate", "preview"]  # fmt: skip
    assert [s for s in done if s in flow] == flow, done
    started = [e["stage"] for e in events if e["event"] == "start"]
    assert started == done
    assert all(e["seconds"] >= 0 for e in events if e["event"] == "done")
    stretch = json.loads((out / "report.json").read_text())["metrics"]["stretch"]
    torn = any(c["max_edge_elongation_cm"] > WARN_CM for c in stretch.values())
    warnings = [e for e in events if e["event"] == "warning"]
    assert len(warnings) == torn, warnings  # one line, however many clips tear
    # every stderr line is an event, except the final summary line
    other = [line for line in io_["err"].splitlines() if not line.startswith("{")]
    assert len(other) <= 1 and (not other or other[0].startswith("wrote ")), other


@pytest.mark.slow
def test_demo_debug_pictures(demo):
    _, _, _, dbg = demo
    names = {p.stem.split("_", 1)[1] for p in dbg.glob("*.png")}
    missing = [n for n in DEBUG_PICTURES if n not in names]
    assert not missing, f"debug pictures missing: {missing}"
    assert len([n for n in names if n.startswith("side_run_frame_")]) == 3, names
    for p in dbg.glob("*.png"):
        img = cv2.imread(str(p))
        assert img is not None and img.size > 0 and img.std() > 1, p.name


@pytest.mark.slow
def test_quiet_prints_nothing(quiet_build):
    code, io_, out, *_ = quiet_build
    assert code == 0, io_
    assert io_["out"] == "" and io_["err"] == "", io_
    assert io_["fd"] == "", f"--quiet, yet something was printed: {io_['fd'][:500]!r}"
    assert (out / "character.usdz").is_file()


@pytest.mark.slow
def test_deterministic(demo, quiet_build):
    """Same input and options (demo vs. build of the same sample): identical bytes."""
    a, b = demo[2], quiet_build[2]
    ha, hb = file_hashes(a), file_hashes(b)
    assert set(ha) == set(hb)
    differ = sorted(k for k in ha if k != "report.json" and ha[k] != hb[k])
    assert not differ, f"not byte-identical: {differ}"
    ra = json.loads((a / "report.json").read_text())
    rb = json.loads((b / "report.json").read_text())
    ra.pop("validation"), rb.pop("validation")  # the quiet build skipped validation
    assert without_timings(ra) == without_timings(rb)


@pytest.mark.slow
def test_deterministic_across_processes(quiet_build, tmp_path):
    """The same build in a fresh interpreter with another hash seed (set and dict order of
    strings changes between processes): identical bytes again."""
    import subprocess
    import sys

    out = tmp_path / "out"
    args = build_args(out, "--clips", "run,walk,jump,idle", "--texture-size", "1024", "--quiet")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    code = "import sys; from exporter.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args), "--no-validate"],
        env=env,
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    a, b = file_hashes(quiet_build[2]), file_hashes(out)
    assert set(a) == set(b)
    assert not sorted(k for k in a if k != "report.json" and a[k] != b[k])
    ra = json.loads((quiet_build[2] / "report.json").read_text())
    rb = json.loads((out / "report.json").read_text())
    assert without_timings(ra) == without_timings(rb)


@pytest.mark.slow
def test_format_glb_only(tmp_path):
    out = tmp_path / "out"
    code, io_ = run_cli(build_args(out, *CHEAP, "--format", "glb", "--quiet"))
    assert code == 0, io_
    names = {p.name for p in out.iterdir()}
    assert "character.glb" in names
    assert not {"character.usdz", "character.usda", "textures"} & names, names
    report = json.loads((out / "report.json").read_text())
    assert report["assets"] == ["character.glb"]
    assert report["metrics"]["stretch"] is None  # measured on a UsdSkel asset only


def test_stretch_and_side_views(tmp_path):
    """report.json has the stretch of every clip of the written asset, the build prints one
    warning line when a clip tears (jump on the sample does, at the time of writing), and the
    preview ends with a row of three side views of the first clip."""
    out = tmp_path / "out"
    code, io_ = run_cli(build_args(out, *CHEAP, "--clips", "jump,idle", "--format", "usda"))
    assert code == 0, io_
    report = json.loads((out / "report.json").read_text())
    stretch = report["metrics"]["stretch"]
    assert list(stretch) == ["jump", "idle"]
    for clip in stretch.values():
        assert clip["max_edge_elongation_cm"] >= 0.0 and clip["edges"] > 1000
        assert 0 <= clip["edges_over_5cm"] < clip["edges"]
        assert clip["mesh"] == "/Character/Body" and len(clip["bones"]) == 2
    assert report["timings_s"]["stretch"] >= 0.0
    torn = [c for c, v in stretch.items() if v["max_edge_elongation_cm"] > WARN_CM]
    lines = [line for line in io_["err"].splitlines() if "warning:" in line]
    assert len(lines) == bool(torn), io_["err"]
    assert all(c in lines[0] for c in torn)
    printed = [line.split("warning: ", 1)[1] for line in lines]
    assert [n for n in report["notes"] if "tears" in n] == printed
    preview = cv2.imread(str(out / "preview.png"))
    row = preview[-360:]
    cells = np.split(row, 5, axis=1)
    assert [bool((c != 255).any()) for c in cells] == [True, True, True, False, False]
    assert all(np.any(c != 255, axis=2).mean() > 0.03 for c in cells[:3])  # figures, not text
    assert not (cells[0] == cells[1]).all()


def test_ar_scene(tmp_path):
    """--ar-scene adds scene.usdz (the character before its photo), validated for ARKit."""
    out = tmp_path / "out"
    cheap = [a for a in CHEAP if a != "--no-validate"]
    code, io_ = run_cli(build_args(out, *cheap, "--format", "usdz", "--ar-scene", "--quiet"))
    assert code == 0, io_
    report = json.loads((out / "report.json").read_text())
    assert report["assets"] == ["character.usdz", "scene.usdz"]
    assert report["validation"]["passed"] and report["validation"]["scene"]["profiles"] == ["arkit"]
    stage = Usd.Stage.Open(str(out / "scene.usdz"))
    assert stage.GetPrimAtPath("/Character/Backdrop").IsA(UsdGeom.Mesh)


# ---------------------------------------------------------------------------- bad input


def _write_png(path: Path, img: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), img)
    return path


def _mask() -> np.ndarray:
    return cv2.imread(str(MASK), cv2.IMREAD_GRAYSCALE)


def _inputs_blank(d: Path) -> list:
    photo = _write_png(d / "blank.png", np.full((768, 512, 3), 200, np.uint8))
    return ["build", photo]


def _inputs_feet_cut(d: Path) -> list:
    """The sample cropped just above the soles: the mask runs into the bottom border."""
    m = _mask()
    rows = np.flatnonzero(m.any(axis=1))
    cut = rows[-1] - 12
    photo = _write_png(d / "photo.png", cv2.imread(str(IMAGE))[:cut])
    mask = _write_png(d / "mask.png", m[:cut])
    return ["build", photo, "--annotations", KEYPOINTS, "--mask", mask]


def _inputs_two_people(d: Path) -> list:
    """The person plus a second large blob (a quarter of the person's area)."""
    m = _mask().copy()
    area = np.count_nonzero(m)
    side = int(np.sqrt(area / 4))
    m[20 : 20 + side, 5 : 5 + side // 2] = 255
    m[20 : 20 + side, -5 - side // 2 : -5] = 255
    return ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", _write_png(d / "m.png", m)]


def _inputs_thin_line(d: Path) -> list:
    m = np.zeros_like(_mask())
    rows = np.flatnonzero(_mask().any(axis=1))
    m[rows[0] : rows[-1], 255:257] = 255
    return ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", _write_png(d / "m.png", m)]


def _inputs_tiny_blob(d: Path) -> list:
    m = np.zeros_like(_mask())
    cv2.circle(m, (256, 400), 6, 255, -1)
    return ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", _write_png(d / "m.png", m)]


def _inputs_plain(d: Path) -> list:
    return ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", MASK]


#: (inputs, extra options, exit code of README's table, words the message must contain)
BAD = {
    "no_person": pytest.param(_inputs_blank, [], 5, "no person", marks=pytest.mark.slow),
    "two_components": (_inputs_two_people, [], 5, "component"),
    "feet_cut": (_inputs_feet_cut, [], 5, "bottom edge"),
    "thin_line": pytest.param(_inputs_thin_line, [], 5, "mask", marks=pytest.mark.slow),
    "tiny_blob": (_inputs_tiny_blob, [], 5, "mask"),
    "unknown_clip": (_inputs_plain, ["--clips", "moonwalk"], 2, "moonwalk"),
    "texture_not_pow2": (_inputs_plain, ["--texture-size", "1000"], 2, "power of two"),
    "missing_bvh": (_inputs_plain, ["--motion", "/nonexistent/x.bvh"], 3, "x.bvh"),
}


def _check_failure(code, io_, want_code, words, out: Path, inputs: list, before: dict):
    msg = io_["err"].strip()
    assert code == want_code, f"exit {code}, expected {want_code}: {msg}"
    assert msg.startswith("wakeup: error:"), msg
    assert "Traceback" not in io_["err"] + io_["fd"]
    assert words.lower() in msg.lower(), msg
    assert not out.exists(), "a failed build left its output folder"
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]
    assert not leftovers, f"temporary folders left beside the output: {leftovers}"
    after = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in before}
    assert after == before, "an input file was modified"


def _input_files(argv: list) -> list[Path]:
    return [Path(a) for a in argv if isinstance(a, Path) and Path(a).is_file()]


@pytest.mark.parametrize(
    ("make", "extra", "want", "words"),
    [BAD[k] for k in sorted(BAD)],
    ids=sorted(BAD),
)
def test_bad_input(make, extra, want, words, tmp_path):
    out = tmp_path / "result" / "out"
    out.parent.mkdir()
    # cheap options first: argparse lets the case's own options (e.g. --texture-size) win
    argv = [*make(tmp_path), "--out", out, "--quiet", *CHEAP, *extra]
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in _input_files(argv)}
    code, io_ = run_cli(argv)
    _check_failure(code, io_, want, words, out, argv, before)


@pytest.mark.slow
def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    """The asset fails its own validation after the assets were written into the temporary
    folder: exit 1, and neither the output folder nor the temporary folder remains."""
    import exporter.output

    def failing(folder, written, profiles):
        assert written and all((folder / w).is_file() for w in written)  # really half-done
        return {"passed": False, "failures": [{"rule": "test.rule"}], "profiles": [], "summary": {}}

    monkeypatch.setattr(exporter.output, "_validate", failing)
    out = tmp_path / "out"
    cheap = [a for a in CHEAP if a != "--no-validate"]
    code, io_ = run_cli(build_args(out, *cheap, "--quiet"))
    assert code == 1, io_
    assert "test.rule" in io_["err"] and "nothing was written" in io_["err"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_existing_output_without_overwrite(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, io_ = run_cli(build_args(out, *CHEAP, "--quiet"))
    assert code == 4, io_
    assert "--overwrite" in io_["err"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert (out / "keep.txt").read_text() == "mine"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


@pytest.mark.slow
def test_debug_folder_inside_the_replaced_output(tmp_path):
    # `--out OUT --overwrite --debug-dir OUT/debug`: the pictures belong to the new output,
    # not to the old one that the new output replaces
    out = tmp_path / "out"
    (out / "debug").mkdir(parents=True)
    (out / "debug" / "stale.png").write_bytes(b"old")
    code, io_ = run_cli(build_args(out, *CHEAP, "--overwrite", "--debug-dir", out / "debug"))
    assert code == 0, io_
    names = {p.name for p in (out / "debug").iterdir()} if (out / "debug").is_dir() else set()
    assert "stale.png" not in names, names
    assert any(n.endswith("_photo.png") for n in names), names
    assert any(n.endswith("_mesh_front.png") for n in names), names
    assert (out / "character.usdz").is_file()


def test_unwritable_output(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "out"
    code, io_ = run_cli(build_args(out, *CHEAP, "--quiet"))
    assert code == 4, io_
    assert "not writable" in io_["err"] or "cannot write" in io_["err"], io_["err"]
    assert blocker.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, io_ = run_cli(build_args(ro / "out", *CHEAP, "--quiet"))
        assert code == 4, io_
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)
