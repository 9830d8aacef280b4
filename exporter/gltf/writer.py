"""Write a `Character` as a binary glTF 2.0 (.glb) with skin, animations and PBR material.

Layout (chosen for what engines and the Khronos validator expect):
- node 0 is the skinned mesh, a scene root with no transform (glTF ignores the transform
  of a skinned mesh node, and the validator warns when there is one);
- nodes 1..J are the joints, in skeleton order, with the rest pose as TRS; the skin's
  `skeleton` is the single root joint; inverse bind matrices are inv(`bind_world`);
- one animation per clip, one LINEAR sampler per joint and TRS property; rotation keys are
  made hemisphere-continuous so slerp takes the short way;
- the photo camera, when the character has one, is a perspective camera node; its exact
  intrinsics (principal point, pixel size) go in the node's `extras`, which the viewer uses;
- the base colour texture and the normal map are embedded PNGs.

glTF is metres and +Y up like `Character`, so no unit or axis conversion happens here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from exporter import __version__
from exporter.character import Character, Clip, Material, PhotoCamera, Skin
from exporter.errors import InputError, OutputError
from exporter.fileio import atomic_path
from exporter.geometry import vertex_tangents
from exporter.gltf.container import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, BinaryBuilder, pack_glb
from exporter.png import encode_png

PHOTO_CAMERA_KEY = "wakeup:photoCamera"
CLIP_KEY = "wakeup:clip"
LINEAR, LINEAR_MIPMAP_LINEAR, CLAMP_TO_EDGE = 9729, 9987, 33071


def write_glb(
    character: Character, path: str | Path, *, overwrite: bool = True, max_influences: int = 4
) -> Path:
    """Write `character` to `path` (.glb) atomically; returns the path.

    `max_influences` (a multiple of 4) bounds the joints per vertex: 4 writes JOINTS_0 /
    WEIGHTS_0 only (what three.js and Scene Viewer read), 8 adds a second set.

    Examples
    --------
    >>> from exporter.pipeline import template_character
    >>> write_glb(template_character(("run",)), "out/run.glb")  # doctest: +SKIP
    PosixPath('out/run.glb')
    """
    path = Path(path)
    data = glb_bytes(character, max_influences=max_influences)
    try:
        with atomic_path(path, overwrite=overwrite) as tmp:
            tmp.write_bytes(data)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


def glb_bytes(character: Character, *, max_influences: int = 4) -> bytes:
    """The .glb bytes of `character` (deterministic for the same input)."""
    if max_influences <= 0 or max_influences % 4:
        raise ValueError(f"max_influences must be a positive multiple of 4, got {max_influences}")
    _check(character)
    b = BinaryBuilder()
    skel = character.skeleton
    n_joints = len(skel.names)
    nodes: list[dict] = [{"name": character.name, "mesh": 0, "skin": 0}]
    for j, name in enumerate(skel.names):
        node = {"name": name, **_trs(skel.rest_local[j])}
        children = [int(c) + 1 for c in np.flatnonzero(skel.parents == j)]
        if children:
            node["children"] = children
        nodes.append(node)
    roots = [0] + [j + 1 for j in np.flatnonzero(skel.parents < 0)]

    doc: dict = {
        "asset": {"version": "2.0", "generator": f"wakeup {__version__}"},
        "scene": 0,
        "scenes": [{"name": character.name, "nodes": [int(r) for r in roots]}],
        "nodes": nodes,
    }
    if character.provenance is not None:
        doc["asset"]["extras"] = _provenance(character)

    has_uvs = character.mesh.uvs is not None
    material, textures = _material(b, character.material, has_uvs)
    doc["meshes"] = [
        {
            "name": character.name,
            "primitives": [
                {
                    "attributes": _attributes(b, character, max_influences),
                    "indices": _indices(b, character.mesh.faces, len(character.mesh.points)),
                    "material": 0,
                    "mode": 4,
                }
            ],
        }
    ]
    doc["materials"] = [material]
    if textures:
        doc.update(textures)

    ibm = np.linalg.inv(skel.bind_world).astype(np.float32)
    ibm[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
    doc["skins"] = [
        {
            "name": f"{character.name}_skeleton",
            "inverseBindMatrices": b.accessor(ibm, "MAT4"),
            "joints": list(range(1, n_joints + 1)),
            "skeleton": int(roots[1]),
        }
    ]
    if character.clips:
        doc["animations"] = [_animation(b, clip, n_joints) for clip in character.clips]
    if character.camera is not None:
        cam_node, camera = _camera(character.camera)
        doc["cameras"] = [camera]
        doc["nodes"].append(cam_node)
        doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)

    binary = b.data()
    doc["buffers"] = [{"byteLength": len(binary)}]
    doc["bufferViews"] = b.buffer_views
    doc["accessors"] = b.accessors
    return pack_glb(doc, binary)


def _check(character: Character) -> None:
    """Reject characters whose arrays disagree with each other (clear message, no file)."""
    mesh, skin, skel = character.mesh, character.skin, character.skeleton
    n_v, n_j = len(mesh.points), len(skel.names)
    problems = []
    if mesh.normals.shape != mesh.points.shape:
        problems.append(f"normals {mesh.normals.shape} vs points {mesh.points.shape}")
    if mesh.uvs is not None and mesh.uvs.shape != (n_v, 2):
        problems.append(f"uvs {mesh.uvs.shape} for {n_v} points")
    if skin.indices.shape != skin.weights.shape or len(skin.indices) != n_v:
        problems.append(f"skin {skin.indices.shape}/{skin.weights.shape} for {n_v} points")
    elif skin.indices.size and (skin.indices.min() < 0 or skin.indices.max() >= n_j):
        problems.append(f"skin joint indices outside [0, {n_j})")
    if mesh.faces.size and (mesh.faces.min() < 0 or mesh.faces.max() >= n_v):
        problems.append("face indices outside the point range")
    for label, mats in (("bind_world", skel.bind_world), ("rest_local", skel.rest_local)):
        dets = np.linalg.det(np.asarray(mats, dtype=np.float64)[:, :3, :3])
        if np.any(dets <= 0):
            bad = skel.names[int(np.flatnonzero(dets <= 0)[0])]
            problems.append(f"joint {bad!r} has a mirrored or singular {label} matrix")
    if int((skel.parents < 0).sum()) != 1:
        problems.append("the skeleton must have exactly one root joint")
    for clip in character.clips:
        if clip.rotations.shape[1:] != (n_j, 4) or clip.translations.shape[1:] != (n_j, 3):
            problems.append(f"clip {clip.name!r} does not have {n_j} joints")
        if clip.frame_count < 1 or clip.fps <= 0:
            problems.append(f"clip {clip.name!r} has no frames or a non-positive fps")
    if problems:
        raise InputError("cannot write glTF: inconsistent character: " + "; ".join(problems))


def _trs(m: np.ndarray) -> dict:
    """glTF node TRS of a 4x4 rigid(+scale) matrix; identity parts are left out."""
    m = np.asarray(m, dtype=np.float64)
    scale = np.linalg.norm(m[:3, :3], axis=0)
    quat = Rotation.from_matrix(m[:3, :3] / scale).as_quat()  # x, y, z, w
    if quat[3] < 0:
        quat = -quat
    out: dict = {}
    if np.any(np.abs(quat - (0, 0, 0, 1)) > 1e-12):
        out["rotation"] = [float(np.float32(x)) for x in quat]
    if np.any(np.abs(scale - 1.0) > 1e-9):
        out["scale"] = [float(np.float32(x)) for x in scale]
    if np.any(m[:3, 3] != 0):
        out["translation"] = [float(np.float32(x)) for x in m[:3, 3]]
    return out


def _provenance(character: Character) -> dict:
    p = character.provenance
    extras = {"name": character.name, "toolVersion": p.tool_version}
    if p.input_sha256:
        extras["inputSha256"] = p.input_sha256
    return extras


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def normalized_influences(skin: Skin, max_influences: int) -> tuple[np.ndarray, np.ndarray]:
    """(joints, weights) (V, max_influences): unique joints, descending, float32 sum 1.

    Duplicate joints in a row are merged, the largest `max_influences` kept and
    renormalised; the largest weight absorbs the float32 rounding so each row sums to 1
    within half an ulp (the spec allows 2e-7 per non-zero weight). Empty slots get joint 0
    and weight 0, as the validator asks.
    """
    idx = skin.indices.astype(np.int64).copy()
    w = np.maximum(skin.weights.astype(np.float64), 0.0)
    k = idx.shape[1]
    for a in range(k):
        for c in range(a + 1, k):
            dup = (idx[:, a] == idx[:, c]) & (w[:, c] > 0)
            w[dup, a] += w[dup, c]
            w[dup, c] = 0.0
    order = np.argsort(-w, axis=1, kind="stable")
    idx = np.take_along_axis(idx, order, 1)[:, :max_influences]
    w = np.take_along_axis(w, order, 1)[:, :max_influences]
    if w.shape[1] < max_influences:
        pad = max_influences - w.shape[1]
        w = np.pad(w, ((0, 0), (0, pad)))
        idx = np.pad(idx, ((0, 0), (0, pad)))
    total = w.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        bad = int(np.flatnonzero(total[:, 0] <= 0)[0])
        raise InputError(f"cannot write glTF: vertex {bad} has no positive skin weight")
    w32 = (w / total).astype(np.float32)
    w32[:, 0] = (1.0 - w32[:, 1:].astype(np.float64).sum(axis=1)).astype(np.float32)
    idx[w32 == 0] = 0
    return idx, w32


def _attributes(b: BinaryBuilder, character: Character, max_influences: int) -> dict:
    mesh = character.mesh
    attrs = {
        "POSITION": b.accessor(mesh.points.astype(np.float32), "VEC3", ARRAY_BUFFER, bounds=True),
        "NORMAL": b.accessor(_unit(mesh.normals).astype(np.float32), "VEC3", ARRAY_BUFFER),
    }
    if mesh.uvs is not None:
        st = mesh.uvs.astype(np.float64)
        st = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1)  # glTF t runs down the image
        attrs["TEXCOORD_0"] = b.accessor(st.astype(np.float32), "VEC2", ARRAY_BUFFER)
        if character.material.normal_texture is not None:
            tangents = vertex_tangents(mesh.points, mesh.faces, mesh.normals, mesh.uvs)
            attrs["TANGENT"] = b.accessor(tangents, "VEC4", ARRAY_BUFFER)
    joints, weights = normalized_influences(character.skin, max_influences)
    jtype = np.uint8 if len(character.skeleton.names) <= 256 else np.uint16
    for s in range(max_influences // 4):
        cols = slice(4 * s, 4 * s + 4)
        attrs[f"JOINTS_{s}"] = b.accessor(joints[:, cols].astype(jtype), "VEC4", ARRAY_BUFFER)
        attrs[f"WEIGHTS_{s}"] = b.accessor(weights[:, cols], "VEC4", ARRAY_BUFFER)
    return attrs


def _indices(b: BinaryBuilder, faces: np.ndarray, n_points: int) -> int:
    # 0xFFFF is the primitive-restart value, which the validator rejects as an index
    dtype = np.uint16 if n_points < 0xFFFF else np.uint32
    return b.accessor(faces.astype(dtype).reshape(-1), "SCALAR", ELEMENT_ARRAY_BUFFER)


def _png(image: np.ndarray) -> bytes:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise InputError(f"cannot write glTF: texture dtype {img.dtype}, expected uint8")
    if img.ndim == 3 and img.shape[2] == 4 and np.all(img[..., 3] == 255):
        img = img[..., :3]
    try:
        return encode_png(img)
    except ValueError as exc:
        raise OutputError(f"cannot encode a texture as PNG: {exc}") from exc


def _material(b: BinaryBuilder, mat: Material, has_uvs: bool) -> tuple[dict, dict]:
    """The glTF material and its texture tables; textures need UVs, so none without."""
    if not has_uvs:
        mat = Material(mat.name, mat.base_color, None, None, mat.roughness, mat.metallic)
    pbr: dict = {"metallicFactor": float(mat.metallic), "roughnessFactor": float(mat.roughness)}
    out: dict = {"name": mat.name, "pbrMetallicRoughness": pbr, "doubleSided": False}
    images, textures = [], []

    def add(image: np.ndarray, name: str) -> int:
        view = b.view(_png(image))
        images.append({"name": name, "bufferView": view, "mimeType": "image/png"})
        textures.append({"sampler": 0, "source": len(images) - 1})
        return len(textures) - 1

    if mat.base_color_texture is not None:
        pbr["baseColorTexture"] = {"index": add(mat.base_color_texture, f"{mat.name}_baseColor")}
        tex = np.asarray(mat.base_color_texture)
        if tex.ndim == 3 and tex.shape[2] == 4 and np.any(tex[..., 3] < 255):
            out["alphaMode"] = "MASK"
            out["alphaCutoff"] = 0.5
    else:
        pbr["baseColorFactor"] = [float(c) for c in mat.base_color] + [1.0]
    if mat.normal_texture is not None:
        out["normalTexture"] = {"index": add(mat.normal_texture, f"{mat.name}_normal")}
    if not textures:
        return out, {}
    sampler = {
        "magFilter": LINEAR,
        "minFilter": LINEAR_MIPMAP_LINEAR,
        "wrapS": CLAMP_TO_EDGE,
        "wrapT": CLAMP_TO_EDGE,
    }
    return out, {"images": images, "samplers": [sampler], "textures": textures}


def continuous_quaternions(quats_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, J, 4) flipped so consecutive keys lie in the same hemisphere."""
    q = _unit(quats_xyzw)
    if len(q) > 1:
        dots = np.einsum("tjc,tjc->tj", q[1:], q[:-1])
        flips = np.cumsum(dots < 0, axis=0) % 2
        q[1:] *= np.where(flips[..., None] == 1, -1.0, 1.0)
    return q


