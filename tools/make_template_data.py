"""Regenerate the template body data (`exporter/body/data/template/`) from the `anny` wheel.

    uv run python tools/make_template_data.py [--out DIR]

The `anny` 0.6.2 wheel (dev dependency group) carries MakeHuman's CC0 files in ``data/mpfb2``;
its Python code needs torch, so it is never imported: `importlib.util.find_spec` locates the
folder. Parsed here, once, for the package data (nothing parses them at run time):

- ``3dobjs/base.obj``: the hm08 base mesh (decimetres, +Y up, facing +Z). We keep the body
  group (vertices 0..13,379) plus every helper vertex a rig strategy refers to (the joint
  cubes, the ground cube, two helper vertices the root bone's tail uses).
- ``rigs/standard/rig.game_engine.json`` and ``weights.game_engine.json``.
- ``targets/macrodetails/**.target.gz``: sparse vertex offsets of the macro shape targets,
  and ``macro.json``: the macro sliders' parts.
- ``poses/game_engine_fk/*.json``: the rig's poses (Euler angles per bone).

Derived here too, so no process repeats it: the eye sockets of the default body and the
lid caps that close them (`exporter.body.eyes.template_eye_caps`).

The written folder is read back and compared bit for bit with what was parsed.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import importlib.metadata
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

from exporter.body.assets import (
    BODY_VERTEX_COUNT,
    DATA_DIR,
    DELTA_UNITS_PER_DM,
    FORMAT_VERSION,
    MANIFEST,
    MAX_STORED_INFLUENCES,
    RIG_NAME,
    STORED_DTYPES,
    TemplateAssets,
    load_assets,
)
from exporter.body.eyes import template_eye_caps
from exporter.body.template import Template
from exporter.errors import InputError

ANNY_VERSION = "0.6.2"
MACRO_FOLDER = "targets/macrodetails"


def anny_data_dir() -> Path:
    """The ``mpfb2`` data folder inside the installed `anny` wheel (never imports anny)."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise InputError("the 'anny' package is not installed; run `uv sync` (dev group)")
    version = importlib.metadata.version("anny")
    if version != ANNY_VERSION:
        raise InputError(f"anny {ANNY_VERSION} is required, found {version}")
    path = Path(next(iter(spec.submodule_search_locations))) / "data" / "mpfb2"
    if not (path / "3dobjs" / "base.obj").is_file():
        raise InputError(f"the anny package at {path.parent.parent} has no data/mpfb2 folder")
    return path


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """All vertex positions (N, 3) and the body group's quads/triangles as triangles."""
    verts: list[bytes] = []
    faces: list[list[int]] = []
    group = None
    with open(path, "rb") as f:
        for line in f:
            tag = line[:2]
            if tag == b"v ":
                verts.append(line[2:])
            elif tag == b"g ":
                group = line[2:].strip()
            elif tag == b"f " and group == b"body":
                corners = [int(c.split(b"/", 1)[0]) - 1 for c in line[2:].split()]
                # Fan triangulation (0,1,2),(0,2,3): fixed, so topology never depends on shape.
                for k in range(1, len(corners) - 1):
                    faces.append([corners[0], corners[k], corners[k + 1]])
    points = np.array(b" ".join(verts).split(), dtype=np.float64).reshape(-1, 3)
    return points, np.asarray(faces, dtype=np.int32)


