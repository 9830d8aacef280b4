"""Retargeting BVH onto the game_engine rig: bone directions, rest poses, dialects, units,
root scaling, resampling, trimming, root modes, fixed joints, foot contact, loops."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_motion_support import (
    LIMBS,
    MOCAP_FILES,
    photo_pose_skeleton,
    rename,
    template_skeleton,
)
from testdata import MOCAP

from exporter.body.macros import ShapeParams
from exporter.body.template import load_template
from exporter.errors import InputError, UsageError
from exporter.motion import MotionOptions, bvh_clip, clip_foot_metrics, source_foot_metrics
from exporter.motion.bake import clip_world, seam_degrees
from exporter.motion.bvh import Bvh, format_bvh, read_bvh
from exporter.motion.clips import load_source, retarget_prepared
from exporter.motion.dialects import detect_dialect
from exporter.motion.rotations import angle_between, quat_angle

DIALECT = {
    "cmu_jumping_jacks": "cmu_3dsmax",
    "cmu_131_03_hop": "cmu_3dsmax",
    "cmu_12_01_walk": "cmu",
    "reallusion_cc_walk": "reallusion_cc",
    "fair_wave_hello": "fair",
    "fair_jumping": "fair",
    "fair_dab": "fair",
    "fair_zombie_walk": "fair",
}
NO_LOOP = MotionOptions(loop="off", root="root-motion")


def limb_errors(path, skeleton, options=NO_LOOP, bvh: Bvh | None = None, tmp=None):
    """Mean angle (degrees, over frames) between target and source bone directions per limb."""
    if bvh is not None:
        path = tmp / "edited.bvh"
        path.write_text(format_bvh(bvh, decimals=7))
    prep = load_source(path, options)
    clip, _ = retarget_prepared(prep, skeleton, options, "t")
    tw = clip_world(clip, skeleton)[:, :, :3, 3]
    sw = prep.world.world[:, :, :3, 3]
    j, i = prep.jmap.joints, {n: k for k, n in enumerate(skeleton.names)}
    return {
        a: float(
            np.degrees(angle_between(tw[:, i[b]] - tw[:, i[a]], sw[:, j[b]] - sw[:, j[a]])).mean()
        )
        for a, b in LIMBS
    }, clip


@pytest.mark.parametrize("path", MOCAP_FILES, ids=lambda p: p.stem)
@pytest.mark.parametrize("rig", ["template", "photo_pose"])
def test_limb_directions_follow_the_source(path, rig):
    skeleton = template_skeleton() if rig == "template" else photo_pose_skeleton()
    errors, clip = limb_errors(path, skeleton)
    assert max(errors.values()) < 10.0, errors
    assert np.isfinite(clip.rotations).all() and np.isfinite(clip.translations).all()
    assert np.allclose(np.linalg.norm(clip.rotations, axis=-1), 1.0, atol=1e-5)


def test_photo_pose_does_not_change_the_animated_pose():
    """Bound in a photo pose or in the A-pose, the same clip puts the joints in the same places
    (up to where the pose differs in twist only): the bind pose is not baked into the motion."""
    path = MOCAP / "cmu_jumping_jacks.bvh"
    a = clip_world(bvh_clip(path, template_skeleton(), NO_LOOP), template_skeleton())
    b = clip_world(bvh_clip(path, photo_pose_skeleton(), NO_LOOP), photo_pose_skeleton())
    names = template_skeleton().names
    body = [names.index(n) for n in ("pelvis", "head", "hand_l", "hand_r", "foot_l", "foot_r")]
    gap = np.linalg.norm(a[:, body, :3, 3] - b[:, body, :3, 3], axis=-1)
    assert gap.max() < 0.01, gap.max()


def _rotate_rest(bvh: Bvh, seed: int) -> Bvh:
    """Same world motion, different joint frames: every joint's frame turned by a random Q_j,
    so the zero-rotation rest pose becomes a random, non-T pose (offsets' = Q_p⁻¹ offset,
    local' = Q_p⁻¹ · local · Q_j)."""
    rng = np.random.default_rng(seed)
    n = len(bvh.names)
    q = Rotation.random(n, random_state=rng)
    local = Rotation.from_quat(bvh.local_rotations().reshape(-1, 4), scalar_first=True)
    t = bvh.frame_count
    par = np.maximum(bvh.parents, 0)
    qp = q[par]
    qp_inv = Rotation.from_quat(
        np.where((bvh.parents < 0)[:, None], [0, 0, 0, 1], qp.inv().as_quat())
    )
    new_local = (
        (Rotation.concatenate([qp_inv] * t) * local * Rotation.concatenate([q] * t))
        .as_euler("ZYX", degrees=True)
        .reshape(t, n, 3)
    )
    offsets = qp_inv.apply(bvh.offsets)
    ends = np.where(np.isnan(bvh.end_sites), np.nan, q.inv().apply(np.nan_to_num(bvh.end_sites)))
    cols, chans, starts = [], [], bvh.channel_starts
    for j, ch in enumerate(bvh.channels):
        pos = [c for c in ch if c.endswith("position")]
        values = [bvh.motion[:, starts[j] + ch.index(c)] for c in pos]
        if j == 0 and pos:  # root positions are in the world frame: unchanged
            pass
        chans.append((*pos, "Zrotation", "Yrotation", "Xrotation"))
        cols += values + [new_local[:, j, k] for k in range(3)]
    return replace(
        bvh, offsets=offsets, end_sites=ends, channels=tuple(chans), motion=np.stack(cols, 1)
    )


@pytest.mark.parametrize("name", ["cmu_jumping_jacks", "fair_dab"])
def test_any_rest_pose_gives_the_same_bone_directions(name, tmp_path):
    bvh = read_bvh(MOCAP / f"{name}.bvh")
    odd = _rotate_rest(bvh, seed=3)
    from exporter.motion.source import fk, from_bvh

    w0, _ = fk(from_bvh(bvh))
    w1, _r1 = fk(from_bvh(odd))
    assert np.abs(w0[..., :3, 3] - w1[..., :3, 3]).max() < 1e-3  # same world motion
    sk = template_skeleton()
    _e0, c0 = limb_errors(MOCAP / f"{name}.bvh", sk)
    e1, c1 = limb_errors(None, sk, bvh=odd, tmp=tmp_path)
    assert max(e1.values()) < 10.0, e1
    p0 = clip_world(c0, sk)[:, :, :3, 3]
    p1 = clip_world(c1, sk)[:, :, :3, 3]
    limbs = [sk.names.index(n) for n in ("lowerarm_l", "hand_r", "calf_l", "foot_r", "head")]
    assert np.abs(p0[:, limbs] - p1[:, limbs]).max() < 0.01
    # Twist too: the knee and elbow hinges found in the motion fix each limb's roll, so the
    # limb joints' world rotations agree, not just their directions.
    w0 = clip_world(c0, sk)[:, :, :3, :3]
    w1 = clip_world(c1, sk)[:, :, :3, :3]
    for name in ("thigh_l", "calf_r", "upperarm_l", "lowerarm_r", "foot_l"):
        j = sk.names.index(name)
        rel = np.swapaxes(w0[:, j], -1, -2) @ w1[:, j]
        angle = np.degrees(Rotation.from_matrix(rel).magnitude())
        assert angle.mean() < 10.0, (name, angle.mean())


@pytest.mark.parametrize("path", MOCAP_FILES, ids=lambda p: p.stem)
def test_dialect_and_units_are_detected(path):
    prep = load_source(path, MotionOptions())
    assert prep.info.dialect == DIALECT[path.stem]
    height = prep.info.height_units * prep.info.meters_per_unit
    assert 0.9 < height < 2.4, (prep.info.units, height)
    assert prep.info.units_assumed
    assert prep.info.up_axis == ("z" if path.stem.startswith(("fair", "reallusion")) else "y")
    if path.stem == "reallusion_cc_walk":
        assert prep.info.units == "cm"
    if path.stem.startswith("cmu_1") or path.stem == "cmu_jumping_jacks":
        assert prep.info.units == "cmu"


def test_mixamo_and_ue_names_are_detected():
    mb = read_bvh(MOCAP / "cmu_12_01_walk.bvh").names
    mixamo = tuple(f"mixamorig:{n}" for n in mb)
    m = detect_dialect(mixamo)
    assert m is not None and m.dialect in ("cmu", "mixamo")
    names = (
        "Hips",
        "Spine",
        "Spine1",
        "Spine2",
        "Neck",
        "Head",
        "LeftShoulder",
        "LeftArm",
        "LeftForeArm",
        "LeftHand",
        "RightShoulder",
        "RightArm",
        "RightForeArm",
        "RightHand",
        "LeftUpLeg",
        "LeftLeg",
        "LeftFoot",
        "LeftToeBase",
        "RightUpLeg",
        "RightLeg",
        "RightFoot",
        "RightToeBase",
    )
    assert detect_dialect(names).dialect == "motionbuilder"
    assert detect_dialect(tuple(f"mixamorig:{n}" for n in names)).dialect == "mixamo"
    ue = template_skeleton().names
    assert detect_dialect(ue).dialect == "ue_mannequin"


def test_unknown_dialect_needs_a_map_and_the_map_works(tmp_path):
    bvh = read_bvh(MOCAP / "cmu_jumping_jacks.bvh")
    odd = rename(bvh, {n: f"Bip01_{n}x" for n in bvh.names})
    path = tmp_path / "odd.bvh"
    path.write_text(format_bvh(odd, decimals=7))
    with pytest.raises(InputError, match=r"unknown joint-name dialect.*--motion-map"):
        bvh_clip(path, template_skeleton(), NO_LOOP)
    table = detect_dialect(bvh.names)
    joints = {t: f"Bip01_{bvh.names[k]}x" for t, k in table.joints.items()}
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps({"name": "biped", "joints": joints}))
    opts = replace(NO_LOOP, joint_map=mp)
    mapped = bvh_clip(path, template_skeleton(), opts)
    plain = bvh_clip(MOCAP / "cmu_jumping_jacks.bvh", template_skeleton(), NO_LOOP)
    assert (
        np.abs(mapped.rotations - plain.rotations).max() < 1e-3
        or np.degrees(quat_angle(mapped.rotations, plain.rotations).max()) < 0.5
    )
    # Map errors: a name the BVH lacks, a missing core joint, invalid JSON / schema.
    bad = dict(joints, head="Nope")
    mp.write_text(json.dumps({"joints": bad}))
    with pytest.raises(InputError, match="'head' to 'Nope'"):
        bvh_clip(path, template_skeleton(), opts)
    mp.write_text(json.dumps({"joints": {k: v for k, v in joints.items() if k != "hand_l"}}))
    with pytest.raises(InputError, match="lacks the core joints hand_l"):
        bvh_clip(path, template_skeleton(), opts)
    mp.write_text(json.dumps({"joints": dict(joints, tail_01="x")}))
    with pytest.raises(InputError, match="joint map invalid"):
        bvh_clip(path, template_skeleton(), opts)
    mp.write_text("{ not json")
    with pytest.raises(InputError, match="line 1: not valid JSON"):
        bvh_clip(path, template_skeleton(), opts)


