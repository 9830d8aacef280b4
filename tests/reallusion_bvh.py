"""A Reallusion Character Creator BVH made from a CMU clip, for the dialect and retarget tests.

No freely licensed CC-rig BVH is at hand, so the tests write one: the CMU walk of
`tests/data/mocap/` re-expressed on a CC_Base_* skeleton (RL_BoneRoot at the ground,
CC_Base_Pelvis under CC_Base_Hip, two neck twists), with five three-bone fingers per hand
that curl over the clip and five toes per foot, Z-up offsets in centimetres and 60 fps.
Each CC joint keeps the world rotation of the CMU joint it stands for (rotated into Z-up), so
the limbs point where the source's point; the toes ride on their toe base.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.motion.bvh import Bvh, format_bvh, read_bvh
from exporter.motion.source import UNITS, fk, from_bvh

FRAMES = 120  # every second source frame: 2 s at 60 fps
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # +90 degrees about X
FINGERS = ("Thumb", "Index", "Mid", "Ring", "Pinky")
TOES = ("BigToe1", "IndexToe1", "MidToe1", "RingToe1", "PinkyToe1")
ROT = ("Zrotation", "Yrotation", "Xrotation")
POS = ("Xposition", "Yposition", "Zposition")


def _skeleton() -> list[tuple[str, str | None, str | None]]:
    """(CC joint, CC parent, CMU joint it copies or None), parents first; fingers/toes apart."""
    out: list[tuple[str, str | None, str | None]] = [
        ("RL_BoneRoot", None, None),
        ("CC_Base_Hip", "RL_BoneRoot", "Hips"),
        ("CC_Base_Pelvis", "CC_Base_Hip", "Hips"),
        ("CC_Base_Waist", "CC_Base_Hip", "LowerBack"),
        ("CC_Base_Spine01", "CC_Base_Waist", "Spine"),
        ("CC_Base_Spine02", "CC_Base_Spine01", "Spine1"),
        ("CC_Base_NeckTwist01", "CC_Base_Spine02", "Neck"),
        ("CC_Base_NeckTwist02", "CC_Base_NeckTwist01", "Neck1"),
        ("CC_Base_Head", "CC_Base_NeckTwist02", "Head"),
    ]
    for s, side in (("L", "Left"), ("R", "Right")):
        chain = [
            ("Clavicle", "CC_Base_Spine02", "Shoulder"),
            ("Upperarm", "Clavicle", "Arm"),
            ("Forearm", "Upperarm", "ForeArm"),
            ("Hand", "Forearm", "Hand"),
            ("Thigh", "CC_Base_Pelvis", "UpLeg"),
            ("Calf", "Thigh", "Leg"),
            ("Foot", "Calf", "Foot"),
            ("ToeBase", "Foot", "ToeBase"),
        ]
        for name, parent, cmu in chain:
            full_parent = parent if parent.startswith("CC_Base") else f"CC_Base_{s}_{parent}"
            out.append((f"CC_Base_{s}_{name}", full_parent, f"{side}{cmu}"))
    return out


def reallusion_bvh(cmu_walk: Path) -> Bvh:
    """The CC-rig clip made from the CMU cgspeed walk at `cmu_walk` (see the module doc)."""
    src = from_bvh(read_bvh(cmu_walk))
    world, rest = fk(src)
    world = world[::2][:FRAMES]
    cm = UNITS["cmu"] / UNITS["cm"]
    c = Y_UP_TO_Z_UP
    cmu = {n: i for i, n in enumerate(src.names)}
    body = _skeleton()
    names = [n for n, _, _ in body]
    parents = [names.index(p) if p else -1 for _, p, _ in body]
    rest_pos = [np.zeros(3) if j is None else c @ rest[cmu[j], :3, 3] * cm for _, _, j in body]
    rot = [
        np.broadcast_to(np.eye(3), (FRAMES, 3, 3))
        if j is None
        else c @ world[:, cmu[j], :3, :3] @ c.T
        for _, _, j in body
    ]
    hip_pos = np.einsum("ij,tj->ti", c, world[:, cmu["Hips"], :3, 3]) * cm
    offsets = [rest_pos[k] - rest_pos[p] if p >= 0 else rest_pos[k] for k, p in enumerate(parents)]
    offsets[names.index("CC_Base_Hip")] = np.array([0.0, 0.0, hip_pos[:, 2].mean()])
    end_sites = [np.full(3, np.nan) for _ in names]
    end_sites[names.index("CC_Base_Head")] = c @ src.end_sites[cmu["Head"]] * cm

    def add(name: str, parent: int, offset, rotation, end_site=None) -> int:
        names.append(name)
        parents.append(parent)
        offsets.append(np.asarray(offset, np.float64))
        rot.append(rotation)
        end_sites.append(np.full(3, np.nan) if end_site is None else np.asarray(end_site))
        return len(names) - 1

    curl = np.radians(35.0) * 0.5 * (1 - np.cos(np.linspace(0, 2 * np.pi, FRAMES)))
    for s, side in (("L", "Left"), ("R", "Right")):
        hand = names.index(f"CC_Base_{s}_Hand")
        along = _unit(c @ (rest[cmu[f"{side}HandIndex1"], :3, 3] - rest[cmu[f"{side}Hand"], :3, 3]))
        across = _unit(np.cross(along, [0.0, 0.0, 1.0]))
        bend = Rotation.from_rotvec(np.outer(curl, across)).as_matrix()
        for f, finger in enumerate(FINGERS):
            joint = hand
            for k in (1, 2, 3):
                first = along * (3.0 if finger == "Thumb" else 8.0) + across * (f - 2) * 1.8
                offset = first if k == 1 else along * 3.2 * 0.8 ** (k - 1)
                joint = add(f"CC_Base_{s}_{finger}{k}", joint, offset, rot[joint] @ bend)
            end_sites[joint] = along * 2.0
        toe_base = names.index(f"CC_Base_{s}_ToeBase")
        forward = c @ (rest[cmu[f"{side}ToeBase"], :3, 3] - rest[cmu[f"{side}Foot"], :3, 3])
        forward = _unit(forward * [1.0, 1.0, 0.0])
        inward = -np.sign(rest_pos[toe_base][0]) * np.array([1.0, 0.0, 0.0])
        for t, toe in enumerate(TOES):  # the big toe on the inner side
            offset = forward * 2.5 + inward * (2 - t) * 1.5
            add(f"CC_Base_{s}_{toe}", toe_base, offset, rot[toe_base], forward * 1.5)
    return _as_bvh(names, np.array(parents, np.int32), offsets, end_sites, rot, hip_pos)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _as_bvh(names, parents, offsets, end_sites, world_rot, hip_pos) -> Bvh:
    """Local Euler channels (Z Y X, degrees) from world rotations; the hip carries positions."""
    hip = names.index("CC_Base_Hip")
    columns, channels = [], []
    for k, p in enumerate(parents):
        local = world_rot[k] if p < 0 else np.swapaxes(world_rot[p], -1, -2) @ world_rot[k]
        euler = Rotation.from_matrix(local).as_euler("ZYX", degrees=True)
        if k == hip or p < 0:
            position = hip_pos if k == hip else np.zeros_like(hip_pos)
            columns += [position, euler]
            channels.append(POS + ROT)
        else:
            columns.append(euler)
            channels.append(ROT)
    return Bvh(
        names=tuple(names),
        parents=parents,
        offsets=np.array(offsets, np.float64),
        end_sites=np.array(end_sites, np.float64),
        channels=tuple(channels),
        frame_time=1.0 / 60.0,
        motion=np.concatenate(columns, axis=1),
        source="reallusion_cc_walk.bvh",
    )


def reallusion_text(cmu_walk: Path) -> str:
    return format_bvh(reallusion_bvh(cmu_walk), decimals=5)
