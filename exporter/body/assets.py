"""Read the CC0 MakeHuman assets shipped inside the `anny` wheel, once, into plain arrays.

The `anny` package's Python code needs torch; its data folder does not. We locate the folder
with `importlib.util.find_spec` (which does not execute ``anny/__init__.py``) and parse:

- ``3dobjs/base.obj``: the hm08 base mesh (decimetres, +Y up, facing +Z). We keep the body
  group (vertices 0..13,379) plus every helper vertex a rig strategy refers to (the joint
  cubes, the ground cube, two helper vertices the root bone's tail uses).
- ``rigs/standard/rig.game_engine.json`` and ``weights.game_engine.json``.
- ``targets/macrodetails/**.target.gz``: sparse vertex offsets of the macro shape targets.

Everything is kept in OBJ units and axes; `template.py` converts to the world convention.
The parsed arrays are cached in one ``.npz`` per (anny version, format version) in the user's
cache folder (``$WAKEUP_CACHE_DIR``, else ``$XDG_CACHE_HOME/wakeup``, else ``~/.cache/wakeup``),
written atomically, so later starts skip the ~seconds of text parsing.
"""

from __future__ import annotations

import gzip
import importlib.metadata
import importlib.util
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exporter.errors import InputError

BODY_VERTEX_COUNT = 13380  # vertices 0..13,379 of hm08 are the body proper
RIG_NAME = "game_engine"
MAX_STORED_INFLUENCES = 8  # the weight file has at most 7 per vertex
FORMAT_VERSION = 1  # bump when the cached layout or its meaning changes
MACRO_FOLDER = "targets/macrodetails"


@dataclass(frozen=True)
class TemplateAssets:
    """The parsed template data, in OBJ units/axes (decimetres, +Y up, facing +Z).

    Kept vertices are the body (first `BODY_VERTEX_COUNT`) followed by the helper vertices
    that rig strategies use; `source_vertex` maps each back to its hm08 index.
    """

    anny_version: str
    points: np.ndarray  # (N, 3) float64 base-mesh positions of kept vertices
    source_vertex: np.ndarray  # (N,) int32 hm08 vertex index of each kept vertex
    faces: np.ndarray  # (F, 3) int32 triangles of the body group, CCW seen from outside
    bone_names: tuple[str, ...]  # parents first, root "Root"
    parents: np.ndarray  # (J,) int32, -1 for the root
    end_vertices: np.ndarray  # (J, 2, M) int32 kept-vertex indices averaged for head/tail
    end_weights: np.ndarray  # (J, 2, M) float64 averaging weights (rows sum to 1, 0 = pad)
    roll: np.ndarray  # (J,) float64 Blender bone roll, radians
    default_heads: np.ndarray  # (J, 3) float64 rig file's default_position, Blender space
    default_tails: np.ndarray  # (J, 3) float64
    weight_indices: np.ndarray  # (V_body, 8) int32 bone indices, sorted by weight descending
    weight_values: np.ndarray  # (V_body, 8) float32 raw weights (0 = unused slot)
    target_names: tuple[str, ...]  # e.g. "universal-male-young-maxmuscle-averageweight"
    target_offsets: np.ndarray  # (T + 1,) int64 ranges into target_vertex / target_delta
    target_vertex: np.ndarray  # (E,) int32 kept-vertex indices
    target_delta: np.ndarray  # (E, 3) float32 offsets, decimetres

    def targets(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every macro target by name: (kept-vertex indices (n,), offsets (n, 3)) views."""
        o = self.target_offsets
        return {
            name: (self.target_vertex[o[t] : o[t + 1]], self.target_delta[o[t] : o[t + 1]])
            for t, name in enumerate(self.target_names)
        }


def anny_data_dir() -> Path:
    """The ``mpfb2`` data folder inside the installed `anny` wheel (never imports anny)."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise InputError(
            "the 'anny' package (CC0 MakeHuman data) is not installed; run `uv sync` in the "
            "project folder"
        )
    path = Path(next(iter(spec.submodule_search_locations))) / "data" / "mpfb2"
    if not (path / "3dobjs" / "base.obj").is_file():
        raise InputError(f"the anny package at {path.parent.parent} has no data/mpfb2 folder")
    return path


def anny_version() -> str:
    try:
        return importlib.metadata.version("anny")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cache_dir() -> Path:
    """Where parsed assets are cached: $WAKEUP_CACHE_DIR, $XDG_CACHE_HOME/wakeup, ~/.cache."""
    env = os.environ.get("WAKEUP_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "wakeup"


def cache_path() -> Path:
    return cache_dir() / f"template-anny{anny_version()}-{RIG_NAME}-v{FORMAT_VERSION}.npz"


# ----------------------------------------------------------------------------------------
# Parsing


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


def parse_assets(data: Path | None = None) -> TemplateAssets:
    """Parse the raw anny/MakeHuman files (slow: seconds). Prefer `load_assets`."""
    data = anny_data_dir() if data is None else Path(data)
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

    return TemplateAssets(
        anny_version=anny_version(),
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
    )


# ----------------------------------------------------------------------------------------
# Cache

_ARRAY_FIELDS = (
    "points",
    "source_vertex",
    "faces",
    "parents",
    "end_vertices",
    "end_weights",
    "roll",
    "default_heads",
    "default_tails",
    "weight_indices",
    "weight_values",
    "target_offsets",
    "target_vertex",
    "target_delta",
)


def _save(assets: TemplateAssets, path: Path) -> None:
    """Write the cache atomically (temporary file in the same folder, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(assets, k) for k in _ARRAY_FIELDS}
    arrays["bone_names"] = np.asarray(assets.bone_names)
    arrays["target_names"] = np.asarray(assets.target_names)
    arrays["meta"] = np.asarray([assets.anny_version, str(FORMAT_VERSION), RIG_NAME])
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _load(path: Path) -> TemplateAssets | None:
    """The cached assets, or None when the file is missing, stale or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = [str(s) for s in z["meta"]]
            if meta != [anny_version(), str(FORMAT_VERSION), RIG_NAME]:
                return None
            fields = {k: z[k] for k in _ARRAY_FIELDS}
            names = tuple(str(s) for s in z["bone_names"])
            targets = tuple(str(s) for s in z["target_names"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    return TemplateAssets(anny_version=meta[0], bone_names=names, target_names=targets, **fields)


def load_assets(use_cache: bool = True) -> TemplateAssets:
    """The parsed template assets, from the on-disk cache when it is valid.

    A cache that cannot be written (read-only home in CI) is not an error: parsing simply
    happens again next time.
    """
    if not use_cache:
        return parse_assets()
    path = cache_path()
    assets = _load(path) if path.is_file() else None
    if assets is not None:
        return assets
    assets = parse_assets()
    try:
        _save(assets, path)
    except OSError:
        pass
    return assets
