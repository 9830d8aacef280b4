"""Drawings the photo room must take, and the side view it must still refuse.

- An AnimatedDrawings `char_cfg.yaml` with its mask is enough: the format has no head joint,
  and its "neck" is wherever the annotator put it (AnimatedDrawings' own converter writes the
  detector's nose there); the head is the mask above it (`keypoints.head_above_neck`).
- A frontal pencil stick figure (tests/data/synthetic/stick_figure, made by
  tools/make_stick_figure.py) is not a side view: its shoulders are close because it is drawn
  so, and its torso in the mask is a line. Its single-stroke limbs are kept as tubes.
- A real side view (the template rendered from its side) is still refused.
"""

from __future__ import annotations

import json
import sys

import cv2
import numpy as np
import pytest
import yaml
from testdata import DRAWINGS, REPO, SYNTHETIC

from exporter.body.parts import PART_INDEX
from exporter.body.stroke_labels import stroke_labels
from exporter.errors import OperatingRangeError
from exporter.photo import keypoints as kpt
from exporter.photo.analyze import analyze
from exporter.photo.checks import check_operating_range, drawn_as_line, torso_width
from exporter.photo.mask import TUBE_WIDTH, skeleton_image
from exporter.pipeline import BuildOptions, build
from exporter.png import encode_png
from exporter.usd import write_character
from exporter.usd.stretch import WARN_CM, measure_stretch

sys.path.insert(0, str(REPO / "tools"))

import make_stick_figure as sf
import make_synthetic as ms

AD_ITEMS = sorted(DRAWINGS.glob("ad_char*"))
STICK = SYNTHETIC / "stick_figure"


def _head_top_ok(subject) -> None:
    top, neck = subject.keypoint("head_top"), subject.keypoint("neck")
    assert top[2] > 0 and top[1] < neck[1]
    x, y = top[:2].astype(int)
    assert subject.mask[max(0, y - 2) : y + 3, max(0, x - 2) : x + 3].any()


@pytest.mark.parametrize("d", AD_ITEMS, ids=lambda d: d.name)
def test_char_cfg_with_its_mask_analyses_like_the_keypoints_file(d):
    """The char_cfg.yaml alone (no keypoints.json) gives the same subject, head included."""
    a = analyze(d / "image.png", d / "char_cfg.yaml", d / "mask.png").subject
    b = analyze(d / "image.png", d / "keypoints.json", d / "mask.png").subject
    np.testing.assert_array_equal(a.keypoints, b.keypoints)
    np.testing.assert_array_equal(a.mask, b.mask)
    _head_top_ok(a)


def _animated_drawings_config(s: ms.Synthetic) -> dict:
    """The char_cfg.yaml AnimatedDrawings' converter writes from COCO keypoints (its
    examples/image_to_annotations.py: root and hip = mid-hips, torso = mid-shoulders,
    neck = nose, hands = wrists, feet = ankles)."""

    def at(*names: str) -> list[int]:
        return [round(float(v)) for v in np.mean([s.keypoints[kpt.INDEX[n], :2] for n in names], 0)]

    joints = {"root": at("left_hip", "right_hip"), "hip": at("left_hip", "right_hip")}
    joints |= {"torso": at("left_shoulder", "right_shoulder"), "neck": at("nose")}
    for side in ("left", "right"):
        for ad, coco in (
            ("shoulder", "shoulder"),
            ("elbow", "elbow"),
            ("hand", "wrist"),
            ("hip", "hip"),
            ("knee", "knee"),
            ("foot", "ankle"),
        ):
            joints[f"{side}_{ad}"] = at(f"{side}_{coco}")
    h, w = s.mask.shape
    return {
        "width": w,
        "height": h,
        "skeleton": [{"loc": v, "name": n, "parent": None} for n, v in joints.items()],
    }


@pytest.mark.parametrize("pose", ["natural", "arms_raised"])
def test_char_cfg_of_a_realistic_body_finds_its_head_in_the_mask(pose, tmp_path):
    """An adult's nose-to-crown is about 0.065 of its height: with the converter's "neck" on
    the nose the head was refused ("no head found"). Raised hands above the neck are not the
    head."""
    s = ms.synthetic(pose, size=(400, 600))
    (tmp_path / "char_cfg.yaml").write_text(yaml.safe_dump(_animated_drawings_config(s)))
    cv2.imwrite(str(tmp_path / "image.png"), s.image[..., ::-1])
    cv2.imwrite(str(tmp_path / "mask.png"), s.mask.astype(np.uint8) * 255)
    got = analyze(tmp_path / "image.png", tmp_path / "char_cfg.yaml", tmp_path / "mask.png")
    _head_top_ok(got.subject)
    truth = s.keypoints[kpt.INDEX["head_top"], :2]
    err = np.hypot(*(got.subject.keypoint("head_top")[:2] - truth))
    assert err < 0.02 * kpt.person_height(s.keypoints), err


