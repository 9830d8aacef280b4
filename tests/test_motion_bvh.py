"""BVH reading: real files, channel orders, position channels, line ends, and bad input."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_motion_support import MOCAP_FILES
from testdata import MOCAP

from exporter.errors import InputError
from exporter.motion.bvh import Bvh, format_bvh, parse_bvh, read_bvh
from exporter.motion.source import fk, from_bvh

EXPECTED = {  # file: (joints, frames, fps) from tests/data/SOURCES.md, or as generated
    "cmu_jumping_jacks.bvh": (31, 125, 30),
    "cmu_12_01_walk.bvh": (31, 524, 120),
    "cmu_131_03_hop.bvh": (31, 1102, 120),
    "reallusion_cc_walk.bvh": (65, 120, 60),
    "fair_wave_hello.bvh": (27, 839, 120),
    "fair_jumping.bvh": (27, 654, 120),
    "fair_dab.bvh": (27, 339, 30),
    "fair_zombie_walk.bvh": (27, 779, 30),
}

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Leg
  {
    OFFSET 2 -1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -9 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.033333
0 9 0 0 0 0 0 0 0 0 0 0
1 9 0 10 0 0 0 5 0 0 0 -5
2 9 0 20 0 0 0 10 0 0 0 -10
"""


def test_expected_files_are_present():
    assert {p.name for p in MOCAP_FILES} >= set(EXPECTED), f"mocap data missing in {MOCAP}"


@pytest.mark.parametrize("path", MOCAP_FILES, ids=lambda p: p.stem)
def test_real_files_parse(path):
    bvh = read_bvh(path)
    joints, frames, fps = EXPECTED[path.name]
    assert len(bvh.names) == joints
    assert bvh.frame_count == frames
    assert bvh.fps == pytest.approx(fps, rel=2e-3)
    assert bvh.motion.shape == (frames, sum(len(c) for c in bvh.channels))
    assert np.isfinite(bvh.motion).all()
    assert bvh.parents[0] == -1 and (bvh.parents[1:] < np.arange(1, joints)).all()
    q = bvh.local_rotations()
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)


def test_crlf_file_matches_lf_version():
    path = MOCAP / "cmu_131_03_hop.bvh"
    assert b"\r\n" in path.read_bytes()
    a = read_bvh(path)
    b = parse_bvh(path.read_text().replace("\r\n", "\n").replace("\n", "\r\n"))
    c = parse_bvh(path.read_text().replace("\r\n", "\n").replace(" ", "\t"))
    for other in (b, c):
        assert other.names == a.names
        assert np.array_equal(other.motion, a.motion)


def _reorder(bvh: Bvh, order: str) -> Bvh:
    """The same motion written with every joint's rotation channels in `order` (e.g. 'XZY')."""
    q = bvh.local_rotations()
    cols, chans = [], []
    starts = bvh.channel_starts
    for j, ch in enumerate(bvh.channels):
        new = [c for c in ch if c.endswith("position")] + [f"{a}rotation" for a in order]
        chans.append(tuple(new))
        pos = [bvh.motion[:, starts[j] + ch.index(c)] for c in new if c.endswith("position")]
        eul = Rotation.from_quat(q[:, j], scalar_first=True).as_euler(order, degrees=True)
        cols.extend(pos + [eul[:, k] for k in range(3)])
    return replace(bvh, channels=tuple(chans), motion=np.stack(cols, axis=1))


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_every_rotation_order_gives_the_same_pose(order):
    bvh = read_bvh(MOCAP / "cmu_jumping_jacks.bvh")  # mixes ZYX and ZXY already
    reordered = parse_bvh(format_bvh(_reorder(bvh, order), decimals=8))
    assert all(c[-3:] == tuple(f"{a}rotation" for a in order) for c in reordered.channels)
    w0, _ = fk(from_bvh(bvh))
    w1, _ = fk(from_bvh(reordered))
    assert np.abs(w0[..., :3, 3] - w1[..., :3, 3]).max() < 1e-4


def test_channel_order_is_matrix_product_in_listed_order():
    bvh = parse_bvh(SMALL)
    # Frame 2: root Z=20, X=0, Y=0; chest Z=10; leg Y=-10 (listed Z X Y).
    q = bvh.local_rotations()[2]
    r = Rotation.from_quat(q[0], scalar_first=True).as_matrix()
    assert np.allclose(r, Rotation.from_euler("z", 20, degrees=True).as_matrix())
    world, _ = fk(from_bvh(bvh))
    assert np.allclose(world[2, 0, :3, 3], [2, 9, 0])
    assert np.allclose(
        world[2, 1, :3, 3], [2 - 10 * np.sin(np.radians(20)), 9 + 10 * np.cos(np.radians(20)), 0]
    )


