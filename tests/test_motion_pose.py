"""Start poses (`--pose pose.json`): reading, lead-in into every clip, fixed joints held in the
edited pose, the one-frame still, bad files, and `wakeup template --pose` through UsdSkel."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_motion_support import template_skeleton
from testdata import MOCAP

from exporter.body.skinning import forward_kinematics
from exporter.cli import main
from exporter.editor.pose import pose_document
from exporter.editor.pose import read_pose as editor_read_pose
from exporter.errors import InputError, UsageError
from exporter.motion import BUILTIN_CLIPS, MotionOptions, bvh_clip, clips_from_options
from exporter.motion.bake import resolve_fixed
from exporter.motion.clips import posed_builtin_clip
from exporter.motion.pose import edited_locals, lead_in, read_pose, still_clip
from exporter.motion.procedural import builtin_clip
from exporter.motion.rotations import matrix_to_quat, quat_to_matrix

REPO = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((REPO / "schemas" / "pose.schema.json").read_text())
WALK_BVH = MOCAP / "cmu_12_01_walk.bvh"
EDITS = {  # joint: (axis, degrees) in the joint's frame
    "upperarm_l": ("z", 70.0),
    "lowerarm_l": ("y", -40.0),
    "thigh_r": ("x", -50.0),
    "spine_02": ("y", 20.0),
    "head": ("x", 15.0),
}


def edits(names: tuple[str, ...]) -> np.ndarray:
    delta = np.repeat(np.eye(3)[None], len(names), 0)
    for joint, (axis, deg) in EDITS.items():
        delta[names.index(joint)] = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
    return delta


@pytest.fixture
def pose_file(tmp_path):
    """A pose.json written with the editor's own writer."""
    names = template_skeleton().names
    doc = pose_document(names, edits(names), {"fix_joints": [], "clips": ["run"]})
    path = tmp_path / "pose.json"
    path.write_text(json.dumps(doc, indent=1))
    return path


