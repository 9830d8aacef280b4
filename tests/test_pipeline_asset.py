"""The photo-built character of the shipped sample as an animated asset.

Built once per session through `exporter.pipeline.build` with every built-in clip and every
BVH of tests/data/mocap (and the generated CC-rig clip) retargeted, then: skinning sanity
over every frame of every clip (no vertex more than 0.5 m from its bind-pose position
relative to its main bone), `pxr.UsdValidation` without errors on the written .usda and
.usdz, and `UsdSkel.Cache` evaluating the written stage like our own linear blend skinning.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd
from test_usd_support import our_skinned_points, usd_skinned_points, validation_errors
from testdata import mocap_files

from exporter.body.skinning import forward_kinematics, skin_points
from exporter.motion.bake import clip_locals
from exporter.motion.frames import clip_stretch
from exporter.pipeline import BuildOptions, build
from exporter.usd import ExportOptions, write_character

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"
BVHS = tuple(mocap_files())
BUILTIN = ("run", "walk", "jump", "idle")
MAX_DEVIATION_M = 0.5


@lru_cache(maxsize=1)
def sample_build():
    """The sample person with every clip (small texture: this module is about motion)."""
    assert len(BVHS) >= 8, f"the mocap of tests/data is incomplete: {BVHS}"
    options = BuildOptions(
        annotations=SAMPLE / "keypoints.json",
        mask=SAMPLE / "mask.png",
        motion_paths=BVHS,
        clip_names=BUILTIN,
        texture_size=256,
    )
    return build(SAMPLE / "image.png", options)


@pytest.fixture(scope="module")
def character():
    return sample_build().character


def _rigid_deviation_reference(character, clip, frames) -> float:
    """The definition, written out the slow way: each vertex's bind position in its main
    bone's frame, carried by that bone, against the skinned position."""
    sk = character.skeleton
    pts = np.asarray(character.mesh.points, np.float64)
    main = character.skin.indices[:, 0]
    rel = np.einsum("vij,vj->vi", np.linalg.inv(sk.bind_world[main]), np.c_[pts, np.ones(len(pts))])
    world = forward_kinematics(sk.parents, clip_locals(clip))
    worst = 0.0
    for t in frames:
        skinned = skin_points(pts, character.skin, sk.bind_world, world[t])
        rigid = np.einsum("vij,vj->vi", world[t][main], rel)[:, :3]
        worst = max(worst, float(np.linalg.norm(skinned - rigid, axis=1).max()))
    return worst


def test_every_clip_every_frame_stays_near_its_bone(character, capsys):
    names = [c.name for c in character.clips]
    assert len(names) == len(BVHS) + len(BUILTIN), names
    stretch = clip_stretch(character)
    assert set(stretch) == set(names)
    with capsys.disabled():
        print("\n[clip stretch] largest vertex distance from its rigid main-bone position")
        for c in character.clips:
            print(f"  {c.name:28s} {c.frame_count:5d} frames  {stretch[c.name]:.3f} m")
    bad = {k: v for k, v in stretch.items() if not v < MAX_DEVIATION_M}
    assert not bad, f"vertices leave their bone's neighbourhood: {bad}"
    # the fast path agrees with the definition written out, on frames of the worst clip
    worst = max(character.clips, key=lambda c: stretch[c.name])
    frames = np.linspace(0, worst.frame_count - 1, 9).round().astype(int)
    sub = dataclasses.replace(
        worst,
        rotations=worst.rotations[frames],
        translations=worst.translations[frames],
        scales=None if worst.scales is None else worst.scales[frames],
    )
    fast = clip_stretch(dataclasses.replace(character, clips=(sub,)))[worst.name]
    ref = _rigid_deviation_reference(character, worst, frames)
    assert abs(fast - ref) < 1e-4
    assert fast <= stretch[worst.name] + 1e-4


def test_stretch_measure_can_fail(character):
    """A clip that stretches one knee by 2 m on one frame must be caught."""
    run = next(c for c in character.clips if c.name == "run")
    t = run.translations.copy()
    t[run.frame_count // 2, character.skeleton.names.index("calf_l"), 1] += 2.0
    broken = dataclasses.replace(run, translations=t)
    assert clip_stretch(dataclasses.replace(character, clips=(run,)))["run"] < MAX_DEVIATION_M
    assert clip_stretch(dataclasses.replace(character, clips=(broken,)))["run"] > MAX_DEVIATION_M


def test_report_metrics(character):
    m = sample_build().metrics
    assert m["silhouette_iou"] >= 0.97
    assert set(m["clip_max_deviation_m"]) == {c.name for c in character.clips}


@pytest.fixture(scope="module")
def written(character, tmp_path_factory):
    folder = tmp_path_factory.mktemp("asset")
    return {
        ext: write_character(character, folder / f"character{ext}", ExportOptions())
        for ext in (".usda", ".usdz")
    }


@pytest.mark.parametrize("ext", [".usda", ".usdz"])
def test_usd_validation_no_errors(written, ext):
    assert validation_errors(written[ext]) == []


def test_usdskel_cache_matches_our_skinning(character, written):
    stage = Usd.Stage.Open(str(written[".usda"]))
    clip = character.clips[0]  # the default variant binds the first clip
    for f in sorted({0, clip.frame_count // 3, clip.frame_count // 2, clip.frame_count - 1}):
        usd = usd_skinned_points(stage, f)
        assert np.isfinite(usd).all()
        ours = our_skinned_points(character, clip, f, ExportOptions())
        assert np.abs(usd - ours).max() < 1e-4, f"frame {f} of {clip.name}"