def test_position_channels_on_a_child_joint_replace_its_offset():
    text = SMALL.replace(
        "    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation",
        "    OFFSET 0 10 0\n    CHANNELS 6 Xrotation Yrotation Zrotation"
        " Xposition Yposition Zposition",
    )
    rows = [
        "0 9 0 0 0 0 0 0 0 0 11 0 0 0 0",
        "0 9 0 0 0 0 0 0 0 1 12 0 0 0 0",
        "0 9 0 0 0 0 0 0 0 2 13 0 0 0 0",
    ]
    text = text.split("0 9 0 0 0 0 0 0 0 0 0 0")[0] + "\n".join(rows) + "\n"
    bvh = parse_bvh(text)
    assert bvh.channels[1][3:] == ("Xposition", "Yposition", "Zposition")
    t = bvh.local_translations()
    assert np.allclose(t[:, 1], [[0, 11, 0], [1, 12, 0], [2, 13, 0]])
    assert np.allclose(t[:, 2], [2, -1, 0])  # no position channels: the offset


def test_parses_a_long_file_fast(tmp_path):
    bvh = read_bvh(MOCAP / "cmu_12_01_walk.bvh")
    reps = -(-10_000 // bvh.frame_count)
    big = replace(bvh, motion=np.tile(bvh.motion, (reps, 1))[:10_000])
    path = tmp_path / "long.bvh"
    path.write_text(format_bvh(big, decimals=4))
    # CPU time, not wall time: the shared machine's load must not fail the test.
    t0 = time.process_time()
    parsed = read_bvh(path)
    elapsed = time.process_time() - t0
    assert parsed.frame_count == 10_000 and len(parsed.names) == 31
    assert elapsed < 1.0, f"10,000 frames x 31 joints took {elapsed:.2f} s"


def _lines(text: str) -> list[str]:
    return text.split("\n")


BAD = {
    "truncated hierarchy": (
        lambda s: s[: s.index("JOINT Leg") + 30],
        r"line \d+: .*(Leg|truncated)",
    ),
    "truncated frame": (
        lambda s: s.rstrip("\n")[:-6] + "\n",
        r"line 30: frame 3 has 10 values.*declares 12.*Leg",
    ),
    "no motion": (lambda s: s[: s.index("MOTION")], r"no MOTION section"),
    "non-numeric value": (
        lambda s: s.replace("1 9 0 10 0 0", "1 9 0 ten 0 0"),
        r"line 29: value 4 \('ten', channel of Hips\)",
    ),
    "nan value": (lambda s: s.replace("1 9 0 10 0 0", "1 9 0 nan 0 0"), r"line 29: .*not a number"),
    "too few frames": (
        lambda s: s.replace("Frames: 3", "Frames: 4"),
        r"Frames: 4 but the file holds 3",
    ),
    "too many frames": (
        lambda s: s.replace("Frames: 3", "Frames: 2"),
        r"Frames: 2 but the file holds 3",
    ),
    "zero frame time": (lambda s: s.replace("0.033333", "0"), r"line 27: Frame Time is 0"),
    "negative frames": (lambda s: s.replace("Frames: 3", "Frames: -3"), r"line 26: Frames: -3"),
    "bad offset": (
        lambda s: s.replace("OFFSET 2 -1 0", "OFFSET 2 x 0"),
        r"line 17: OFFSET of joint 'Leg': 'x'",
    ),
    "unknown channel": (
        lambda s: s.replace(
            "CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 -9",
            "CHANNELS 3 Zrotation Xrotation Wrotation\n    End Site\n    {\n      OFFSET 0 -9",
        ),
        r"line 18: joint 'Leg': unknown channel 'Wrotation'",
    ),
    "two roots": (
        lambda s: s.replace("MOTION", "ROOT Other\n{\n OFFSET 0 0 0\n}\nMOTION"),
        r"line 25: a second ROOT",
    ),
    "not a bvh": (lambda s: "hello\n" + s, r"line 1: expected HIERARCHY"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_names_the_line(case):
    edit, pattern = BAD[case]
    with pytest.raises(InputError, match=pattern):
        parse_bvh(edit(SMALL), source="x.bvh")


def test_bad_input_message_names_the_file(tmp_path):
    path = tmp_path / "broken.bvh"
    path.write_text(SMALL.replace("Frames: 3", "Frames: 5"))
    with pytest.raises(InputError, match=r"^broken\.bvh, line"):
        read_bvh(path)
    with pytest.raises(InputError, match="cannot read BVH"):
        read_bvh(tmp_path / "missing.bvh")


def test_truncated_real_file(tmp_path):
    text = (MOCAP / "cmu_12_01_walk.bvh").read_text()
    path = tmp_path / "cut.bvh"
    path.write_text(text[: len(text) // 2])
    with pytest.raises(
        InputError, match=r"cut\.bvh, line \d+: frame \d+ has \d+ values, the HIERARCHY declares 96"
    ):
        read_bvh(path)