def test_a_real_side_view_is_still_refused():
    """The template seen from its side: close shoulders and hips and a torso as deep as a
    body's in the mask. Seen from the front, the same body passes."""
    side = ms.synthetic("natural", size=(400, 600), yaw_deg=90.0)
    kp = kpt.estimate_head_top(side.keypoints, side.mask)
    assert not drawn_as_line(kp, side.mask)
    with pytest.raises(OperatingRangeError, match="turned sideways"):
        check_operating_range(kp, side.mask)
    front = ms.synthetic("natural", size=(400, 600))
    warnings = check_operating_range(kpt.estimate_head_top(front.keypoints, front.mask), front.mask)
    assert not any("turned" in w for w in warnings)


def test_the_stick_figure_generator_rewrites_the_shipped_bytes():
    image, doc = sf.stick_figure()
    assert (STICK / "image.png").read_bytes() == encode_png(image)
    assert json.loads((STICK / "keypoints.json").read_text()) == doc


def test_a_stick_figure_is_not_a_side_view_and_keeps_its_limbs():
    result = analyze(STICK / "image.png", STICK / "keypoints.json")
    s = result.subject
    assert result.mask_source == "drawing strokes"
    assert not any("turned" in w for w in s.warnings)
    kp = s.keypoints
    assert drawn_as_line(kp, s.mask)
    # shoulders this close refuse a body whose torso in the mask is as wide as a real one's
    shoulders = np.hypot(
        *(kp[kpt.INDEX["left_shoulder"], :2] - kp[kpt.INDEX["right_shoulder"], :2])
    )
    assert shoulders < 0.2 * np.hypot(*(kp[kpt.INDEX["neck"], :2] - kp[kpt.INDEX["mid_hip"], :2]))
    # every limb bone lies in the mask, and the torso is a tube about TUBE_WIDTH wide
    bones = skeleton_image(s.mask.shape, kp, min_conf=0.0, thickness=1)
    assert s.mask[bones].mean() > 0.99
    height = kpt.person_height(kp)
    assert 0.8 * TUBE_WIDTH * height < torso_width(kp, s.mask) < 1.6 * TUBE_WIDTH * height


def _on_bone(kp: np.ndarray, a: str, b: str) -> np.ndarray:
    """(N, 2) points along the keypoints' bone a -> b, its ends left out."""
    t = np.linspace(0.1, 0.9, 9)[:, None]
    return kp[kpt.INDEX[a], :2] + t * (kp[kpt.INDEX[b], :2] - kp[kpt.INDEX[a], :2])


