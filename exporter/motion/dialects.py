"""Joint-name dialects of BVH skeletons, mapped onto the `game_engine` rig's UE-mannequin names.

Each dialect maps a target joint (``pelvis``, ``thigh_l``, ...) to the source joint that drives
it. Detection picks the dialect whose names the file holds best, after stripping namespace
prefixes such as ``mixamorig:``. Skeletons in no known dialect need a user map, a JSON file
following ``schemas/motion-map.schema.json``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exporter.errors import InputError
from exporter.resources import SCHEMAS

# Target joints every humanoid map must provide (the limbs, the torso ends and the head).
CORE_JOINTS: tuple[str, ...] = (
    "pelvis",
    "head",
    "upperarm_l",
    "lowerarm_l",
    "hand_l",
    "upperarm_r",
    "lowerarm_r",
    "hand_r",
    "thigh_l",
    "calf_l",
    "foot_l",
    "thigh_r",
    "calf_r",
    "foot_r",
)

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def _sided(table: dict[str, str], left: str, right: str) -> dict[str, str]:
    """Expand ``{"thigh_{s}": "{S}UpLeg"}`` for both sides; {S} is the dialect's side word."""
    out: dict[str, str] = {}
    for tgt, src in table.items():
        if "{s}" in tgt:
            out[tgt.format(s="l")] = src.format(S=left)
            out[tgt.format(s="r")] = src.format(S=right)
        else:
            out[tgt] = src
    return out


