"""Godot 3 (Debian's headless `godot3-server`) imports and plays every kind of .glb we write.

Each character goes into a throwaway Godot project. `--export-pack` makes the editor import
the .glb and exit (`-e --quit` imports, then never quits); the import settings are the
README's Godot recipe: Animation > FPS at the clips' rate, the lossy optimizer off. Then
tools/godot_check.gd, run by the engine, reports the Skeleton, the skinned MeshInstance, the
AnimationPlayer's animations and, at three times per clip, every bone's world pose after
`seek(t, true)`; those poses must match the joint world transforms UsdSkel computes from our
.usda at the same times within 1 mm and 0.1 degrees.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel
from scipy.spatial.transform import Rotation
from testdata import PHOTOS, mocap_files

from exporter.character import Character
from exporter.gltf import write_glb
from exporter.usd import ExportOptions, write_character
from exporter.usd.stage import clip_prim_names
from exporter.validate import validate
from exporter.validate.rules_godot import godot3_animation_name, godot3_bone_name

pytestmark = [pytest.mark.consumers, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "tools" / "godot_check.gd"
SAMPLE = REPO / "samples" / "person"
PHOTO = PHOTOS / "pifu_ryota"
MAX_MM = 1.0
MAX_DEG = 0.1
TIMEOUT = 120  # seconds per Godot run; an import takes about 2 s
PROJECT = 'config_version=4\n\n[application]\n\nconfig/name="wakeup check"\n'
# an export preset, so `--export-pack pck` imports the project's files and exits
PRESET = (
    '[preset.0]\n\nname="pck"\nplatform="Linux/X11"\nrunnable=true\nexport_filter="all_resources"\n'
)


def import_settings(character: Character) -> str:
    """The .import file of the recipe: bake at the clips' one rate, no lossy optimizer."""
    rates = {float(c.fps) for c in character.clips}
    assert len(rates) == 1, f"clips at several rates {sorted(rates)}: Godot bakes at one"
    return (
        '[remap]\n\nimporter="scene"\n\n[params]\n\n'
        f"animation/fps={rates.pop():g}\nanimation/optimizer/enabled=false\n"
    )


def clip_times(character: Character) -> dict[str, list[float]]:
    """Per Godot animation name: the first frame, a time between two middle frames, the last."""
    return {
        godot3_animation_name(c.name): [
            0.0,
            (c.frame_count // 2 + 0.5) / c.fps,
            (c.frame_count - 1) / c.fps,
        ]
        for c in character.clips
    }


def run_godot(godot: Path, args: list[str], project: Path) -> None:
    env = dict(os.environ)
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        env[var] = str(project.parent / f"godot-{var.lower()}")  # no editor state in ~
    proc = subprocess.run(
        [str(godot), "--path", str(project), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def godot_report(godot: Path, glb: Path, work: Path, settings: str | None, times: dict) -> dict:
    """Import `glb` into a new project under `work` (with `settings` as its .import file, or
    Godot's defaults when None) and return tools/godot_check.gd's report."""
    project = work / "project"
    project.mkdir(parents=True)
    (project / "project.godot").write_text(PROJECT)
    (project / "export_presets.cfg").write_text(PRESET)
    shutil.copy(glb, project / "character.glb")
    if settings is not None:
        (project / "character.glb.import").write_text(settings)
    run_godot(godot, ["--export-pack", "pck", str(work / "character.pck")], project)
    assert list((project / ".import").glob("character.glb-*.scn")), "Godot imported nothing"
    shutil.copy(SCRIPT, project / SCRIPT.name)
    request = {"scene": "res://character.glb", "out": "res://report.json", "times": times}
    (project / "request.json").write_text(json.dumps(request))
    run_godot(godot, ["-s", f"res://{SCRIPT.name}"], project)
    report = json.loads((project / "report.json").read_text())
    assert report["error"] is None, report["error"]
    return report


def usd_world(usda: Path, character: Character, times: dict) -> dict[str, list[np.ndarray]]:
    """Per Godot animation name: (J, 4, 4) joint world transforms (column vectors) that
    UsdSkel computes from `usda` with that clip's variant selected, at each of `times`."""
    stage = Usd.Stage.Open(str(usda))
    root = UsdSkel.Root(stage.GetDefaultPrim())
    variants = root.GetPrim().GetVariantSets().GetVariantSet("clip")
    tcps = stage.GetTimeCodesPerSecond()
    out = {}
    for clip, variant in zip(character.clips, clip_prim_names(character), strict=True):
        variants.SetVariantSelection(variant)
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.TraverseInstanceProxies())
        (binding,) = cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
        query = cache.GetSkelQuery(binding.GetSkeleton())
        name = godot3_animation_name(clip.name)
        out[name] = [
            np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(t * tcps))).transpose(
                0, 2, 1
            )
            for t in times[name]
        ]
    return out


