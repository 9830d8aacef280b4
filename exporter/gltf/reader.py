"""Read a skinned .glb (ours, or any with one skinned single-primitive mesh) into a `Character`.

Used by `wakeup convert in.glb out.usdz` and by round-trip tests. Animations are resampled
onto a uniform grid at the clip's frame rate (taken from our `extras`, else from the key
spacing), rotations with normalised linear interpolation; joints without a channel keep
their rest value.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from exporter.body.skinning import forward_kinematics
from exporter.character import (
    Character,
    Clip,
    Material,
    Mesh,
    PhotoCamera,
    Provenance,
    Skeleton,
    Skin,
)
from exporter.errors import InputError
from exporter.geometry import vertex_normals
from exporter.gltf.container import read_accessor, unpack_glb
from exporter.gltf.writer import CLIP_KEY, PHOTO_CAMERA_KEY


def read_glb(path: str | Path) -> Character:
    """The character stored in the .glb at `path`; raises InputError when it has none."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc
    try:
        doc, binary = unpack_glb(data)
        return _character(doc, binary, path.stem)
    except InputError:
        raise
    except (ValueError, KeyError, IndexError, TypeError) as exc:
        raise InputError(f"{path} is not a glTF character wakeup can read: {exc}") from exc


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    if "rotation" in node:
        m[:3, :3] = Rotation.from_quat(node["rotation"]).as_matrix()
    if "scale" in node:
        m[:3, :3] = m[:3, :3] * np.asarray(node["scale"], dtype=np.float64)
    if "translation" in node:
        m[:3, 3] = node["translation"]
    return m


def _character(doc: dict, binary: bytes, default_name: str) -> Character:
    nodes = doc.get("nodes", [])
    skinned = [i for i, n in enumerate(nodes) if "mesh" in n and "skin" in n]
    if len(skinned) != 1:
        raise InputError(f"expected exactly one skinned mesh node in the glb, found {len(skinned)}")
    mesh_node = nodes[skinned[0]]
    name = mesh_node.get("name") or default_name
    skin_doc = doc["skins"][mesh_node["skin"]]
    joints = list(skin_doc["joints"])
    parent_of = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    position = {node: j for j, node in enumerate(joints)}
    parents = np.array([position.get(parent_of.get(n, -1), -1) for n in joints], dtype=np.int32)
    if any(parents[j] >= j for j in range(len(joints))):
        order = _parents_first(parents)
        joints = [joints[k] for k in order]
        position = {node: j for j, node in enumerate(joints)}
        parents = np.array([position.get(parent_of.get(n, -1), -1) for n in joints], np.int32)
        remap = np.argsort(order)
    else:
        remap = np.arange(len(joints))
    names = tuple(nodes[n].get("name") or f"joint_{j}" for j, n in enumerate(joints))
    rest_local = np.stack([_node_matrix(nodes[n]) for n in joints])
    # Nodes above the root joint (an "Armature" node, say) move the whole skeleton: fold
    # their transform into the root, so the skeleton is complete in world space.
    above = _ancestors_world(nodes, parent_of, joints[0])
    rest_local[0] = above @ rest_local[0]
    if "inverseBindMatrices" in skin_doc:
        ibm = read_accessor(doc, binary, skin_doc["inverseBindMatrices"]).astype(np.float64)
        bind_world = np.linalg.inv(ibm)[np.argsort(remap)]
    else:
        bind_world = forward_kinematics(parents, rest_local)
    skeleton = Skeleton(names, parents, bind_world, rest_local)

    prims = doc["meshes"][mesh_node["mesh"]]["primitives"]
    if len(prims) != 1 or prims[0].get("mode", 4) != 4:
        raise InputError("only skinned meshes with a single triangle primitive are supported")
    prim = prims[0]
    attrs = prim["attributes"]
    points = read_accessor(doc, binary, attrs["POSITION"]).astype(np.float32)
    if "indices" in prim:
        faces = read_accessor(doc, binary, prim["indices"]).astype(np.int32).reshape(-1, 3)
    else:
        faces = np.arange(len(points), dtype=np.int32).reshape(-1, 3)
    normals = (
        read_accessor(doc, binary, attrs["NORMAL"]).astype(np.float32)
        if "NORMAL" in attrs
        else vertex_normals(points, faces)
    )
    uvs = None
    if "TEXCOORD_0" in attrs:
        st = read_accessor(doc, binary, attrs["TEXCOORD_0"]).astype(np.float64)
        uvs = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1).astype(np.float32)
    sets = sorted(int(k.split("_")[1]) for k in attrs if k.startswith("JOINTS_"))
    if not sets:
        raise InputError("the skinned mesh has no JOINTS_0/WEIGHTS_0 attributes")
    idx = np.hstack([read_accessor(doc, binary, attrs[f"JOINTS_{s}"]) for s in sets])
    w = np.hstack([read_accessor(doc, binary, attrs[f"WEIGHTS_{s}"]) for s in sets])
    idx = remap[idx.astype(np.int64)]
    order = np.argsort(-w, axis=1, kind="stable")
    w = np.take_along_axis(w.astype(np.float64), order, 1)
    idx = np.take_along_axis(idx, order, 1)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-30)
    skin = Skin(indices=idx.astype(np.int32), weights=w.astype(np.float32))

    clips = tuple(
        _clip(doc, binary, anim, i, joints, rest_local, above)
        for i, anim in enumerate(doc.get("animations", []))
    )
    extras = doc.get("asset", {}).get("extras", {})
    provenance = Provenance(
        tool_version=str(extras.get("toolVersion", doc["asset"].get("generator", "unknown"))),
        input_sha256=extras.get("inputSha256"),
    )
    return Character(
        name=name,
        mesh=Mesh(points=points, faces=faces, normals=normals, uvs=uvs),
        skin=skin,
        skeleton=skeleton,
        material=_material(doc, binary, prim.get("material")),
        clips=clips,
        camera=_camera(doc, nodes),
        provenance=provenance,
    )


