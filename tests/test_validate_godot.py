"""The Godot 3 renaming model behind the `godot` profile's name rules.

The expected names are what Godot 3.2.3's glTF importer (Debian godot3-server) made of joints
and clips so named; tests/test_consumers_godot.py checks the model on every character too.
"""

from __future__ import annotations

import pytest

from exporter.validate.rules_godot import godot3_animation_name, godot3_bone_name

# joint node name -> the bone name Godot 3.2.3 imported it as
GODOT_BONES = {
    "Root": "root",
    "spine01": "spine_1",
    "spine_01": "spine_1",
    "Spine_01": "spine_1",
    "spine__2": "spine_2",
    "thumb_03_r": "thumb_3_r",
    "leg100": "leg_10",
    "Leg10": "leg_10",
    "x007y": "x_7y",
    "x0": "x_0",
    "Hand2Left": "hand_2_left",
    "ab1cd": "ab_1_cd",
    "A1B": "a_1b",
    "a1B2c": "a_1_b_2c",
    "foo_bar2_baz": "foo_bar_2_baz",
    "HTTPServer": "http_server",
    "IKFoot": "ik_foot",
    "upperArm": "upper_arm",
    "ABc": "abc",
    "aBC": "a_bc",
    "R_Arm": "r_arm",
    "arm.L": "arm_l",
    "mixamorig:Hips": "mixamorig_hips",
    "a  b": "a_b",
    "a-b": "ab",
    "_a": "_a",
}


@pytest.mark.parametrize(("name", "godot"), sorted(GODOT_BONES.items()))
def test_bone_names_as_godot_3_imports_them(name, godot):
    assert godot3_bone_name(name) == godot


def test_animation_names_keep_letters_digits_and_separators():
    assert godot3_animation_name("a.b") == godot3_animation_name("ab") == "ab"
    assert godot3_animation_name("cmu_12_01 walk-2") == "cmu_12_01 walk-2"