def pose_errors(report: dict, expected: dict, character: Character) -> list[tuple]:
    """(mm, degrees, animation, time, bone) for every bone at every compared time."""
    bones = report["skeletons"][0]["bones"]
    order = [bones.index(godot3_bone_name(n)) for n in character.skeleton.names]
    rows = []
    for anim, poses in report["players"][0]["poses"].items():
        for pose, usd in zip(poses, expected[anim], strict=True):
            got = np.array(pose["bones"], np.float64).reshape(-1, 3, 4)[order]
            mm = 1000.0 * np.linalg.norm(got[:, :, 3] - usd[:, :3, 3], axis=1)
            rel = np.einsum("jik,jil->jkl", usd[:, :3, :3], got[:, :3, :3])
            deg = np.degrees(Rotation.from_matrix(rel).magnitude())
            rows += [
                (float(m), float(d), anim, pose["time"], n)
                for m, d, n in zip(mm, deg, character.skeleton.names, strict=True)
            ]
    return rows


def check_poses(report: dict, expected: dict, character: Character) -> tuple[float, float]:
    """Every bone within MAX_MM and MAX_DEG of UsdSkel; returns the largest differences."""
    rows = pose_errors(report, expected, character)
    bad = sorted((r for r in rows if r[0] > MAX_MM or r[1] > MAX_DEG), reverse=True)
    assert not bad, "Godot's bone poses differ from UsdSkel's: " + "; ".join(
        f"{a} at {t:.3f} s, {n}: {m:.3f} mm, {d:.3f} deg" for m, d, a, t, n in bad[:8]
    )
    return max(r[0] for r in rows), max(r[1] for r in rows)


def check_scene(report: dict, character: Character) -> None:
    """One Skeleton with our joints under Godot's names and parents, one skinned mesh on it,
    one AnimationPlayer with every clip at its length, one track per joint."""
    names = character.skeleton.names
    (skeleton,) = report["skeletons"]
    assert skeleton["bones"] == [godot3_bone_name(n) for n in names]
    parents = [int(p) for p in character.skeleton.parents]
    assert skeleton["parents"] == parents
    (mesh,) = report["meshes"]
    assert mesh["skin"] and mesh["skeleton"] == skeleton["name"] and mesh["surfaces"] == 1
    (player,) = report["players"]
    anims = player["animations"]
    assert sorted(anims) == sorted(godot3_animation_name(c.name) for c in character.clips)
    for clip in character.clips:
        anim = anims[godot3_animation_name(clip.name)]
        assert anim["length"] == pytest.approx((clip.frame_count - 1) / clip.fps, abs=1e-5)
        assert anim["tracks"] == len(names)
        # Godot 3 loops only clips named loop*/ *loop / cycle* / *cycle (README recipe)
        looping = clip.name.startswith(("loop", "cycle")) or clip.name.endswith(("loop", "cycle"))
        assert anim["loop"] == looping