def _animation(b: BinaryBuilder, clip: Clip, n_joints: int) -> dict:
    times = (np.arange(clip.frame_count, dtype=np.float64) / clip.fps).astype(np.float32)
    if np.any(np.diff(times) <= 0):
        raise InputError(f"clip {clip.name!r}: frame times collapse in float32 (fps too high)")
    t_acc = b.accessor(times, "SCALAR", bounds=True)
    rot = continuous_quaternions(clip.rotations.astype(np.float64)[..., [1, 2, 3, 0]])
    tracks: list[tuple[int, str, np.ndarray, str]] = []
    for j in range(n_joints):
        tracks.append((j, "translation", clip.translations[:, j], "VEC3"))
        tracks.append((j, "rotation", rot[:, j], "VEC4"))
        if clip.scales is not None:
            tracks.append((j, "scale", clip.scales[:, j], "VEC3"))
    samplers, channels = [], []
    for j, prop, values, kind in tracks:
        out = b.accessor(np.asarray(values, dtype=np.float32), kind)
        samplers.append({"input": t_acc, "interpolation": "LINEAR", "output": out})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": j + 1, "path": prop}})
    extras = {CLIP_KEY: {"fps": float(clip.fps), "loop": bool(clip.loop)}}
    return {"name": clip.name, "channels": channels, "samplers": samplers, "extras": extras}


def _camera(camera: PhotoCamera) -> tuple[dict, dict]:
    yfov = 2.0 * math.atan(0.5 * camera.height / camera.focal_px)
    perspective = {
        "aspectRatio": camera.width / camera.height,
        "yfov": yfov,
        "znear": 0.01,
        "zfar": 1000.0,
    }
    node = {
        "name": "PhotoCamera",
        "camera": 0,
        **_trs(camera.world_from_camera),
        "extras": {
            PHOTO_CAMERA_KEY: {
                "width": int(camera.width),
                "height": int(camera.height),
                "focalPx": float(camera.focal_px),
                "principal": [float(camera.principal[0]), float(camera.principal[1])],
            }
        },
    }
    return node, {"name": "PhotoCamera", "type": "perspective", "perspective": perspective}