def _ancestors_world(nodes: list[dict], parent_of: dict[int, int], node: int) -> np.ndarray:
    """World transform of the nodes above `node` (identity when it is a scene root)."""
    m = np.eye(4)
    p = parent_of.get(node)
    while p is not None:
        m = _node_matrix(nodes[p]) @ m
        p = parent_of.get(p)
    return m


def _parents_first(parents: np.ndarray) -> list[int]:
    order: list[int] = []
    placed: set[int] = set()
    while len(order) < len(parents):
        progress = False
        for j, p in enumerate(parents):
            if j not in placed and (p < 0 or p in placed):
                order.append(j)
                placed.add(j)
                progress = True
        if not progress:
            raise InputError("the skin's joints do not form a hierarchy")
    return order


def _image(doc: dict, binary: bytes, texture_ref: dict | None) -> np.ndarray | None:
    if not texture_ref:
        return None
    image = doc["images"][doc["textures"][texture_ref["index"]]["source"]]
    if "bufferView" not in image:
        raise InputError("textures must be embedded in the glb (external image URIs found)")
    view = doc["bufferViews"][image["bufferView"]]
    start = view.get("byteOffset", 0)
    raw = np.frombuffer(binary, np.uint8, count=view["byteLength"], offset=start)
    img = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot decode embedded image {image.get('name', '')!r}")
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2)
    code = cv2.COLOR_BGRA2RGBA if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return cv2.cvtColor(img, code)


def _material(doc: dict, binary: bytes, index: int | None) -> Material:
    if index is None:
        return Material()
    m = doc["materials"][index]
    pbr = m.get("pbrMetallicRoughness", {})
    factor = pbr.get("baseColorFactor", [0.8, 0.8, 0.8, 1.0])
    return Material(
        name=m.get("name", "Skin"),
        base_color=(float(factor[0]), float(factor[1]), float(factor[2])),
        base_color_texture=_image(doc, binary, pbr.get("baseColorTexture")),
        normal_texture=_image(doc, binary, m.get("normalTexture")),
        roughness=float(pbr.get("roughnessFactor", 1.0)),
        metallic=float(pbr.get("metallicFactor", 1.0)),
    )