def test_non_humanoid_is_rejected(tmp_path):
    lines = [
        "HIERARCHY",
        "ROOT body",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    ]
    close = 1
    for k in range(8):  # a snake: one long chain
        lines += [f"JOINT seg{k}", "{", "OFFSET 0 0 5", "CHANNELS 3 Zrotation Xrotation Yrotation"]
        close += 1
    lines += ["End Site", "{", "OFFSET 0 0 5", "}"] + ["}"] * close
    lines += [
        "MOTION",
        "Frames: 2",
        "Frame Time: 0.0333",
        " ".join(["0"] * 30),
        " ".join(["1"] * 30),
    ]
    path = tmp_path / "snake.bvh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="does not look like a humanoid"):
        bvh_clip(path, template_skeleton())


def test_units_do_not_change_the_clip(tmp_path):
    bvh = read_bvh(MOCAP / "cmu_jumping_jacks.bvh")
    pos_cols = [
        bvh.channel_starts[j] + c.index(p)
        for j, c in enumerate(bvh.channels)
        for p in c
        if p.endswith("position")
    ]
    motion = bvh.motion.copy()
    motion[:, pos_cols] *= 5.644
    cm = replace(bvh, offsets=bvh.offsets * 5.644, end_sites=bvh.end_sites * 5.644, motion=motion)
    path = tmp_path / "cm.bvh"
    path.write_text(format_bvh(cm, decimals=6))
    prep = load_source(path, MotionOptions())
    assert prep.info.units == "cm"
    a = bvh_clip(path, template_skeleton(), NO_LOOP)
    b = bvh_clip(MOCAP / "cmu_jumping_jacks.bvh", template_skeleton(), NO_LOOP)
    assert np.abs(a.translations - b.translations).max() < 2e-3
    assert np.degrees(quat_angle(a.rotations, b.rotations).max()) < 0.2