def _labels_at(labels: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return labels[np.round(xy[:, 1]).astype(int), np.round(xy[:, 0]).astype(int)]


#: Keypoint pairs of the stick figure's strokes and the part each is labelled.
STROKE_PARTS = (
    ("left_shoulder", "left_elbow", "arm_l"),
    ("right_shoulder", "right_elbow", "arm_r"),
    ("left_elbow", "left_wrist", "arm_l"),
    ("left_hip", "left_knee", "leg_l"),
    ("right_knee", "right_ankle", "leg_r"),
    ("neck", "mid_hip", "torso"),
)


def test_the_stick_figures_pixels_are_labelled_by_their_drawn_bone():
    """The upper arms, which run beside the lower head, are arm pixels (the template's head
    label covered them); the head disk is the head's."""
    s = analyze(STICK / "image.png", STICK / "keypoints.json").subject
    labels = stroke_labels(s.mask, s.keypoints)
    assert np.array_equal(labels >= 0, s.mask)
    for a, b, part in STROKE_PARTS:
        assert (_labels_at(labels, _on_bone(s.keypoints, a, b)) == PART_INDEX[part]).all(), a
    nose = s.keypoint("nose")[:2]
    head = _labels_at(labels, nose + np.array([[0.0, -50.0], [-45.0, 0.0], [45.0, 0.0]]))
    assert (head == PART_INDEX["head"]).all()


def test_the_stick_figures_head_label_stays_in_the_drawn_head():
    """No head pixel lies outside the drawn head circle's mask: the neck stroke's top and the
    mask between the head and the arm roots are the neck's and the arms'. Labelled head (a
    nose-centred disk, the head winning wherever no bone was nearer), 901 pixels reached up
    to 13 px beyond it and were built as flaps hanging under the head in motion."""
    s = analyze(STICK / "image.png", STICK / "keypoints.json").subject
    labels = stroke_labels(s.mask, s.keypoints)
    centre = np.array(sf.JOINTS["head"], np.float64)
    # the mask's reach from the drawn circle's centre: its radius, the stroke and the margin
    reach = max(
        kpt.inside_run(s.mask, centre, np.array(d), s.mask.shape[0])
        for d in ((0.0, -1.0), (-1.0, 0.0), (1.0, 0.0))
    )
    rows, cols = np.nonzero(labels == PART_INDEX["head"])
    beyond = np.hypot(cols - centre[0], rows - centre[1]) > reach + 1.0
    assert not beyond.any(), int(beyond.sum())


#: Torso and leg segments whose cross-section is measured halfway along (joint pairs).
TUBES = (("spine_01", "spine_03"), ("thigh_l", "calf_l"), ("calf_r", "foot_r"))


@pytest.mark.slow
def test_the_stick_figure_builds_as_a_thin_limbed_character(tmp_path):
    """Built, the stick figure faces the camera, meets the silhouette, texture and stretch
    bars, its shoulder joints are the drawn shoulders, and its torso and legs are thin tubes:
    a few centimetres across, about as deep as wide."""
    # the default texture size: the PSNR bar is met there, not at the tests' small 256
    result = build(
        STICK / "image.png",
        BuildOptions(
            clip_names=("run", "walk", "jump", "idle"), annotations=STICK / "keypoints.json"
        ),
    )
    m = result.metrics
    assert m["silhouette_iou"] >= 0.97 and m["texture"]["psnr_db"] >= 28.0
    # a grey pencil drawing (channels within 8 levels) gives a grey texture: the fills invent
    # no colour (a red smear on the back of the head, 185 levels, before `within_source_chroma`;
    # 15 after it, from the atlas's cubic upsampling)
    atlas = result.character.material.base_color_texture[..., :3].astype(int)
    assert np.ptp(atlas, axis=2).max() <= 20
    stretch = measure_stretch(write_character(result.character, tmp_path / "c.usdc"))
    assert max(c.max_edge_elongation_cm for c in stretch.clips) <= WARN_CM
    # the occlusion stage's labels follow the strokes: the upper arms are arm pixels, built
    # into the arm parts (labelled head by the template, they were built into the head)
    layout, frame = result.recon.layout, result.recon.frame
    for a, b, part in STROKE_PARTS[:2]:
        on = frame.to_working(_on_bone(result.subject.keypoints, a, b))
        assert (_labels_at(layout.labels, on) == PART_INDEX[part]).all(), a
    assert {p.name for p in layout.parts} >= {"arm_l", "arm_r"}
    facing = result.character.camera.world_from_camera[:3, 2] @ (0.0, 0.0, 1.0)
    assert facing > np.cos(np.radians(20.0))  # the camera sees the body's front
    points, sk = result.character.mesh.points, result.character.skeleton
    names = list(sk.names)
    # the arms turn about the drawn shoulders (`body.stroke_joints`; fitted: 52-54 px off)
    kp, cam = result.subject.keypoints, result.character.camera
    for side in ("l", "r"):
        at = cam.project(sk.bind_world[names.index(f"upperarm_{side}"), None, :3, 3])[0]
        drawn = kp[kpt.INDEX[("left" if side == "l" else "right") + "_shoulder"], :2]
        assert np.hypot(*(at - drawn)) < 0.5
    for a, b in TUBES:
        mid = (sk.bind_world[names.index(a)][:3, 3] + sk.bind_world[names.index(b)][:3, 3]) / 2
        ring = points[
            (np.abs(points[:, 1] - mid[1]) < 0.01) & (np.abs(points[:, 0] - mid[0]) < 0.12)
        ]
        wide, deep = np.ptp(ring[:, 0]), np.ptp(ring[:, 2])
        assert wide < 0.1 and 0.6 < deep / wide < 1.6, (a, b, wide, deep)
