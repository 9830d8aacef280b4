"""Anatomical limits of toes and fingers: the soft clamp, and a retargeted BVH whose toes and
fingers bend far past them (a small Character Creator style skeleton written here)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_motion_support import template_skeleton

from exporter.motion import MotionOptions
from exporter.motion.clips import load_source, retarget_prepared
from exporter.motion.limits import (
    EULER,
    KNEE_DEG,
    LIMITS,
    TOE,
    clamp_rotation,
    limit_rotations,
    soft_clamp,
)
from exporter.motion.retarget import local_rotations, retarget_rotations

OPTIONS = MotionOptions(loop="off", root="root-motion")
CC_FINGERS = ("Thumb", "Index", "Mid", "Ring", "Pinky")


def test_soft_clamp_keeps_the_inside_and_stops_at_the_bounds():
    x = np.linspace(-200.0, 200.0, 4001)
    y = soft_clamp(x, -70.0, 40.0, 10.0)
    inside = (x >= -60.0) & (x <= 30.0)
    assert np.array_equal(y[inside], x[inside])
    assert y.min() > -70.0 and y.max() < 40.0
    assert y[x == 90.0][0] > 40.0 - 0.1  # far beyond comes back to the bound
    assert np.all(np.diff(y) >= 0.0) and np.all(np.diff(y) <= np.diff(x) + 1e-12)  # no pops


def test_clamp_rotation_brings_a_rotation_back_to_the_limit():
    inside = Rotation.from_euler(EULER, [[-30.0, 5.0, 3.0], [20.0, -4.0, 0.0]], degrees=True)
    beyond = Rotation.from_euler(EULER, [[-120.0, 0.0, 0.0], [90.0, 40.0, -30.0]], degrees=True)
    delta = np.concatenate([inside.as_matrix(), beyond.as_matrix()])
    each = [clamp_rotation(d[None], TOE) for d in delta]  # unrelated rotations, not frames
    out = np.concatenate([o for o, _ in each])
    changed = np.concatenate([c for _, c in each])
    assert changed.tolist() == [False, False, True, True]
    assert np.array_equal(out[:2], delta[:2])  # bit for bit
    angles = Rotation.from_matrix(out[2:]).as_euler(EULER, degrees=True)
    lo, hi = TOE.bounds().T
    assert np.all(angles >= lo) and np.all(angles <= hi)
    assert angles[0, 0] == pytest.approx(-TOE.extension, abs=0.1)
    assert angles[1, 0] == pytest.approx(TOE.flexion, abs=0.1)
    assert angles[1, 1] == pytest.approx(TOE.abduction, abs=0.5)
    assert angles[1, 2] == pytest.approx(-TOE.twist, abs=0.5)


def test_a_joint_turning_through_half_a_turn_stays_at_its_bound():
    """Flexion sweeping on from 100 to 260 degrees (Euler angles wrap at 180): the clamped toe
    stays at the flexion bound throughout, without a jump to the extension bound."""
    x = np.arange(100.0, 261.0, 5.0)
    delta = Rotation.from_euler(EULER, np.stack([x, 0 * x, 0 * x], -1), degrees=True).as_matrix()
    out, changed = clamp_rotation(delta, TOE)
    flex = Rotation.from_matrix(out).as_euler(EULER, degrees=True)[:, 0]
    assert changed.all() and np.allclose(flex, TOE.flexion, atol=0.01)


def _joint(lines, name, offset, depth, end=None):
    pad = "  " * depth
    lines += [
        f"{pad}JOINT {name}",
        f"{pad}{{",
        f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}",
    ]
    lines.append(f"{pad}  CHANNELS 3 Zrotation Yrotation Xrotation")
    if end is not None:
        lines += [f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {end[0]} {end[1]} {end[2]}"]
        lines.append(f"{pad}  }}")


def _close(lines, depth):
    lines.append("  " * depth + "}")


FOOT_PITCH = 65.0  # foot bone angle from straight down when standing (the canonical foot's)


def cc_bvh(toe_deg: np.ndarray, finger_deg: np.ndarray) -> str:
    """A CC_Base_* skeleton (cm, +Y up, facing +Z) whose toe bases flex by `toe_deg` per frame
    (negative: toes up) and whose finger joints curl by `finger_deg`.

    As in Character Creator's zero pose the legs point up, foot and toes in line with the
    shin, and the motion turns each thigh 180 degrees about the forward axis; each toe base
    has a fan of five toes, the outer one first. The arms are in a T-pose."""
    lines = ["HIERARCHY", "ROOT CC_Base_Hip", "{", "  OFFSET 0 100 0"]
    lines.append("  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
    order = ["CC_Base_Hip"]

    def joint(name, offset, depth, end=None):
        _joint(lines, name, offset, depth, end)
        order.append(name)

    chain = [("Waist", (0, 10, 0)), ("Spine01", (0, 10, 0)), ("Spine02", (0, 15, 0))]
    for depth, (n, off) in enumerate(chain, start=1):
        joint(f"CC_Base_{n}", off, depth)
    joint("CC_Base_NeckTwist01", (0, 15, 0), 4)
    joint("CC_Base_Head", (0, 10, 0), 5, end=(0, 15, 0))
    _close(lines, 5)
    _close(lines, 4)
    for S, s in (("L", 1), ("R", -1)):
        joint(f"CC_Base_{S}_Clavicle", (3 * s, 12, 0), 4)
        joint(f"CC_Base_{S}_Upperarm", (15 * s, 0, 0), 5)
        joint(f"CC_Base_{S}_Forearm", (28 * s, 0, 0), 6)
        joint(f"CC_Base_{S}_Hand", (25 * s, 0, 0), 7)
        bases = {"Thumb": (2, -1, 4), "Index": (9, 0, 3), "Mid": (9, 0, 1), "Ring": (9, 0, -1)}
        bases["Pinky"] = (8, 0, -3)
        for f, (x, y, z) in bases.items():
            step = (3 * s, 0, 1.5) if f == "Thumb" else (3.5 * s, 0, 0)
            joint(f"CC_Base_{S}_{f}1", (x * s, y, z), 8)
            joint(f"CC_Base_{S}_{f}2", step, 9)
            joint(f"CC_Base_{S}_{f}3", step, 10, end=step)
            for d in (10, 9, 8):
                _close(lines, d)
        for d in (7, 6, 5, 4):
            _close(lines, d)
    for d in (3, 2, 1):
        _close(lines, d)
    for S, s in (("L", 1), ("R", -1)):
        joint(f"CC_Base_{S}_Thigh", (10 * s, -5, 0), 1)
        joint(f"CC_Base_{S}_Calf", (0, 45, 0), 2)
        joint(f"CC_Base_{S}_Foot", (0, 45, 0), 3)
        joint(f"CC_Base_{S}_ToeBase", (0, 13, 0), 4)
        # Turned by the thigh, local +X is the character's right: the little toe is at -X
        # on the left foot.
        toes = {"Pinky": 3, "Ring": 1.5, "Mid": 0, "Index": -1.5, "Big": -3.5}
        for t, x in toes.items():
            joint(f"CC_Base_{S}_{t}Toe1", (-x * s, 2.5, 0), 5, end=(0, 1.5, 0))
            _close(lines, 5)
        for d in (4, 3, 2, 1):
            _close(lines, d)
    lines.append("}")
    col = {n: 3 + 3 * i for i, n in enumerate(order)}  # Zrotation; +1 Y, +2 X
    frames = len(toe_deg)
    motion = np.zeros((frames, 3 + 3 * len(order)))
    motion[:, 1] = 100.0
    motion[:, 2] = np.linspace(0.0, 20.0, frames)  # walks forward a little
    knee = 25.0 + 15.0 * np.sin(np.linspace(0.0, 2.0 * np.pi, frames))
    for S, s in (("L", 1), ("R", -1)):
        motion[:, col[f"CC_Base_{S}_Thigh"]] = 180.0  # legs down
        motion[:, col[f"CC_Base_{S}_Calf"] + 2] = -knee  # the knee bends back
        motion[:, col[f"CC_Base_{S}_Foot"] + 2] = FOOT_PITCH + knee  # the foot points forward
        # Toes forward (90 degrees from down in all) and then flexed; larger X lifts them.
        motion[:, col[f"CC_Base_{S}_ToeBase"] + 2] = 90.0 - FOOT_PITCH - toe_deg
        for f in CC_FINGERS:
            for k in (1, 2, 3):  # curl towards the palm (-Y): about Z, the sign by side
                motion[:, col[f"CC_Base_{S}_{f}{k}"]] = -s * finger_deg
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    return "\n".join(lines) + "\n"


def _bind_angles(world: np.ndarray, skeleton, name: str) -> np.ndarray:
    """(T, 3) `EULER` angles (degrees) of joint `name` relative to its bind pose."""
    j = skeleton.names.index(name)
    local = local_rotations(world, skeleton.parents)[:, j]
    delta = skeleton.rest_local[j, :3, :3].T @ local
    return Rotation.from_matrix(delta).as_euler(EULER, degrees=True)


def test_retargeted_toes_and_fingers_stay_within_limits(tmp_path):
    toe = np.array([0.0, -10.0, -60.0, -110.0, -150.0, 30.0, 80.0, 0.0])
    fingers = np.array([0.0, 10.0, 60.0, 120.0, 170.0, -40.0, -90.0, 0.0])
    text = cc_bvh(toe, fingers)
    path = tmp_path / "cc_extreme.bvh"
    path.write_text(text)
    sk = template_skeleton()
    prep = load_source(path, OPTIONS)
    assert prep.jmap.dialect == "reallusion_cc"
    free = retarget_rotations(prep.world, prep.jmap, sk)
    limited = limit_rotations(free, sk)
    names = [n for n in LIMITS if n in prep.jmap.joints]
    assert len(names) == 32  # both balls and all 30 finger joints are mapped
    for name in names:
        lo, hi = LIMITS[name].bounds().T
        free_angles = _bind_angles(free, sk, name)
        angles = _bind_angles(limited, sk, name)
        assert np.all(angles >= lo - 1e-6) and np.all(angles <= hi + 1e-6), name
        assert np.abs(free_angles).max() > np.abs(angles).max() - 1e-9, name
    toes_beyond = [n for n in ("ball_l", "ball_r") if (_bind_angles(free, sk, n)[:, 0] < -70).any()]
    assert toes_beyond == ["ball_l", "ball_r"]  # the file really bends past the limits
    # Every joint that is not a toe or a finger stays bit for bit, and so do the toes in the
    # frames where they bend less than the limits (less their soft zone).
    other = [j for j, n in enumerate(sk.names) if n not in LIMITS]
    assert np.array_equal(limited[:, other], free[:, other])
    for name in ("ball_l", "ball_r"):
        j = sk.names.index(name)
        lo, hi = LIMITS[name].bounds().T
        a = _bind_angles(free, sk, name)
        inside = np.all((a > lo + KNEE_DEG) & (a < hi - KNEE_DEG), axis=1)
        assert inside.sum() >= 3 and np.array_equal(limited[inside, j], free[inside, j])
    # The baked clip is the limited one.
    clip, _ = retarget_prepared(prep, sk, OPTIONS, "cc")
    ball = sk.names.index("ball_l")
    q = Rotation.from_quat(clip.rotations[:, ball].astype(np.float64), scalar_first=True)
    delta = sk.rest_local[ball, :3, :3].T @ q.as_matrix()
    ext = Rotation.from_matrix(delta).as_euler(EULER, degrees=True)[:, 0]
    assert ext.min() >= -TOE.extension - 1e-3 and ext.min() < -TOE.extension + 1.0


def test_the_toe_aims_at_the_middle_toe_and_turns_with_the_foot(tmp_path):
    """A toe base whose first child is the outer (pinky) toe and a zero pose with the toes in
    line with the foot: standing still, the retargeted toes are neither splayed nor rolled."""
    text = cc_bvh(np.zeros(6), np.zeros(6))
    path = tmp_path / "cc_still.bvh"
    path.write_text(text)
    sk = template_skeleton()
    prep = load_source(path, OPTIONS)
    world = retarget_rotations(prep.world, prep.jmap, sk)
    for name in ("ball_l", "ball_r"):
        _flex, abduction, twist = np.abs(_bind_angles(world, sk, name)).max(axis=0)
        assert abduction < 5.0 and twist < 5.0, (name, abduction, twist)