def test_root_travel_scales_with_leg_length():
    tpl = load_template()
    small = tpl.shape(ShapeParams(height=0.0)).skeleton()
    big = tpl.shape(ShapeParams(height=1.0)).skeleton()
    from exporter.motion.bake import leg_length

    path = MOCAP / "cmu_12_01_walk.bvh"
    travel = []
    for sk in (small, big):
        w = clip_world(bvh_clip(path, sk, NO_LOOP), sk)
        p = w[:, sk.names.index("pelvis"), :3, 3]
        travel.append(np.linalg.norm(p[-1, [0, 2]] - p[0, [0, 2]]))
    ratio = leg_length(big) / leg_length(small)
    assert ratio > 1.1
    assert travel[1] / travel[0] == pytest.approx(ratio, rel=0.01)
    assert 2.0 < travel[0] < 8.0  # a few metres of walking


def test_resampling_and_trimming():
    path = MOCAP / "cmu_12_01_walk.bvh"  # 524 frames at 120 fps: 4.358 s
    sk = template_skeleton()
    c30 = bvh_clip(path, sk, NO_LOOP)
    assert c30.fps == 30 and c30.frame_count == int(523 / 4) + 1
    c120 = bvh_clip(path, sk, replace(NO_LOOP, fps=120))
    assert c120.frame_count == 524
    # 30 fps samples fall on every 4th source frame: the same poses (the heading, taken from
    # the first half second, differs by hundredths of a degree between the two rates).
    every4 = c120.rotations[::4][: c30.frame_count]
    assert np.degrees(quat_angle(c30.rotations, every4).max()) < 0.2
    # 240 fps: in-between source frames are the quaternion halfway points (slerp).
    from exporter.motion.source import from_bvh, resample

    src = from_bvh(read_bvh(path))
    up = resample(src, 240.0)
    assert up.frame_count == 2 * src.frame_count - 1
    a, b, mid = src.rotations[:-1], src.rotations[1:], up.rotations[1::2]
    assert np.allclose(np.linalg.norm(mid, axis=-1), 1.0)
    assert np.abs(quat_angle(mid, a) - quat_angle(mid, b)).max() < 1e-6
    assert np.abs(quat_angle(mid, a) + quat_angle(mid, b) - quat_angle(a, b)).max() < 1e-6
    t = bvh_clip(path, sk, replace(NO_LOOP, start=1.0, end=2.5))
    assert t.frame_count == 46
    # Same poses below the pelvis (the heading is re-taken from the trimmed start).
    assert np.degrees(quat_angle(t.rotations[0, 2:], c30.rotations[30, 2:]).max()) < 0.1
    for start, end in ((3.0, 2.0), (9.0, None), (-1.0, 1.0)):
        with pytest.raises(UsageError, match=r"motion\.start"):
            bvh_clip(path, sk, replace(NO_LOOP, start=start, end=end))