def angles(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Rotation angle (radians) between quaternion arrays, accurate near zero."""
    r0 = Rotation.from_quat(np.asarray(q0, np.float64).reshape(-1, 4), scalar_first=True)
    r1 = Rotation.from_quat(np.asarray(q1, np.float64).reshape(-1, 4), scalar_first=True)
    return (r0.inv() * r1).magnitude().reshape(np.shape(q0)[:-1])


def edited_quats(sk) -> np.ndarray:
    return matrix_to_quat(edited_locals(sk, edits(sk.names)))


# -- the file ---------------------------------------------------------------------------------


def test_editor_file_round_trips_and_matches_the_schema(pose_file):
    names = template_skeleton().names
    doc = json.loads(pose_file.read_text())
    jsonschema.validate(doc, SCHEMA)
    delta = read_pose(pose_file, names)
    assert delta.shape == (len(names), 3, 3)
    np.testing.assert_allclose(delta, edits(names), atol=1e-5)
    assert editor_read_pose is read_pose  # one reader, shared with the editor


def test_joints_left_out_stay_unedited(tmp_path):
    names = template_skeleton().names
    q = Rotation.from_euler("x", 30, degrees=True).as_quat(scalar_first=True).tolist()
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"format": "wakeup.pose", "joints": {"calf_l": q}}))
    delta = read_pose(path, names)
    k = names.index("calf_l")
    np.testing.assert_allclose(
        np.delete(delta, k, 0), np.broadcast_to(np.eye(3), (len(names) - 1, 3, 3))
    )
    assert np.isclose(np.degrees(Rotation.from_matrix(delta[k]).magnitude()), 30)


def _write(tmp_path, text: str):
    path = tmp_path / "bad.json"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "joints, needles",
    [
        ({"elbow_l": [1, 0, 0, 0]}, ["unknown joint 'elbow_l'"]),
        ({"calf_l": [0.5, 0, 0, 0]}, ["'calf_l'", "length 0.5", "unit"]),
        ({"calf_l": [2, 0, 0, 0]}, ["'calf_l'", "length 2"]),
        ({"hand_r": [1, 0, 0]}, ["'hand_r'", "four finite numbers"]),
        ({"hand_r": "identity"}, ["'hand_r'", "four finite numbers"]),
        ({"hand_r": [1, 0, 0, True]}, ["'hand_r'", "four finite numbers"]),
    ],
)
def test_bad_joint_entries_name_the_joint(tmp_path, joints, needles):
    path = _write(tmp_path, json.dumps({"format": "wakeup.pose", "joints": joints}))
    with pytest.raises(InputError) as err:
        read_pose(path, template_skeleton().names)
    for needle in needles:
        assert needle in str(err.value), str(err.value)
    assert str(path) in str(err.value)


def test_nan_quaternion_names_the_joint(tmp_path):
    path = _write(tmp_path, '{"format": "wakeup.pose", "joints": {"thigh_l": [NaN, 0, 0, 1]}}')
    with pytest.raises(InputError, match=r"'thigh_l'.*four finite numbers"):
        read_pose(path, template_skeleton().names)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("{not json", "not valid JSON"),
        ("", "not valid JSON"),
        ('{"format": "wakeup.pose", "joints": {"head": [1,0,0,0], "head": [1,0,0,0]}}', "twice"),
        ('{"format": "something.else", "joints": {}}', "not a wakeup pose file"),
        ("[1, 2, 3]", "not a wakeup pose file"),
        ('{"format": "wakeup.pose", "version": 2, "joints": {}}', "version 2"),
        ('{"format": "wakeup.pose", "relative_to": "rest", "joints": {}}', "relative_to"),
        ('{"format": "wakeup.pose", "joints": [[1, 0, 0, 0]]}', "'joints' must map"),
    ],
)
def test_bad_files(tmp_path, text, needle):
    with pytest.raises(InputError, match=needle):
        read_pose(_write(tmp_path, text), template_skeleton().names)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        read_pose(tmp_path / "nope.json", template_skeleton().names)


# -- clips starting in the pose ---------------------------------------------------------------


def test_lead_in_starts_in_the_pose_and_eases_into_the_clip():
    sk = template_skeleton()
    plain = builtin_clip("walk", sk)
    pose = edited_locals(sk, edits(sk.names))
    led = lead_in(plain, sk, pose, 0.5)
    n = 15  # 0.5 s at 30 fps
    assert led.frame_count == plain.frame_count + n and not led.loop and plain.loop
    assert angles(led.rotations[0], matrix_to_quat(pose)).max() < 1e-5
    np.testing.assert_allclose(led.translations[0], sk.rest_local[:, :3, 3], atol=1e-6)
    np.testing.assert_array_equal(led.rotations[n:], plain.rotations)
    np.testing.assert_array_equal(led.translations[n:], plain.translations)
    # smooth: the distance to the clip's first frame shrinks monotonically, and the steps at
    # the ends of the blend are small (smoothstep: no velocity jump into the pose or the clip)
    to_first = angles(
        led.rotations[: n + 1], np.broadcast_to(plain.rotations[0], led.rotations[: n + 1].shape)
    ).max(axis=1)
    assert np.all(np.diff(to_first) <= 1e-6) and to_first[0] > np.radians(40)
    steps = angles(led.rotations[:n], led.rotations[1 : n + 1]).max(axis=1)
    assert steps[0] < 0.25 * steps.max() and steps[-1] < 0.25 * steps.max()
    assert led.rotations.dtype == np.float32 and np.isfinite(led.rotations).all()


@pytest.mark.parametrize("seconds, frames", [(0.0, 1), (0.5, 15), (1.0, 30), (0.01, 1)])
def test_pose_blend_length(seconds, frames):
    sk = template_skeleton()
    plain = builtin_clip("idle", sk)
    led = lead_in(plain, sk, edited_locals(sk, edits(sk.names)), seconds)
    assert led.frame_count - plain.frame_count == frames


def test_negative_pose_blend_is_a_usage_error(pose_file):
    sk = template_skeleton()
    with pytest.raises(UsageError, match="pose_blend"):
        clips_from_options(sk, [], ["run"], MotionOptions(start_pose=pose_file, pose_blend=-1))


def test_every_clip_starts_in_the_pose(pose_file):
    sk = template_skeleton()
    opts = MotionOptions(start_pose=pose_file)
    clips = clips_from_options(sk, [WALK_BVH], list(BUILTIN_CLIPS), opts)
    plain = {c.name: c for c in clips_from_options(sk, [WALK_BVH], list(BUILTIN_CLIPS))}
    got = {c.name: c for c in clips}
    want = edited_quats(sk)
    # per motion the lead-in clip, then its cycle if it loops; the still last
    expected = ["cmu_12_01_walk"]
    expected += ["cmu_12_01_walk_loop"] if plain["cmu_12_01_walk"].loop else []
    for n in BUILTIN_CLIPS:
        expected += [n, f"{n}_loop"]
    assert [c.name for c in clips] == [*expected, "pose"]
    for name, base in plain.items():
        led = got[name]
        assert not led.loop
        assert angles(led.rotations[0], want).max() < 1e-5, name
        n = led.frame_count - base.frame_count
        assert n == 15, name
        np.testing.assert_array_equal(led.rotations[n:], base.rotations)
        np.testing.assert_array_equal(led.translations[n:], base.translations)
        if base.loop:
            cyc = got[f"{name}_loop"]
            assert cyc.loop
            np.testing.assert_array_equal(cyc.rotations, base.rotations)
            np.testing.assert_array_equal(cyc.translations, base.translations)
    still = got["pose"]
    assert still.frame_count == 1 and angles(still.rotations[0], want).max() < 1e-5
    np.testing.assert_allclose(still.translations[0], sk.rest_local[:, :3, 3], atol=1e-6)
    # the single-clip entry points agree with clips_from_options
    np.testing.assert_array_equal(
        bvh_clip(WALK_BVH, sk, opts).rotations, got["cmu_12_01_walk"].rotations
    )
    np.testing.assert_array_equal(
        posed_builtin_clip("jump", sk, opts).rotations, got["jump"].rotations
    )


def test_without_a_pose_nothing_changes():
    sk = template_skeleton()
    clips = clips_from_options(sk, [], ["run", "idle"])
    assert [c.name for c in clips] == ["run", "idle"] and all(c.loop for c in clips)
    np.testing.assert_array_equal(clips[0].rotations, builtin_clip("run", sk).rotations)


@pytest.mark.parametrize("root", ["in-place", "root-motion"])
def test_fixed_joints_are_held_in_the_edited_pose(pose_file, root):
    sk = template_skeleton()
    parts = ("arm_l", "head", "thigh_r")
    opts = MotionOptions(start_pose=pose_file, fix_joints=parts, root=root)
    fixed = resolve_fixed(sk.names, parts)
    want = edited_quats(sk)[fixed]
    clips = clips_from_options(sk, [WALK_BVH], ["run", "jump"], opts)
    assert len(clips) >= 5
    for clip in clips:
        worst = angles(
            clip.rotations[:, fixed], np.broadcast_to(want, clip.rotations[:, fixed].shape)
        ).max()
        assert worst < 1e-5, clip.name
        # the other joints still move
        free = np.setdiff1d(np.arange(len(sk.names)), fixed)
        if clip.frame_count > 1:
            moved = angles(
                clip.rotations[:, free],
                np.broadcast_to(clip.rotations[:1, free], clip.rotations[:, free].shape),
            )
            assert np.degrees(moved.max()) > 20, clip.name
    # without a pose they are held in the rest pose, as before
    rest = matrix_to_quat(sk.rest_local[:, :3, :3])[fixed]
    plain = clips_from_options(sk, [], ["run"], replace(opts, start_pose=None))[0]
    assert (
        angles(
            plain.rotations[:, fixed], np.broadcast_to(rest, plain.rotations[:, fixed].shape)
        ).max()
        < 1e-5
    )


def test_pose_on_a_rig_bound_in_another_pose(tmp_path):
    """On a rig bound in a photo pose, the edit applies in that rig's joint frames."""
    from test_motion_support import photo_pose_skeleton

    sk = photo_pose_skeleton()
    doc = pose_document(sk.names, edits(sk.names))
    path = tmp_path / "pose.json"
    path.write_text(json.dumps(doc))
    led = clips_from_options(sk, [], ["idle"], MotionOptions(start_pose=path))[0]
    want = sk.rest_local[:, :3, :3] @ edits(sk.names)
    assert angles(led.rotations[0], matrix_to_quat(want)).max() < 1e-5
    untouched = [i for i, n in enumerate(sk.names) if n not in EDITS]
    np.testing.assert_allclose(
        quat_to_matrix(led.rotations[0, untouched].astype(np.float64)),
        sk.rest_local[untouched, :3, :3],
        atol=1e-5,
    )


def test_still_clip_of_the_rest_pose_is_the_bind():
    sk = template_skeleton()
    still = still_clip(sk, sk.rest_local[:, :3, :3], 30)
    world = forward_kinematics(sk.parents, _locals(still, sk)[0])
    np.testing.assert_allclose(world, sk.bind_world, atol=1e-5)


def _locals(clip, sk) -> np.ndarray:
    out = np.zeros((clip.frame_count, len(sk.names), 4, 4))
    out[..., :3, :3] = quat_to_matrix(clip.rotations.astype(np.float64))
    out[..., :3, 3] = clip.translations
    out[..., 3, 3] = 1
    return out


# -- command line -----------------------------------------------------------------------------


def test_template_command_starts_in_the_pose(pose_file, tmp_path):
    from pxr import Usd, UsdSkel

    out = tmp_path / "x.usda"
    assert main(["template", "--pose", str(pose_file), "--clips", "run", "--out", str(out)]) == 0
    sk = template_skeleton()
    stage = Usd.Stage.Open(str(out))
    vset = stage.GetDefaultPrim().GetVariantSet("clip")
    assert set(vset.GetVariantNames()) == {"run", "run_loop", "pose"}
    assert vset.GetVariantSelection() == "run"  # the bound clip starts in the pose
    pose_local = np.array(sk.rest_local, dtype=np.float64)
    pose_local[:, :3, :3] = edited_locals(sk, edits(sk.names))
    want = forward_kinematics(sk.parents, pose_local)
    for name in ("run", "pose"):
        vset.SetVariantSelection(name)
        cache = UsdSkel.Cache()
        cache.Populate(UsdSkel.Root(stage.GetDefaultPrim()), Usd.TraverseInstanceProxies())
        query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton")))
        xf = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(0.0)))
        theirs = np.swapaxes(xf, -1, -2)  # USD matrices act on row vectors
        assert np.abs(theirs[:, :3, 3] - want[:, :3, 3]).max() < 1e-4, name
        turn = Rotation.from_matrix(theirs[:, :3, :3]).inv() * Rotation.from_matrix(want[:, :3, :3])
        assert np.degrees(turn.magnitude().max()) < 0.01, name


def test_template_command_bad_pose_writes_nothing(tmp_path, capsys):
    bad = _write(tmp_path, json.dumps({"format": "wakeup.pose", "joints": {"hip": [1, 0, 0, 0]}}))
    out = tmp_path / "x.usda"
    code = main(["template", "--pose", str(bad), "--clips", "run", "--out", str(out)])
    assert code == InputError.exit_code and not out.exists()
    assert "unknown joint 'hip'" in capsys.readouterr().err
    code = main(["template", "--pose", str(bad), "--pose-blend", "-2", "--out", str(out)])
    assert code == UsageError.exit_code and not out.exists()


def test_preview_shows_the_lead_in(pose_file, tmp_path):
    for clip in ("run", str(WALK_BVH)):
        out = tmp_path / "strip.png"
        args = ["motion", "preview", clip, "--pose", str(pose_file), "--frames", "6"]
        assert main([*args, "--out", str(out), "--overwrite"]) == 0
        img = cv2.imread(str(out))
        assert img is not None and img.shape[1] > img.shape[0]