def _fingers(pattern: str, names: dict[str, str], left: str, right: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for finger in FINGERS:
        for k in (1, 2, 3):
            for s, side in (("l", left), ("r", right)):
                out[f"{finger}_0{k}_{s}"] = pattern.format(S=side, F=names[finger], k=k)
    return out


_MB_FINGERS = {f: f.capitalize() for f in FINGERS}
_CC_FINGERS = {
    "thumb": "Thumb",
    "index": "Index",
    "middle": "Mid",
    "ring": "Ring",
    "pinky": "Pinky",
}

DIALECTS: dict[str, dict[str, str | tuple[str, ...]]] = {
    # CMU ASF names, as ASF/AMC to BVH converters keep them (lfemur, ltibia, lhumerus, ...).
    "cmu_asf": {
        "pelvis": ("root", "hip", "Hips", "hips"),
        "spine_01": "lowerback",
        "spine_02": "upperback",
        "spine_03": "thorax",
        "neck_01": "lowerneck",
        "head": "head",
        **{
            f"{t}_{s}": f"{s}{a}"
            for s in ("l", "r")
            for t, a in (
                ("clavicle", "clavicle"),
                ("upperarm", "humerus"),
                ("lowerarm", "radius"),
                ("hand", "wrist"),
                ("thigh", "femur"),
                ("calf", "tibia"),
                ("foot", "foot"),
                ("ball", "toes"),
            )
        },
    },
    # CMU via cgspeed's MotionBuilder-friendly release (and the ASF-derived names).
    "cmu": _sided(
        {
            "pelvis": "Hips",
            "spine_01": "LowerBack",
            "spine_02": "Spine",
            "spine_03": "Spine1",
            "neck_01": "Neck1",
            "head": "Head",
            "clavicle_{s}": "{S}Shoulder",
            "upperarm_{s}": "{S}Arm",
            "lowerarm_{s}": "{S}ForeArm",
            "hand_{s}": "{S}Hand",
            "thigh_{s}": "{S}UpLeg",
            "calf_{s}": "{S}Leg",
            "foot_{s}": "{S}Foot",
            "ball_{s}": "{S}ToeBase",
        },
        "Left",
        "Right",
    ),
    # CMU via cgspeed's 3dsMax-friendly release (LHipJoint, LeftHip, LeftKnee, LeftAnkle, ...).
    "cmu_3dsmax": _sided(
        {
            "pelvis": "Hips",
            "spine_01": "lowerback",
            "spine_02": "Chest",
            "spine_03": "Chest2",
            "neck_01": "Neck",
            "head": "Head",
            "clavicle_{s}": "{S}Collar",
            "upperarm_{s}": "{S}Shoulder",
            "lowerarm_{s}": "{S}Elbow",
            "hand_{s}": "{S}Wrist",
            "thigh_{s}": "{S}Hip",
            "calf_{s}": "{S}Knee",
            "foot_{s}": "{S}Ankle",
            "ball_{s}": "{S}Toe",
        },
        "Left",
        "Right",
    ),
    # FAIR / AnimatedDrawings (Hips, Spine..Spine3, Neck, Head, ...).
    "fair": _sided(
        {
            "pelvis": "Hips",
            "spine_01": "Spine",
            "spine_02": "Spine2",
            "spine_03": "Spine3",
            "neck_01": "Neck",
            "head": "Head",
            "clavicle_{s}": "{S}Shoulder",
            "upperarm_{s}": "{S}Arm",
            "lowerarm_{s}": "{S}ForeArm",
            "hand_{s}": "{S}Hand",
            "thigh_{s}": "{S}UpLeg",
            "calf_{s}": "{S}Leg",
            "foot_{s}": "{S}Foot",
            "ball_{s}": "{S}ToeBase",
        },
        "Left",
        "Right",
    ),
    # MotionBuilder / HumanIK names; Mixamo uses them behind a ``mixamorig:`` namespace.
    "motionbuilder": {
        **_sided(
            {
                "pelvis": "Hips",
                "spine_01": "Spine",
                "spine_02": "Spine1",
                "spine_03": "Spine2",
                "neck_01": "Neck",
                "head": "Head",
                "clavicle_{s}": "{S}Shoulder",
                "upperarm_{s}": "{S}Arm",
                "lowerarm_{s}": "{S}ForeArm",
                "hand_{s}": "{S}Hand",
                "thigh_{s}": "{S}UpLeg",
                "calf_{s}": "{S}Leg",
                "foot_{s}": "{S}Foot",
                "ball_{s}": "{S}ToeBase",
            },
            "Left",
            "Right",
        ),
        **_fingers("{S}Hand{F}{k}", _MB_FINGERS, "Left", "Right"),
    },
    # Unreal Engine mannequin: the target's own names.
    "ue_mannequin": {
        **{
            n: n
            for n in (
                "pelvis",
                "spine_01",
                "spine_02",
                "spine_03",
                "neck_01",
                "head",
            )
        },
        **_sided(
            {
                f"{b}_{{s}}": f"{b}_{{S}}"
                for b in (
                    "clavicle",
                    "upperarm",
                    "lowerarm",
                    "hand",
                    "thigh",
                    "calf",
                    "foot",
                    "ball",
                )
            },
            "l",
            "r",
        ),
        **{
            f"{f}_0{k}_{s}": f"{f}_0{k}_{s}" for f in FINGERS for k in (1, 2, 3) for s in ("l", "r")
        },
    },
    # Reallusion Character Creator / iClone (CC_Base_*).
    "reallusion_cc": {
        **_sided(
            {
                "pelvis": "CC_Base_Hip",
                "spine_01": "CC_Base_Waist",
                "spine_02": "CC_Base_Spine01",
                "spine_03": "CC_Base_Spine02",
                "neck_01": "CC_Base_NeckTwist01",
                "head": "CC_Base_Head",
                "clavicle_{s}": "CC_Base_{S}_Clavicle",
                "upperarm_{s}": "CC_Base_{S}_Upperarm",
                "lowerarm_{s}": "CC_Base_{S}_Forearm",
                "hand_{s}": "CC_Base_{S}_Hand",
                "thigh_{s}": "CC_Base_{S}_Thigh",
                "calf_{s}": "CC_Base_{S}_Calf",
                "foot_{s}": "CC_Base_{S}_Foot",
                "ball_{s}": "CC_Base_{S}_ToeBase",
            },
            "L",
            "R",
        ),
        **_fingers("CC_Base_{S}_{F}{k}", _CC_FINGERS, "L", "R"),
    },
}

# Joints only one dialect has: a tie-breaker when several dialects match all their names.
_MARKERS: dict[str, tuple[str, ...]] = {
    "cmu_asf": ("lhipjoint", "upperneck", "lfingers"),
    "cmu": ("LHipJoint", "LowerBack", "Neck1"),
    "cmu_3dsmax": ("LHipJoint", "lowerback", "LeftCollar"),
    "fair": ("Spine3", "LeftHandEnd", "RightHandEnd"),
    "motionbuilder": (),
    "ue_mannequin": ("Root", "root"),
    "reallusion_cc": ("RL_BoneRoot", "CC_Base_BoneRoot"),
}


@dataclass(frozen=True)
class JointMap:
    """Target joint name -> source joint index, with the dialect name it came from."""

    dialect: str
    joints: dict[str, int]
    up_axis: str | None = None  # user override: "x", "y", "z", "-x", ...
    meters_per_unit: float | None = None  # user override of the units


def strip_namespace(name: str) -> str:
    """``mixamorig:LeftArm`` -> ``LeftArm``; names without a namespace stay as they are."""
    return name.rsplit(":", 1)[-1].rsplit("|", 1)[-1]


def _candidates(entry: str | tuple[str, ...]) -> tuple[str, ...]:
    return (entry,) if isinstance(entry, str) else entry


def detect_dialect(names: tuple[str, ...]) -> JointMap | None:
    """The best matching known dialect, or None when no dialect has all core joints."""
    plain = [strip_namespace(n) for n in names]
    index = {n: i for i, n in enumerate(plain)}
    best: tuple[tuple[int, int, int, int], str, dict[str, int]] | None = None
    for dialect, table in DIALECTS.items():
        found = {}
        for t, s in table.items():
            hit = next((c for c in _candidates(s) if c in index), None)
            if hit is not None:
                found[t] = index[hit]
        if not all(t in found for t in CORE_JOINTS):
            continue
        markers = sum(m in index for m in _MARKERS[dialect])
        body = sum(not t.startswith(FINGERS) for t in found)
        key = (body, markers, len(found), -list(DIALECTS).index(dialect))
        if best is None or key > best[0]:
            best = (key, dialect, found)
    if best is None:
        return None
    dialect = best[1]
    if dialect == "motionbuilder" and any(n.lower().startswith("mixamorig") for n in names):
        dialect = "mixamo"
    return JointMap(dialect=dialect, joints=best[2])


def load_map(path: str | Path, names: tuple[str, ...]) -> JointMap:
    """A user joint map (JSON, ``schemas/motion-map.schema.json``) checked against `names`."""
    import jsonschema

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read joint map {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}, line {exc.lineno}: not valid JSON ({exc.msg})") from exc
    schema = json.loads(map_schema_path().read_text(encoding="utf-8"))
    try:
        jsonschema.validate(data, schema)
    except jsonschema.ValidationError as exc:
        where = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise InputError(f"{path}: joint map invalid at {where}: {exc.message}") from None
    index = {n: i for i, n in enumerate(names)}
    plain = {strip_namespace(n): i for i, n in enumerate(names)}
    joints: dict[str, int] = {}
    for target, source in data["joints"].items():
        i = index.get(source, plain.get(source))
        if i is None:
            raise InputError(
                f"{path}: joint map sends {target!r} to {source!r}, which the BVH does not have"
            )
        joints[target] = i
    missing = [t for t in CORE_JOINTS if t not in joints]
    if missing:
        raise InputError(f"{path}: joint map lacks the core joints {', '.join(missing)}")
    return JointMap(
        dialect=str(data.get("name", path.stem)),
        joints=joints,
        up_axis=data.get("up_axis"),
        meters_per_unit=data.get("meters_per_unit"),
    )


def map_schema_path() -> Path:
    return SCHEMAS / "motion-map.schema.json"


def is_left(name: str) -> bool:
    """Whether a joint name, in any known dialect, is on the character's left side."""
    n = strip_namespace(name)
    low = n.lower()
    return (
        low.startswith("left")
        or low.endswith(("_l", ".l"))
        or "_l_" in low
        or bool(re.match(r"^l[A-Z]", n))
        or (low.startswith("l") and low[1:].startswith(("hip", "thumb", "hand", "finger")))
    )


def count_extremities(parents: np.ndarray) -> int:
    """How many leaf chains branch off a skeleton (a humanoid has at least 5: arms, legs, head)."""
    parents = np.asarray(parents)
    has_child = np.zeros(len(parents), dtype=bool)
    has_child[parents[parents >= 0]] = True
    return int((~has_child).sum())


def unmapped_error(source: str, names: tuple[str, ...], parents: np.ndarray) -> InputError:
    """The error for a skeleton no dialect matches: non-humanoid, or humanoid with odd names."""
    plain = {strip_namespace(n) for n in names}
    closest = []
    for dialect, table in DIALECTS.items():
        missing = [
            f"{t} ({' or '.join(_candidates(table[t]))})"
            for t in CORE_JOINTS
            if not any(c in plain for c in _candidates(table[t]))
        ]
        closest.append((len(missing), dialect, missing))
    closest.sort()
    _n_missing, dialect, missing = closest[0]
    listed = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    if len(names) < 10 or count_extremities(parents) < 5:
        return InputError(
            f"{source}: the skeleton does not look like a humanoid ({len(names)} joints, "
            f"{count_extremities(parents)} limb ends: {listed}); wakeup retargets human "
            "skeletons only (two arms, two legs, a head)"
        )
    return InputError(
        f"{source}: unknown joint-name dialect (joints: {listed}); closest is {dialect}, "
        f"missing {', '.join(missing[:6])}. Write a joint map JSON "
        "(schema schemas/motion-map.schema.json) and pass it with --motion-map"
    )
