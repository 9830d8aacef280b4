"""The Python API: `import exporter` and three lines build and save a character; option
classes check themselves and name the option; the CLI says the option's flag."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

import exporter
from exporter.cli import build_parser
from exporter.cli.common import error_message, flag

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "samples" / "person"

#: The README's three-line script, with cheap options (the sample's own keypoints and mask).
SCRIPT = """\
import exporter
result = exporter.build({image!r}, exporter.BuildOptions(annotations={kp!r}, mask={mask!r},
    texture_size=256, triangles=3000, clip_names=("idle",)))
exporter.save(result, {out!r})
"""


@pytest.fixture(scope="module")
def scripted(tmp_path_factory) -> tuple[exporter.BuildResult, Path]:
    """The script run as written; its `result` and the asset it saved."""
    out = tmp_path_factory.mktemp("api") / "hero.glb"
    script = SCRIPT.format(
        image=str(SAMPLE / "image.png"),
        kp=str(SAMPLE / "keypoints.json"),
        mask=str(SAMPLE / "mask.png"),
        out=str(out),
    )
    assert len(script.splitlines()) == 4  # three statements, the second over two lines
    namespace: dict = {}
    exec(script, namespace)
    return namespace["result"], out


def test_three_line_script_writes_a_character(scripted):
    result, saved = scripted
    assert [p.name for p in saved.parent.iterdir()] == ["hero.glb"]
    character = exporter.read_character(saved)
    assert isinstance(character, exporter.Character)
    assert [c.name for c in character.clips] == ["idle"]
    assert len(character.mesh.faces) == len(result.character.mesh.faces)
    assert character.skeleton.names == result.character.skeleton.names


def test_save_folder_reports_the_build_timings(scripted, tmp_path):
    """A folder save with no progress of its own still reports the build's stages (kept in
    the result) before its own."""
    result, _ = scripted
    report = exporter.save(
        result, tmp_path / "out", "glb,usda", options=exporter.SaveOptions(validate=False)
    )
    assert report["assets"] == ["character.glb", "character.usda"]
    stages = list(report["timings_s"])
    assert stages[: len(result.timings)] == list(result.timings)
    assert {"fit", "texture", "export", "preview"} <= set(stages)
    on_disk = json.loads((tmp_path / "out" / "report.json").read_text())
    assert on_disk["timings_s"] == report["timings_s"]
    with pytest.raises(exporter.UsageError, match="names its format"):
        exporter.save(result, tmp_path / "x.glb", "usdz")


def test_read_character_by_suffix(tmp_path):
    with pytest.raises(exporter.InputError, match="not a character asset"):
        exporter.read_character(tmp_path / "t.obj")


def test_import_is_cheap_and_names_the_api():
    """`import exporter` loads no room; the public names resolve on use."""
    code = "import sys, exporter; print(sorted(m for m in sys.modules if m.startswith('exporter')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.replace("'", '"')) == ["exporter", "exporter.errors"]
    for name in ("build", "BuildOptions", "save", "validate", "read_character", "Character"):
        assert callable(getattr(exporter, name)), name
    assert issubclass(exporter.UsageError, exporter.WakeupError)
    assert exporter.validate.__module__ == "exporter.validate"


@pytest.mark.parametrize(
    ("kwargs", "option", "flag_name"),
    [
        ({"texture_size": 1000}, "texture_size", "--texture-size"),
        ({"triangles": 100}, "triangles", "--triangles"),
        ({"clip_names": ("moonwalk",)}, "clip_names", "--clips"),
        ({"max_influences": 5}, "max_influences", "--influences"),
        ({"back": "paint"}, "back", "--back"),
        ({"person": 0}, "person", "--person"),
    ],
)
def test_build_options_check_themselves(kwargs, option, flag_name):
    with pytest.raises(exporter.UsageError) as info:
        exporter.BuildOptions(**kwargs)
    assert info.value.option == option
    assert str(info.value).startswith(f"{option}: ")
    assert error_message(info.value).startswith(f"{flag_name}: ")


def test_motion_and_save_options_check_themselves():
    with pytest.raises(exporter.UsageError) as info:
        exporter.MotionOptions(fps=0)
    assert error_message(info.value).startswith("--fps: ")
    with pytest.raises(exporter.UsageError) as info:
        exporter.MotionOptions(meters_per_unit=-1.0)
    assert error_message(info.value).startswith("--units: ")
    with pytest.raises(exporter.UsageError) as info:
        exporter.SaveOptions(formats=("obj",))
    assert error_message(info.value).startswith("--format: ")
    with pytest.raises(exporter.UsageError) as info:
        exporter.SaveOptions(up_axis="X")
    assert error_message(info.value).startswith("--up-axis: ")


#: Option fields no `wakeup build` flag sets (the working resolution; the nested options
#: object; the clip's name, taken from its file; validation, turned off by --no-validate).
NO_FLAG = {"person_px", "motion", "motion.name", "validate"}


def test_every_option_has_its_build_flag():
    """Each field of the option classes maps (`cli.common.flag`) to a real `build` flag."""
    parser = build_parser()
    build = parser._subparsers._group_actions[0].choices["build"]
    flags = {s for a in build._actions for s in a.option_strings}
    fields = [f.name for f in dataclasses.fields(exporter.BuildOptions)]
    fields += [f"motion.{f.name}" for f in dataclasses.fields(exporter.MotionOptions)]
    fields += [f.name for f in dataclasses.fields(exporter.SaveOptions)]
    missing = [f for f in fields if f not in NO_FLAG and flag(f) not in flags]
    assert not missing, missing


def test_cli_help_states_the_library_defaults():
    """The CLI leaves these options unset; its help quotes the defaults the rooms own."""
    from exporter.surface import DEFAULT_TRIANGLES, MIN_TRIANGLES
    from exporter.texture import DEFAULT_TEXTURE_SIZE, MAX_TEXTURE_SIZE

    parser = build_parser()
    build = parser._subparsers._group_actions[0].choices["build"]
    helps = {s: a.help for a in build._actions for s in a.option_strings}
    assert f"default {DEFAULT_TRIANGLES})" in helps["--triangles"]
    assert f"at least {MIN_TRIANGLES}" in helps["--triangles"]
    assert f"default {DEFAULT_TEXTURE_SIZE})" in helps["--texture-size"]
    assert f"to {MAX_TEXTURE_SIZE}" in helps["--texture-size"]
    options = exporter.BuildOptions()
    assert (options.triangles, options.texture_size) == (DEFAULT_TRIANGLES, DEFAULT_TEXTURE_SIZE)
