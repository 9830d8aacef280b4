"""`wakeup build --labels`: the user's corrected body label map (the editor's labels.png).

Read at photo size and resampled nearest-neighbour into the working frame; inside the person
mask its labels replace L_init (and stay in the final L), and the occlusion stage then always
runs, so an arm painted over the torso is rebuilt as its own part. A bad file is an InputError
(exit 3) before the fit, with nothing written.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from exporter.body.parts import PART_INDEX, PART_NAMES
from exporter.body.template import load_template
from exporter.cli import main
from exporter.maps import label_map, render
from exporter.occlusion import body_layout
from exporter.occlusion.label_image import encode_labels, read_labels
from exporter.occlusion.labels import initial_labels
from exporter.surface.working import WorkingFrame, labels_to_working

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
IMAGE, KEYPOINTS, MASK = SAMPLE / "image.png", SAMPLE / "keypoints.json", SAMPLE / "mask.png"
ARM_R, TORSO = PART_INDEX["arm_r"], PART_INDEX["torso"]


def _frame(x0: float, y0: float, scale: float, width: int, height: int) -> WorkingFrame:
    return WorkingFrame(x0, y0, scale, width, height, camera=None)  # camera unused here


def test_read_and_resample_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    h, w = 90, 60
    labels = rng.integers(-1, len(PART_NAMES), size=(h, w)).astype(np.int16)
    path = tmp_path / "labels.png"
    path.write_bytes(encode_labels(labels))
    back = read_labels(path, (w, h))
    assert back.dtype == np.int16 and np.array_equal(back, labels)

    # scale 1 with an integer offset: the working image is exactly a crop, -1 outside
    work = labels_to_working(back, _frame(10.0, -5.0, 1.0, 40, 30))
    assert work.dtype == np.int16 and work.shape == (30, 40)
    assert np.array_equal(work[5:, :], labels[:25, 10:50])
    assert (work[:5] == -1).all()

    # any scale: every working pixel takes the label of the photo pixel under its centre
    for x0, y0, s in ((3.3, 7.1, 0.5), (-2.2, 1.4, 1.7), (0.3, 0.2, 2.0)):
        f = _frame(x0, y0, s, 50, 70)
        work = labels_to_working(back, f)
        u, v = np.meshgrid(np.arange(f.width), np.arange(f.height))
        px = np.floor((u + 0.5) / s + x0).astype(int)
        py = np.floor((v + 0.5) / s + y0).astype(int)
        inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
        want = np.full(work.shape, -1, np.int16)
        want[inside] = labels[py[inside], px[inside]]
        assert np.array_equal(work, want), (x0, y0, s)
        assert set(np.unique(work)) <= set(range(-1, len(PART_NAMES)))  # never blended


@pytest.fixture(scope="module")
def hanging_arms():
    """The template with its arms hanging beside the body (no arm crosses it)."""
    import bench_occlusion as b

    t = load_template()
    _, _, _, pts = b.posed(
        b.ShapeParams(), {"upperarm_l": (0.0, 0.0, 0.3), "upperarm_r": (0.0, 0.0, -0.3)}
    )
    view = render(pts, t.faces, b.camera_for(pts, 160, 320))
    l_smpl = label_map(view, t.part_labels)
    image = np.where((l_smpl >= 0)[..., None], b.PART_COLOURS[np.maximum(l_smpl, 0)], 235)
    return image.astype(np.uint8), view, t.part_labels


def test_body_layout_uses_the_user_labels(hanging_arms):
    image, view, vertex_labels = hanging_arms
    mask = view.mask
    plain = body_layout(image, mask, view, vertex_labels)
    assert not plain.occluded  # nothing to do without the user's labels
    l_init = initial_labels(mask, label_map(view, vertex_labels), len(PART_NAMES))
    assert np.array_equal(plain.initial, l_init)

    # the user paints a forearm band across the belly as arm_r and leaves the head unlabelled
    user = l_init.copy()
    band = np.zeros(mask.shape, np.uint8)
    rows, cols = np.nonzero(l_init == TORSO)
    cy, cx = int(rows.mean()), int(cols.mean())
    cv2.line(band, (cx - 14, cy + 6), (cx + 14, cy - 6), 1, 6)
    painted = (band > 0) & (l_init == TORSO)
    assert painted.sum() > 100
    user[painted] = ARM_R
    user[l_init == PART_INDEX["head"]] = -1
    user[~mask] = ARM_R  # outside the person: ignored
    given = mask & (user >= 0)

    lay = body_layout(image, mask, view, vertex_labels, labels=user)
    assert np.array_equal(lay.initial[given], user[given])
    assert np.array_equal(lay.labels[given], user[given])  # the colour MRF keeps them
    free = mask & ~given
    assert np.array_equal(lay.initial[free], l_init[free])  # unlabelled: the MRF's L_init
    assert (lay.labels[~mask] == -1).all() and (lay.initial[~mask] == -1).all()
    # the occlusion stage ran and rebuilt the painted band as an arm part of its own
    assert lay.occluded and lay.occlusion.any()
    arm_parts = [p for p in lay.parts if p.labels == (ARM_R,)]
    assert any((p.mask & painted).sum() > 0.9 * painted.sum() for p in arm_parts)
    body = next(p for p in lay.parts if p.name == "body")
    assert ARM_R not in body.labels  # (its mask is the completed B, torso behind the band)

    with pytest.raises(ValueError):
        body_layout(image, mask, view, vertex_labels, labels=user[:-1])


def _labels_file(path: Path, rgb: np.ndarray) -> Path:
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return path


def _bad_wrong_size(tmp_path: Path) -> Path:
    return _labels_file(tmp_path / "small.png", np.zeros((384, 256, 3), np.uint8))


def _bad_colour(tmp_path: Path) -> Path:
    rgb = np.zeros((768, 512, 3), np.uint8)
    rgb[300:320, 200:220] = (255, 0, 255)  # magenta is no part
    return _labels_file(tmp_path / "magenta.png", rgb)


def _bad_missing(tmp_path: Path) -> Path:
    return tmp_path / "nowhere" / "labels.png"


def _bad_not_image(tmp_path: Path) -> Path:
    p = tmp_path / "labels.png"
    p.write_text("not a picture")
    return p


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (_bad_wrong_size, "256x384"),
        (_bad_colour, "palette"),
        (_bad_missing, "does not exist"),
        (_bad_not_image, "cannot be read"),
    ],
    ids=["wrong_size", "unknown_colour", "missing", "not_an_image"],
)
def test_cli_rejects_a_bad_labels_file(make, words, tmp_path, capsys):
    labels = make(tmp_path)
    out = tmp_path / "result" / "out"
    out.parent.mkdir()
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (labels, IMAGE, MASK)
              if p.is_file()}  # fmt: skip
    argv = ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", MASK, "--labels", labels,
            "--out", out, "--quiet", "--no-validate", "--texture-size", "256"]  # fmt: skip
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 3, err
    assert err.startswith("wakeup: error:") and words in err, err
    assert "Traceback" not in err
    assert list(out.parent.iterdir()) == [], "a rejected build wrote something"
    assert {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in before} == before


def test_labels_is_a_build_option_only():
    with pytest.raises(SystemExit):
        main(["demo", "--labels", "x.png", "--out", "/nonexistent/out"])


@pytest.mark.slow
def test_build_with_an_arm_painted_over_the_torso(tmp_path):
    """labels.png = the template's projected labels (as the editor makes them) with a forearm
    band painted as arm_r across the torso: the build succeeds and rebuilds it as a part."""
    from exporter.body.fit import fit_body
    from exporter.editor.session import template_labels
    from exporter.photo import analyze
    from exporter.pipeline import BuildOptions, build

    subject = analyze(IMAGE, annotations=KEYPOINTS, mask=MASK).subject
    template = load_template()
    labels = template_labels(fit_body(subject, template), template, subject.mask)
    band = np.zeros(labels.shape, np.uint8)
    cv2.line(band, (300, 330), (215, 290), 1, 22)  # a forearm across the belly
    painted = (band > 0) & (labels == TORSO)
    assert painted.sum() > 1500
    labels[painted] = ARM_R
    path = tmp_path / "labels.png"
    path.write_bytes(encode_labels(labels))

    out = tmp_path / "out"
    argv = ["build", IMAGE, "--annotations", KEYPOINTS, "--mask", MASK, "--labels", path,
            "--out", out, "--quiet", "--texture-size", "256", "--format", "glb",
            "--no-validate"]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    assert (out / "character.glb").stat().st_size > 10_000

    # the same build in-process: the band is its own arm part, apart from the body part
    result = build(IMAGE, BuildOptions(annotations=KEYPOINTS, mask=MASK, labels=path,
                                       texture_size=256))  # fmt: skip
    layout = result.recon.layout
    frame = result.recon.frame
    band_w = labels_to_working(np.where(painted, ARM_R, -1), frame) == ARM_R
    assert layout.occluded
    assert np.array_equal(layout.labels[band_w & result.recon.mask], np.full(
        int((band_w & result.recon.mask).sum()), ARM_R))  # fmt: skip
    arm_parts = [p for p in layout.parts if p.labels == (ARM_R,)]
    assert any((p.mask & band_w).sum() > 0.9 * band_w.sum() for p in arm_parts)
    assert ARM_R not in next(p for p in layout.parts if p.name == "body").labels
    assert result.metrics["silhouette_iou"] > 0.95
