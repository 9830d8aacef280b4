"""The MakeHuman template body: topology, rig, frames, shapes, world convention."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from exporter.body.macros import ShapeParams
from exporter.body.parts import PART_INDEX, PART_NAMES, bone_part
from exporter.body.skinning import forward_kinematics
from exporter.body.template import load_template
from exporter.character import Skeleton, Skin
from exporter.errors import UsageError

EXTREMES = (
    ShapeParams(gender=1.0, height=1.0, weight=1.0, muscle=1.0),
    ShapeParams(gender=0.0, age=0.0, height=0.0, weight=0.0, muscle=0.0),
    ShapeParams(age=1.0, proportions=0.0, weight=0.0),
    ShapeParams(age=0.1875, proportions=1.0),
)


@pytest.fixture(scope="module")
def template():
    return load_template()


@pytest.fixture(scope="module")
def body(template):
    return template.shape()


def winding_numbers(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Generalised winding number of each query point w.r.t. a closed CCW triangle mesh."""
    out = np.empty(len(points))
    for i, q in enumerate(points):
        a, b, c = (tris[:, k] - q for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ij,ij->i", a, b) * lc
            + np.einsum("ij,ij->i", b, c) * la
            + np.einsum("ij,ij->i", c, a) * lb
        )
        out[i] = np.arctan2(num, den).sum() / (2 * np.pi)
    return out


def test_topology(template, body):
    assert body.points.shape == (13380, 3)
    assert template.faces.dtype == np.int32 and template.faces.shape[1] == 3
    assert template.faces.min() == 0 and template.faces.max() == 13379
    # every quad of the body group becomes two triangles; every vertex is used
    assert len(np.unique(template.faces)) == 13380
    assert template.part_labels.shape == (13380,) and template.part_labels.dtype == np.int16


def test_rig_hierarchy(template):
    assert len(template.names) == 53 and len(set(template.names)) == 53
    assert template.names[0] == "Root"
    assert template.parents.dtype == np.int32
    assert template.parents[0] == -1 and np.sum(template.parents < 0) == 1
    assert np.all(template.parents[1:] < np.arange(1, 53))
    for name, parent in (("pelvis", "Root"), ("thigh_l", "pelvis"), ("hand_r", "lowerarm_r")):
        assert template.parents[template.joint_index(name)] == template.joint_index(parent)
    with pytest.raises(KeyError):
        template.joint_index("no_such_bone")


def test_joints_match_rig_defaults(template, body):
    """At the default shape the evaluated strategies land on the rig file's recorded spots."""
    heads, tails = template.default_joint_positions(template.floor_offset())
    assert np.abs(body.heads - heads).max() < 0.01
    assert np.abs(body.tails[1:] - tails[1:]).max() < 0.01  # root's tail: see template.py


def test_joints_inside_body(body):
    """Every joint but the ground-level root and the toe tips lies inside the closed mesh."""
    inside = winding_numbers(body.heads[1:], body.points[body.faces])
    names = np.array(body.names[1:])
    assert np.all(inside > 0.5), names[inside <= 0.5]


def test_mesh_closed_and_outward(body):
    mesh = trimesh.Trimesh(body.points, body.faces, process=False)
    assert mesh.is_winding_consistent
    assert mesh.volume > 0.03  # positive: faces wind CCW seen from outside (about 55 litres)
    # torso normals point away from the spine axis
    torso = body.part_labels == PART_INDEX["torso"]
    spine = body.heads[body.joint_index("spine_02")]
    radial = body.points[torso] - spine
    radial[:, 1] = 0.0
    normals = body.normals()[torso]
    assert np.mean(np.einsum("ij,ij->i", radial, normals) > 0) > 0.9


@pytest.mark.parametrize("params", (ShapeParams(), *EXTREMES))
def test_world_convention(template, params):
    b = template.shape(params)
    assert b.points[:, 1].min() == pytest.approx(0.0, abs=1e-12)  # feet on y = 0
    assert b.points[:, 1].max() > 0.3  # +Y up (the smallest baby is ~44 cm)
    # faces +Z: the nose tip is the most forward head vertex, centred in x
    head = b.part_labels == PART_INDEX["head"]
    face_top = b.points[head]
    nose = face_top[np.argmax(face_top[:, 2])]
    assert abs(nose[0]) < 0.01
    assert nose[2] > b.heads[b.joint_index("head")][2] + 0.05
    # toes ahead of the ankles, character's left on +x
    for side in "lr":
        assert b.tails[b.joint_index(f"ball_{side}")][2] > b.heads[b.joint_index(f"foot_{side}")][2]
    assert b.heads[b.joint_index("hand_l")][0] > 0.05 > -0.05 > b.heads[b.joint_index("hand_r")][0]


def test_default_size(body):
    height = body.points[:, 1].max()
    assert 1.55 < height < 1.8
    assert body.heads[body.joint_index("pelvis")][1] == pytest.approx(0.87, abs=0.05)