def _clip(
    doc: dict,
    binary: bytes,
    anim: dict,
    number: int,
    joints: list[int],
    rest_local: np.ndarray,
    above: np.ndarray,
) -> Clip:
    info = anim.get("extras", {}).get(CLIP_KEY, {})
    channels = []
    t_max, spacing = 0.0, []
    for ch in anim["channels"]:
        node = ch["target"].get("node")
        if node not in joints or ch["target"]["path"] not in ("translation", "rotation", "scale"):
            continue
        sampler = anim["samplers"][ch["sampler"]]
        times = read_accessor(doc, binary, sampler["input"]).astype(np.float64)
        values = read_accessor(doc, binary, sampler["output"]).astype(np.float64)
        interp = sampler.get("interpolation", "LINEAR")
        if interp == "CUBICSPLINE":
            values = values[1::3]  # keep the keyed values, drop the tangents
        channels.append((joints.index(node), ch["target"]["path"], times, values, interp))
        t_max = max(t_max, float(times[-1]))
        if len(times) > 1:
            spacing.append(float(np.median(np.diff(times))))
    fps = float(info.get("fps", 1.0 / min(spacing) if spacing else 30.0))
    if "fps" not in info and abs(fps - round(fps)) < 1e-3:
        fps = float(round(fps))  # float32 key times of an integer rate
    frames = math.floor(t_max * fps + 1e-3) + 1
    grid = np.arange(frames) / fps
    rest_q = Rotation.from_matrix(
        rest_local[:, :3, :3] / np.linalg.norm(rest_local[:, :3, :3], axis=1, keepdims=True)
    ).as_quat()
    rot = np.repeat(rest_q[None], frames, axis=0)
    trans = np.repeat(rest_local[None, :, :3, 3], frames, axis=0)
    scale = np.repeat(np.linalg.norm(rest_local[None, :, :3, :3], axis=2), frames, axis=0)
    has_scale = False
    for j, prop, times, values, interp in channels:
        sampled = _sample(times, values, grid, step=interp == "STEP")
        if prop == "rotation":
            rot[:, j] = sampled / np.linalg.norm(sampled, axis=1, keepdims=True)
        elif prop == "translation":
            trans[:, j] = sampled
        else:
            scale[:, j] = sampled
            has_scale = True
    root_animated = any(j == 0 for j, *_ in channels)
    if root_animated and not np.allclose(above, np.eye(4)):
        local = np.repeat(np.eye(4)[None], frames, axis=0)
        local[:, :3, :3] = Rotation.from_quat(rot[:, 0]).as_matrix() * scale[:, 0, None, :]
        local[:, :3, 3] = trans[:, 0]
        world = above @ local
        scale[:, 0] = np.linalg.norm(world[:, :3, :3], axis=1)
        rot[:, 0] = Rotation.from_matrix(world[:, :3, :3] / scale[:, 0, None, :]).as_quat()
        trans[:, 0] = world[:, :3, 3]
        has_scale = has_scale or not np.allclose(scale[:, 0], 1.0, atol=1e-6)
    return Clip(
        name=anim.get("name") or f"clip_{number}",
        fps=fps,
        rotations=rot[..., [3, 0, 1, 2]].astype(np.float32),
        translations=trans.astype(np.float32),
        scales=scale.astype(np.float32) if has_scale else None,
        loop=bool(info.get("loop", False)),
    )


def _sample(times: np.ndarray, values: np.ndarray, grid: np.ndarray, step: bool) -> np.ndarray:
    """Values at `grid` (linear, or held for STEP); clamped outside the keyed range."""
    if len(times) == 1:
        return np.repeat(values[:1], len(grid), axis=0)
    k = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    a = np.clip((grid - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0)[:, None]
    if step:
        return np.where(a >= 1.0, values[k + 1], values[k])
    v0, v1 = values[k], values[k + 1]
    if values.shape[1] == 4:  # quaternions: interpolate along the short way
        v1 = np.where(np.sum(v0 * v1, axis=1, keepdims=True) < 0, -v1, v1)
    return v0 * (1 - a) + v1 * a


def _camera(doc: dict, nodes: list[dict]) -> PhotoCamera | None:
    for node in nodes:
        info = node.get("extras", {}).get(PHOTO_CAMERA_KEY)
        if "camera" in node and info:
            return PhotoCamera(
                width=int(info["width"]),
                height=int(info["height"]),
                focal_px=float(info["focalPx"]),
                principal=(float(info["principal"][0]), float(info["principal"][1])),
                world_from_camera=_node_matrix(node),
            )
    return None