def play_in_godot(godot: Path, character: Character, work: Path, glb_from=None) -> tuple:
    """Write `character` (the .glb from `glb_from` when given), import and play it in Godot;
    returns Godot's report and UsdSkel's joint world transforms at the same times."""
    work.mkdir(parents=True, exist_ok=True)
    glb = write_glb(glb_from or character, work / "character.glb")
    usda = write_character(character, work / "character.usda", ExportOptions())
    times = clip_times(character)
    report = godot_report(godot, glb, work / "godot", import_settings(character), times)
    return report, usd_world(usda, character, times)


def _build(photo: Path, **options) -> Character:
    from exporter.pipeline import BuildOptions, build

    return build(photo / "image.png", BuildOptions(mask=photo / "mask.png", **options)).character


def _template(every_clip: bool) -> Character:
    from exporter.motion.procedural import BUILTIN_CLIPS
    from exporter.pipeline import template_character

    if every_clip:
        return template_character(BUILTIN_CLIPS, tuple(mocap_files()))
    return template_character()


CHARACTERS = {
    "template": lambda: _template(False),
    "every_clip": lambda: _template(True),
    "sample": lambda: _build(SAMPLE, annotations=SAMPLE / "keypoints.json"),
    "photo": lambda: _build(PHOTO),
}


@pytest.mark.parametrize("name", list(CHARACTERS))
def test_godot_plays_what_usdskel_plays(godot, tmp_path, name):
    character = CHARACTERS[name]()
    report, expected = play_in_godot(godot, character, tmp_path)
    profile = validate([tmp_path / "character.glb"], ["godot"]).assets[0]
    assert profile.profiles == {"godot": "pass"}, [i.to_dict() for i in profile.issues]
    check_scene(report, character)
    mm, deg = check_poses(report, expected, character)
    print(f"godot {name}: max {mm:.4f} mm, {deg:.4f} deg over {len(character.clips)} clips")


def test_a_corrupted_bone_fails(godot, tmp_path):
    """Mutation: one bone's rotation keys turned by 1 degree in the .glb only fail the pose
    comparison, at that bone and the bones it carries, and nowhere else."""
    character = _template(False)
    clip = character.clips[0]
    names, parents = character.skeleton.names, character.skeleton.parents
    j = names.index("lowerarm_l")
    turn = Rotation.from_rotvec([np.radians(1.0), 0.0, 0.0])
    rotations = clip.rotations.copy()
    rotations[:, j] = (
        (Rotation.from_quat(rotations[:, j], scalar_first=True) * turn)
        .as_quat(scalar_first=True)
        .astype(np.float32)
    )
    corrupted = replace(character, clips=(replace(clip, rotations=rotations),))
    report, expected = play_in_godot(godot, character, tmp_path, glb_from=corrupted)
    check_scene(report, character)
    with pytest.raises(AssertionError, match="differ from UsdSkel"):
        check_poses(report, expected, character)
    carried = {j}
    for k in range(len(names)):  # parents come first
        if parents[k] in carried:
            carried.add(k)
    rows = pose_errors(report, expected, character)
    failing = {r[4] for r in rows if r[0] > MAX_MM or r[1] > MAX_DEG}
    assert failing == {names[k] for k in carried}
    assert max(r[1] for r in rows if r[4] == "lowerarm_l") == pytest.approx(1.0, abs=0.01)


def test_godot_defaults_resample_the_clips(godot, tmp_path):
    """Why the recipe sets the import FPS: Godot's defaults (15 fps bake, lossy optimizer)
    move bones by more than the tolerance between the baked keys."""
    character = _template(False)
    glb = write_glb(character, tmp_path / "character.glb")
    usda = write_character(character, tmp_path / "character.usda", ExportOptions())
    times = clip_times(character)
    report = godot_report(godot, glb, tmp_path / "godot", None, times)
    rows = pose_errors(report, usd_world(usda, character, times), character)
    assert max(r[0] for r in rows) > 10 * MAX_MM