def test_shape_moves_joints(template):
    def leg_length(b):
        return sum(
            np.linalg.norm(b.heads[b.joint_index(c)] - b.heads[b.joint_index(p)])
            for p, c in (("thigh_l", "calf_l"), ("calf_l", "foot_l"))
        )

    short, mid, tall = (template.shape(ShapeParams(height=h)) for h in (0.0, 0.5, 1.0))
    assert leg_length(short) < leg_length(mid) - 0.01 < leg_length(tall) - 0.02
    assert short.points[:, 1].max() < mid.points[:, 1].max() < tall.points[:, 1].max()
    child = template.shape(ShapeParams(age=0.1875))
    assert child.heads[child.joint_index("head")][1] < mid.heads[mid.joint_index("head")][1] - 0.3
    volume = {
        w: trimesh.Trimesh(b.points, b.faces, process=False).volume
        for w, b in ((w, template.shape(ShapeParams(weight=w))) for w in (0.0, 0.5, 1.0))
    }
    assert volume[0.0] < 0.95 * volume[0.5] < 0.9 * volume[1.0]


def test_frames(body):
    r = body.rest_world[:, :3, :3]
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    direction = body.tails - body.heads
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    assert np.allclose(r[:, :, 1], direction, atol=1e-12)  # Blender: Y along the bone
    assert np.allclose(body.rest_world[:, :3, 3], body.heads)
    assert np.allclose(body.rest_world[:, 3], [0, 0, 0, 1])
    # left and right frames are mirror images (x flipped; bone X axis flips with it)
    mirror = np.diag([-1.0, 1.0, 1.0])
    for j, name in enumerate(body.names):
        if name.endswith("_l"):
            k = body.joint_index(name[:-1] + "r")
            assert np.allclose(mirror @ body.heads[j], body.heads[k], atol=2e-3)
            assert np.allclose(mirror @ r[j] @ np.diag([-1.0, 1, 1]), r[k], atol=0.05), name


def test_frames_vary_smoothly(template):
    a = template.shape(ShapeParams(weight=0.5))
    b = template.shape(ShapeParams(weight=0.52))
    angle = np.arccos(
        np.clip(
            (np.trace(np.swapaxes(a.rest_world, 1, 2) @ b.rest_world, axis1=1, axis2=2)[:] - 1) / 2,
            -1,
            1,
        )
    )
    assert np.degrees(angle).max() < 2.0


def test_bind_pose_fk(body):
    world = forward_kinematics(body.parents, body.rest_local)
    assert np.allclose(world, body.rest_world, atol=1e-12)
    skel = body.skeleton()
    assert isinstance(skel, Skeleton) and skel.names == body.names
    assert skel.paths[body.joint_index("thigh_l")] == "Root/pelvis/thigh_l"
    assert np.array_equal(skel.bind_world, body.rest_world)


@pytest.mark.parametrize("k", (4, 8))
def test_skin_weights(template, k):
    skin = template.shape(max_influences=k).skin
    assert isinstance(skin, Skin) and skin.max_influences == k
    assert skin.indices.dtype == np.int32 and skin.weights.dtype == np.float32
    assert skin.indices.shape == (13380, k)
    assert np.all(np.diff(skin.weights, axis=1) <= 0)  # sorted descending
    assert np.abs(skin.weights.sum(axis=1, dtype=np.float32) - 1).max() < 1e-6
    assert np.all(skin.weights >= 0) and skin.indices.max() < 53


def test_skin_pruning_drops_smallest(template):
    full = template.skin(8)
    four = template.skin(4)
    assert np.array_equal(full.indices[:, :4], four.indices)
    multi = (full.weights > 0).sum(axis=1) > 4
    assert multi.any()
    expected = full.weights[multi, :4] / full.weights[multi, :4].sum(axis=1, keepdims=True)
    assert np.allclose(four.weights[multi], expected, atol=1e-6)
    with pytest.raises(UsageError):
        template.skin(0)


def test_parts(template, body):
    assert PART_NAMES[:6] == ("torso", "head", "arm_l", "arm_r", "leg_l", "leg_r")
    assert set(np.unique(template.part_labels)) == set(range(len(PART_NAMES)))
    assert bone_part("index_03_l") == "arm_l" and bone_part("ball_r") == "leg_r"
    assert bone_part("neck_01") == "head" and bone_part("clavicle_l") == "torso"
    arm_l = body.points[template.part_labels == PART_INDEX["arm_l"]]
    leg_r = body.points[template.part_labels == PART_INDEX["leg_r"]]
    assert np.all(arm_l[:, 0] > 0.1) and np.all(leg_r[:, 0] < 0.05)
    assert leg_r[:, 1].max() < body.heads[body.joint_index("spine_01")][1]


def test_shape_params_validation(template):
    with pytest.raises(UsageError):
        ShapeParams(height=1.5)
    with pytest.raises(UsageError):
        template.shape({"height": 0.5})  # type: ignore[arg-type]


def test_mesh_view(body):
    mesh = body.mesh()
    assert mesh.points.dtype == np.float32 and mesh.points.shape == (13380, 3)
    assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    assert np.array_equal(mesh.part_labels, body.part_labels)
