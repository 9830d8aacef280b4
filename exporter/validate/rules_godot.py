"""Godot 3 glTF rules: the names its importer gives bones and animations must stay distinct.

Godot 3.2's glTF importer renames every bone (`_sanitize_bone_name`) and strips characters
from animation names (`_sanitize_scene_name`); two joints that end up with one name get `_2`,
`_3` suffixes, two clips with one name keep only the last. `godot3_bone_name` and
`godot3_animation_name` model those renamings; tests/test_consumers_godot.py checks them
against Godot 3.2.3's own import of every character we write.
"""

from __future__ import annotations

import re

from exporter.validate.model import Finding
from exporter.validate.registry import GLTF_FORMATS, Rule, register


def _camel_split(name: str) -> str:
    """Godot 3's `camelcase_to_underscore`: an `_` before an upper-case letter that follows
    a lower-case letter, before the last capital of an acronym followed by two lower-case
    letters, before the first digit of a number, and before a letter that follows a digit
    when the next character is a lower-case letter or a digit (ASCII classes only)."""

    def at(i: int) -> str:
        return name[i] if 0 <= i < len(name) else ""

    def upper(c: str) -> bool:
        return "A" <= c <= "Z" and c != ""

    def lower(c: str) -> bool:
        return "a" <= c <= "z" and c != ""

    def digit(c: str) -> bool:
        return "0" <= c <= "9" and c != ""

    out = []
    for i, ch in enumerate(name):
        prev, nxt, nxt2 = at(i - 1), at(i + 1), at(i + 2)
        split = i > 0 and (
            (upper(ch) and not upper(prev) and not digit(prev))
            or (upper(ch) and upper(prev) and lower(nxt) and lower(nxt2))
            or (digit(ch) and not digit(prev))
            or (not digit(ch) and digit(prev) and (lower(nxt) or digit(nxt)))
        )
        out.append("_" + ch if split else ch)
    return "".join(out)


def godot3_bone_name(name: str) -> str:
    """The name Godot 3's glTF importer gives a joint node called `name` (before the `_2`
    suffix of a collision): camelCase split at `_` and lower-cased, characters other than
    ASCII letters, digits, `_` and space dropped, spaces and runs of `_` made one `_`, and
    leading zeros of every number dropped (`spine_01` -> `spine_1`, `Root` -> `root`)."""
    s = _camel_split(name).lower()
    s = re.sub(r"[^a-zA-Z0-9_ ]+", "", s)
    s = re.sub(r" +", "_", s)
    s = re.sub(r"_+", "_", s)
    return re.sub(r"0+(\d+)", r"\1", s)


def godot3_animation_name(name: str) -> str:
    """The AnimationPlayer name Godot 3 gives a glTF animation: characters other than ASCII
    letters, digits, `_`, space and `-` removed."""
    return re.sub(r"[^a-zA-Z0-9_ -]+", "", name)


def _collisions(names: list[str], rename) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(rename(n), []).append(n)
    return {k: v for k, v in groups.items() if len(v) > 1}


@register
class GodotBoneNames(Rule):
    id = "godot.skel.bone_names"
    summary = "Joint names stay distinct under Godot 3's bone renaming."
    doc = """
    Godot 3's glTF importer renames bones: camelCase is split with `_` and lower-cased,
    punctuation dropped, `_` runs merged and numbers lose their leading zeros, so `Spine01`,
    `spine_01` and `spine_1` all become `spine_1`; the second and third get `_2`, `_3`
    suffixes, and animations or retargeting written for the original names miss them.
    Source: Godot 3.2 editor/import/editor_scene_importer_gltf.cpp (_sanitize_bone_name,
    _gen_unique_bone_name), checked on Godot 3.2.3 by tests/test_consumers_godot.py.
    """
    hint = "Rename the joints so their lower-case, zero-stripped names differ."
    formats = GLTF_FORMATS
    phase = "gltf"

    def check(self, ctx, params):
        g = ctx.gltf
        if g is None:
            return
        for si, skin in enumerate(g.skins or []):
            names = [g.nodes[j].name or "" for j in skin.joints or []]
            for renamed, group in sorted(_collisions(names, godot3_bone_name).items()):
                yield Finding(
                    f"joints {group} all become Godot 3 bone {renamed!r}",
                    prim=f"/skins/{si}",
                    hint=self.hint,
                )


@register
class GodotAnimationNames(Rule):
    id = "godot.anim.names"
    summary = "Animation names stay distinct when Godot 3 strips their punctuation."
    doc = """
    Godot 3's glTF importer keeps only ASCII letters, digits, `_`, space and `-` of an
    animation's name, then adds it to the AnimationPlayer by that name: `walk.v2` and
    `walkv2` are both `walkv2`, and the second replaces the first (a clip is lost).
    Source: Godot 3.2 editor/import/editor_scene_importer_gltf.cpp (_parse_animations,
    _sanitize_scene_name), checked on Godot 3.2.3 by tests/test_consumers_godot.py.
    """
    hint = "Rename the clips so their names differ in letters, digits, '_', ' ' or '-'."
    formats = GLTF_FORMATS
    phase = "gltf"

    def check(self, ctx, params):
        g = ctx.gltf
        if g is None:
            return
        names = [a.name or "" for a in g.animations or []]
        for renamed, group in sorted(_collisions(names, godot3_animation_name).items()):
            yield Finding(
                f"animations {group} are all Godot 3 animation {renamed!r}; one survives",
                prim="/animations",
                hint=self.hint,
            )
