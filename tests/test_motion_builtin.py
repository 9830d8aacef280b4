"""Built-in procedural clips: looping seams, planted feet, every rig, options."""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_support import photo_pose_skeleton, template_skeleton

from exporter.body.macros import ShapeParams
from exporter.body.template import load_template
from exporter.errors import UsageError
from exporter.motion import (
    BUILTIN_CLIPS,
    MotionOptions,
    builtin_clip,
    clip_foot_metrics,
    clips_from_options,
)
from exporter.motion.bake import clip_world, seam_degrees
from exporter.motion.rotations import quat_angle

RIGS = {
    "template": template_skeleton,
    "photo_pose": photo_pose_skeleton,
    "tall_heavy": lambda: load_template().shape(ShapeParams(height=1.0, weight=1.0)).skeleton(),
    "child": lambda: load_template().shape(ShapeParams(age=0.1875, height=0.2)).skeleton(),
}
ROOT_MOTION = MotionOptions(root="root-motion")


def test_names():
    assert BUILTIN_CLIPS == ("run", "walk", "jump", "idle")


@pytest.mark.parametrize("rig", sorted(RIGS))
@pytest.mark.parametrize("name", BUILTIN_CLIPS)
def test_clip_loops_and_feet_stay_planted(name, rig):
    sk = RIGS[rig]()
    clip = builtin_clip(name, sk, options=ROOT_MOTION)
    assert clip.name == name and clip.loop and clip.fps == 30
    assert clip.rotations.shape == (clip.frame_count, len(sk.names), 4)
    assert np.isfinite(clip.rotations).all() and np.isfinite(clip.translations).all()
    assert seam_degrees(clip) < 2.0
    m = clip_foot_metrics(clip, sk)
    assert m["sliding_cm_per_contact_frame"] < 0.5, m
    assert m["penetration_cm_max"] < 0.5, m
    assert m["contact_frames"] > 0
    # The clip really moves: joints rotate by tens of degrees over the cycle.
    swing = np.degrees(quat_angle(clip.rotations, clip.rotations[:1]).max())
    assert swing > (5 if name == "idle" else 30)


@pytest.mark.parametrize("name", ["run", "walk"])
def test_gaits_travel_forward_and_alternate(name):
    sk = template_skeleton()
    clip = builtin_clip(name, sk, options=ROOT_MOTION)
    w = clip_world(clip, sk)[:, :, :3, 3]
    i = {n: k for k, n in enumerate(sk.names)}
    speed = (w[-1, i["pelvis"], 2] - w[0, i["pelvis"], 2]) / clip.duration
    assert (2.5 < speed < 4.5) if name == "run" else (0.9 < speed < 1.6)
    assert abs(w[-1, i["pelvis"], 0] - w[0, i["pelvis"], 0]) < 0.01  # straight ahead (+Z)
    # The feet alternate: left ahead half the cycle, right ahead the other half.
    ahead = w[:-1, i["foot_l"], 2] > w[:-1, i["foot_r"], 2]
    assert 0.3 < ahead.mean() < 0.7
    # Arms swing opposite to the legs.
    arm = w[:-1, i["hand_l"], 2] - w[:-1, i["pelvis"], 2]
    leg = w[:-1, i["foot_l"], 2] - w[:-1, i["pelvis"], 2]
    assert np.corrcoef(arm, leg)[0, 1] < -0.3
    if name == "run":  # flight phases: both feet off the ground at once
        low = np.minimum(w[:, i["ball_l"], 1], w[:, i["ball_r"], 1])
        assert (low > 0.05).any()


def test_jump_leaves_the_ground_and_lands_in_place():
    sk = template_skeleton()
    clip = builtin_clip("jump", sk, options=ROOT_MOTION)
    w = clip_world(clip, sk)[:, :, :3, 3]
    i = {n: k for k, n in enumerate(sk.names)}
    feet = np.minimum(w[:, i["ball_l"], 1], w[:, i["ball_r"], 1])
    assert feet.max() > 0.2
    assert np.abs(w[-1, i["pelvis"]] - w[0, i["pelvis"]]).max() < 1e-3
    assert w[:, i["pelvis"], 1].min() < w[0, i["pelvis"], 1] - 0.1  # crouch


def test_in_place_is_the_default_and_root_motion_moves_the_root():
    sk = template_skeleton()
    ip = builtin_clip("walk", sk)
    rm = builtin_clip("walk", sk, options=ROOT_MOTION)
    root = sk.names.index("Root")
    assert np.allclose(ip.translations[:, root], sk.rest_local[root, :3, 3])
    assert rm.translations[-1, root, 2] - rm.translations[0, root, 2] > 1.0
    assert np.allclose(ip.rotations, rm.rotations)


def test_frame_rate_and_bad_names():
    sk = template_skeleton()
    c60 = builtin_clip("run", sk, fps=60)
    c30 = builtin_clip("run", sk, fps=30)
    assert c60.fps == 60 and abs(c60.duration - c30.duration) < 1 / 30
    assert seam_degrees(c60) < 2.0
    with pytest.raises(UsageError, match=r"unknown built-in clip 'dance'.*run, walk, jump, idle"):
        builtin_clip("dance", sk)
    with pytest.raises(UsageError, match="frame rate"):
        builtin_clip("run", sk, fps=0)


def test_deterministic():
    sk = template_skeleton()
    a, b = builtin_clip("run", sk), builtin_clip("run", sk)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(
        a.translations, b.translations
    )


def test_clips_from_options(tmp_path):
    from testdata import MOCAP

    sk = template_skeleton()
    default = clips_from_options(sk)
    assert [c.name for c in default] == ["run"]  # the paper's default
    clips = clips_from_options(
        sk, [MOCAP / "fair_dab.bvh", MOCAP / "fair_dab.bvh"], "walk,idle", MotionOptions(fps=24)
    )
    assert [c.name for c in clips] == ["fair_dab", "fair_dab_2", "walk", "idle"]
    assert all(c.fps == 24 for c in clips)
    with pytest.raises(UsageError, match="unknown clip 'swim'"):
        clips_from_options(sk, [], ["swim"])
    fixed = clips_from_options(sk, [], ["walk"], MotionOptions(fix_joints=("arm_l",)))[0]
    j = sk.names.index("upperarm_l")
    assert np.degrees(quat_angle(fixed.rotations[:, j], fixed.rotations[:1, j]).max()) < 0.05


@pytest.mark.parametrize("name", BUILTIN_CLIPS)
def test_a_rig_placed_elsewhere_animates_the_same_there(name):
    """Photo rigs live where the photo camera put them: clips follow the rig's rest spot."""
    from exporter.body.skinning import forward_kinematics
    from exporter.character import Skeleton

    sk = template_skeleton()
    shift = np.array([0.3, -0.9, 2.0])
    local = sk.rest_local.copy()
    local[0, :3, 3] += shift
    moved = Skeleton(sk.names, sk.parents, forward_kinematics(sk.parents, local), local)
    a = clip_world(builtin_clip(name, sk), sk)[:, :, :3, 3]
    b = clip_world(builtin_clip(name, moved), moved)[:, :, :3, 3]
    assert np.abs(b - a - shift).max() < 1e-5