def test_in_place_and_root_motion():
    path = MOCAP / "cmu_12_01_walk.bvh"
    sk = template_skeleton()
    rm = bvh_clip(path, sk, NO_LOOP)
    ip = bvh_clip(path, sk, replace(NO_LOOP, root="in-place"))
    root = sk.names.index("Root")
    pel = sk.names.index("pelvis")
    assert np.linalg.norm(rm.translations[-1, root] - rm.translations[0, root]) > 2.0
    assert np.allclose(ip.translations[:, root], sk.rest_local[root, :3, 3], atol=1e-6)
    pw = clip_world(ip, sk)[:, pel, :3, 3]
    assert np.abs(pw[:, [0, 2]] - pw[0, [0, 2]]).max() < 0.3  # sway only
    assert np.allclose(rm.translations[:, pel], ip.translations[:, pel])
    with pytest.raises(UsageError, match="root"):
        bvh_clip(path, sk, replace(NO_LOOP, root="sideways"))


def test_fix_joints_keeps_parts_in_the_bind_pose():
    sk = photo_pose_skeleton()
    clip = bvh_clip(MOCAP / "fair_dab.bvh", sk, replace(NO_LOOP, fix_joints=("arm_l", "head")))
    rest = Rotation.from_matrix(sk.rest_local[:, :3, :3]).as_quat(scalar_first=True)
    for name in ("clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "neck_01", "head"):
        j = sk.names.index(name)
        assert np.degrees(quat_angle(clip.rotations[:, j], rest[j][None]).max()) < 0.05
    free = sk.names.index("upperarm_r")
    assert np.degrees(quat_angle(clip.rotations[:, free], rest[free][None]).max()) > 20
    with pytest.raises(UsageError, match="tail"):
        bvh_clip(MOCAP / "fair_dab.bvh", sk, replace(NO_LOOP, fix_joints=("tail",)))


@pytest.mark.parametrize("path", MOCAP_FILES, ids=lambda p: p.stem)
def test_foot_metrics_and_foot_lock(path):
    """Sliding and penetration are measured for every clip; --foot-lock never makes them
    worse and leaves no sole more than 1 cm under the ground."""
    sk = template_skeleton()
    prep = load_source(path, NO_LOOP)
    j = prep.jmap.joints
    soles = {s: [j[f"foot_{s}"], j[f"ball_{s}"]] for s in "lr"}
    src = source_foot_metrics(prep.world.world[:, :, :3, 3], soles)
    plain = clip_foot_metrics(bvh_clip(path, sk, NO_LOOP), sk)
    locked = clip_foot_metrics(bvh_clip(path, sk, replace(NO_LOOP, foot_lock=True)), sk)
    for m in (src, plain, locked):
        assert all(np.isfinite(v) for v in m.values())
    assert locked["sliding_cm_per_contact_frame"] <= plain["sliding_cm_per_contact_frame"] + 0.05
    assert locked["sliding_cm_per_contact_frame"] < 1.0, locked
    assert locked["penetration_cm_max"] < 1.0, locked
    print(path.stem, "source", src, "retargeted", plain, "locked", locked)


def test_loops():
    sk = template_skeleton()
    walk = bvh_clip(MOCAP / "cmu_12_01_walk.bvh", sk, MotionOptions(root="root-motion"))
    assert walk.loop and seam_degrees(walk) < 2.0
    assert walk.frame_count > 60  # several strides kept, not one tiny cycle
    dab = bvh_clip(MOCAP / "fair_dab.bvh", sk, MotionOptions())
    assert not dab.loop  # a one-off move does not cycle
    forced = bvh_clip(MOCAP / "cmu_jumping_jacks.bvh", sk, MotionOptions(loop="on"))
    assert forced.loop and seam_degrees(forced) < 2.0
    locked = bvh_clip(
        MOCAP / "cmu_12_01_walk.bvh", sk, MotionOptions(foot_lock=True, root="root-motion")
    )
    assert locked.loop and seam_degrees(locked) < 2.0
    assert clip_foot_metrics(locked, sk)["sliding_cm_per_contact_frame"] < 0.5


ASF_NAMES = {
    "Hips": "root",
    "LHipJoint": "lhipjoint",
    "LeftHip": "lfemur",
    "LeftKnee": "ltibia",
    "LeftAnkle": "lfoot",
    "LeftToe": "ltoes",
    "RHipJoint": "rhipjoint",
    "RightHip": "rfemur",
    "RightKnee": "rtibia",
    "RightAnkle": "rfoot",
    "RightToe": "rtoes",
    "Chest": "upperback",
    "Chest2": "thorax",
    "Neck": "upperneck",
    "Head": "head",
    "LeftCollar": "lclavicle",
    "LeftShoulder": "lhumerus",
    "LeftElbow": "lradius",
    "LeftWrist": "lwrist",
    "LFingers": "lfingers",
    "LThumb": "lthumb",
    "RightCollar": "rclavicle",
    "RightShoulder": "rhumerus",
    "RightElbow": "rradius",
    "RightWrist": "rwrist",
    "RFingers": "rfingers",
    "RThumb": "rthumb",
}


def test_asf_names_are_detected(tmp_path):
    bvh = rename(read_bvh(MOCAP / "cmu_jumping_jacks.bvh"), ASF_NAMES)
    assert detect_dialect(bvh.names).dialect == "cmu_asf"
    errors, _ = limb_errors(None, template_skeleton(), bvh=bvh, tmp=tmp_path)
    assert max(errors.values()) < 10.0, errors