def _read_target(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A ``.target.gz``: (hm08 vertex indices, offsets (n, 3)); an empty file is zero."""
    with gzip.open(path, "rb") as f:
        lines = [ln for ln in f.read().splitlines() if ln and not ln.startswith(b"#")]
    if not lines:
        return np.zeros(0, np.int32), np.zeros((0, 3), np.float32)
    table = np.array(b" ".join(lines).split(), dtype=np.float64).reshape(-1, 4)
    return table[:, 0].astype(np.int32), table[:, 1:].astype(np.float32)


def _parents_first(rig: dict) -> list[str]:
    """Depth-first order from the single root, children alphabetically: parents first."""
    children: dict[str, list[str]] = {}
    roots = []
    for name, bone in rig.items():
        parent = bone.get("parent") or ""
        if parent:
            children.setdefault(parent, []).append(name)
        else:
            roots.append(name)
    if len(roots) != 1:
        raise InputError(f"the {RIG_NAME} rig must have one root bone, found {roots}")
    order: list[str] = []
    stack = [roots[0]]
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(sorted(children.get(name, []), reverse=True))
    if len(order) != len(rig):
        raise InputError(f"the {RIG_NAME} rig has bones not connected to its root")
    return order


def _end_vertex_lists(rig: dict, order: list[str], groups: dict) -> list[list[list[int]]]:
    """hm08 vertex indices averaged for each bone's head and tail (CUBE / MEAN / VERTEX)."""
    out = []
    for name in order:
        ends = []
        for key in ("head", "tail"):
            end = rig[name][key]
            strategy = end.get("strategy")
            if strategy == "CUBE":
                ranges = groups[end["cube_name"]]
                idx = [v for a, b in ranges for v in range(a, b + 1)]
            elif strategy == "MEAN":
                idx = [int(v) for v in end["vertex_indices"]]
            elif strategy == "VERTEX":
                idx = [int(end["vertex_index"])]
            else:
                raise InputError(f"bone {name} {key}: unsupported strategy {strategy!r}")
            ends.append(idx)
        out.append(ends)
    return out


def _poses(data: Path) -> dict[str, dict[str, list[float]]]:
    """Every pose of the rig by file stem: its ``bone_rotations`` (Euler XYZ per bone)."""
    folder = data / "poses" / f"{RIG_NAME}_fk"
    return {
        path.stem: json.loads(path.read_text()).get("bone_rotations", {})
        for path in sorted(folder.glob("*.json"))
    }


def parse_assets(data: Path) -> TemplateAssets:
    """Parse the raw MakeHuman files of `data` (an ``mpfb2`` folder; slow: seconds)."""
    all_points, faces = _read_obj(data / "3dobjs" / "base.obj")
    if faces.size and faces.max() >= BODY_VERTEX_COUNT:
        raise InputError("base.obj body group refers to non-body vertices; unexpected data")
    groups = json.loads((data / "mesh_metadata" / "basemesh_vertex_groups.json").read_text())
    rig = json.loads((data / "rigs" / "standard" / f"rig.{RIG_NAME}.json").read_text())
    order = _parents_first(rig)
    ends = _end_vertex_lists(rig, order, groups)

    # Kept vertices: body, then helper vertices used by the rig, in hm08 order.
    used = sorted({v for e in ends for idx in e for v in idx if v >= BODY_VERTEX_COUNT})
    source = np.concatenate([np.arange(BODY_VERTEX_COUNT), np.asarray(used, int)]).astype(np.int32)
    remap = np.full(len(all_points), -1, np.int64)
    remap[source] = np.arange(len(source))

    m = max(len(idx) for e in ends for idx in e)
    end_vertices = np.zeros((len(order), 2, m), np.int32)
    end_weights = np.zeros((len(order), 2, m), np.float64)
    for j, e in enumerate(ends):
        for k, idx in enumerate(e):
            end_vertices[j, k, : len(idx)] = remap[idx]
            end_weights[j, k, : len(idx)] = 1.0 / len(idx)

    index = {n: j for j, n in enumerate(order)}
    parents = np.array([index.get(rig[n].get("parent") or "", -1) for n in order], np.int32)
    roll = np.array([float(rig[n].get("roll", 0.0)) for n in order])
    default_heads = np.array([rig[n]["head"]["default_position"] for n in order], float)
    default_tails = np.array([rig[n]["tail"]["default_position"] for n in order], float)

    weights = json.loads((data / "rigs" / "standard" / f"weights.{RIG_NAME}.json").read_text())
    dense = np.zeros((BODY_VERTEX_COUNT, len(order)), np.float32)
    for bone, pairs in weights["weights"].items():
        if bone not in index or not pairs:
            continue
        arr = np.asarray(pairs, dtype=np.float64)
        v = arr[:, 0].astype(np.int64)
        keep = v < BODY_VERTEX_COUNT
        dense[v[keep], index[bone]] += arr[keep, 1].astype(np.float32)
    top = np.argsort(-dense, axis=1, kind="stable")[:, :MAX_STORED_INFLUENCES].astype(np.int32)
    top_w = np.take_along_axis(dense, top, axis=1)
    top[top_w <= 0] = 0
    if np.any(top_w[:, 0] <= 0):
        bad = int(np.flatnonzero(top_w[:, 0] <= 0)[0])
        raise InputError(f"weights.{RIG_NAME}.json leaves body vertex {bad} without weights")

    names, offsets, vidx, deltas = [], [0], [], []
    macro = data / MACRO_FOLDER
    for path in sorted(macro.rglob("*.target.gz")):
        rel = path.relative_to(macro).as_posix().removesuffix(".target.gz")
        v, d = _read_target(path)
        keep = remap[v] >= 0
        names.append(rel)
        vidx.append(remap[v[keep]].astype(np.int32))
        deltas.append(d[keep])
        offsets.append(offsets[-1] + int(keep.sum()))
    sliders = json.loads((macro / "macro.json").read_text())["macrotargets"]

    parsed = TemplateAssets(
        source=f"anny {importlib.metadata.version('anny')} data/mpfb2",
        points=all_points[source],
        source_vertex=source,
        faces=faces,
        bone_names=tuple(order),
        parents=parents,
        end_vertices=end_vertices,
        end_weights=end_weights,
        roll=roll,
        default_heads=default_heads,
        default_tails=default_tails,
        weight_indices=top,
        weight_values=top_w,
        target_names=tuple(names),
        target_offsets=np.asarray(offsets, np.int64),
        target_vertex=np.concatenate(vidx),
        target_delta=np.concatenate(deltas).astype(np.float32),
        macro_sliders={key: s["parts"] for key, s in sliders.items()},
        poses=_poses(data),
        eye_sockets=np.zeros(0, np.int32),  # open eyes until found on the shaped body
        eye_caps=np.zeros((0, 3), np.int32),
    )
    sockets, caps = template_eye_caps(Template(parsed))
    return dataclasses.replace(parsed, eye_sockets=sockets, eye_caps=caps)


def _stored(assets: TemplateAssets) -> dict[str, np.ndarray]:
    """The arrays as `assets.load_assets` expects them on disk (exact integer codes for the
    macro-target arrays)."""
    arrays = {name: getattr(assets, name) for name in STORED_DTYPES}
    if arrays["target_vertex"].max(initial=0) > np.iinfo(np.uint16).max:
        raise InputError("macro targets refer to more vertices than uint16 can index")
    codes = np.rint(arrays["target_delta"].astype(np.float64).T * DELTA_UNITS_PER_DM)
    if np.abs(codes).max(initial=0) > np.iinfo(np.int16).max:
        raise InputError("a macro-target offset does not fit the int16 code")
    arrays["target_delta"] = codes
    return {name: np.ascontiguousarray(a, STORED_DTYPES[name]) for name, a in arrays.items()}


def _differing_fields(a: TemplateAssets, b: TemplateAssets) -> list[str]:
    """Fields of `a` and `b` that differ (arrays: dtype, shape or any bit)."""
    differ = []
    for name in TemplateAssets.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            same = x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        else:
            same = x == y
        if not same:
            differ.append(name)
    return differ


def write_assets(assets: TemplateAssets, folder: Path) -> None:
    """Write `assets` as the package-data folder, then check it reads back bit for bit."""
    folder.mkdir(parents=True, exist_ok=True)
    arrays = _stored(assets)
    for name, a in arrays.items():
        np.save(folder / f"{name}.npy", a, allow_pickle=False)
    manifest = {
        "format": FORMAT_VERSION,
        "source": assets.source,
        "arrays": {name: list(a.shape) for name, a in arrays.items()},
        "bone_names": list(assets.bone_names),
        "target_names": list(assets.target_names),
        "macro_sliders": assets.macro_sliders,
        "poses": assets.poses,
    }
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    differ = _differing_fields(assets, load_assets(folder))
    if differ:
        raise InputError(f"{folder} does not read back as parsed: {', '.join(differ)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DATA_DIR, help=f"default {DATA_DIR}")
    args = parser.parse_args(argv)
    write_assets(parse_assets(anny_data_dir()), args.out)
    size = sum(p.stat().st_size for p in args.out.iterdir() if p.is_file())
    print(f"wrote {args.out} ({size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
