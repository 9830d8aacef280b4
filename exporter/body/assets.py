"""The template body's data, shipped with the package in ``exporter/body/data/template/``.

The folder holds the CC0 MakeHuman assets the project uses (see ``CREDITS.md`` there), already
reduced to arrays by ``tools/make_template_data.py``, so nothing is parsed at run time:

- ``manifest.json``: format version, provenance, bone and macro-target names, each array's
  dtype and shape, the macro sliders' parts (``macro.json``) and the rig's poses
  (``poses/game_engine_fk/*.json``: Blender Euler XYZ angles per bone);
- one ``.npy`` per array, memory-mapped on load. The two large macro-target arrays are stored
  as exact integer codes (see `STORED_DTYPES`) and decoded to the dtypes of `TemplateAssets`.

Everything is kept in OBJ units and axes; `template.py` converts to the world convention.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exporter.errors import InputError

BODY_VERTEX_COUNT = 13380  # vertices 0..13,379 of hm08 are the body proper
RIG_NAME = "game_engine"
MAX_STORED_INFLUENCES = 8  # the weight file has at most 7 per vertex
FORMAT_VERSION = 2  # bump when the stored layout or its meaning changes
DATA_DIR = Path(__file__).resolve().parent / "data" / "template"
MANIFEST = "manifest.json"
# The .target files give offsets with at most 3 decimals: thousandths of a decimetre are exact.
DELTA_UNITS_PER_DM = 1000

#: dtype of each stored array; all but the macro targets' two are stored exactly as
#: `TemplateAssets` has them. ``target_delta`` is (3, E) int16 in 1/`DELTA_UNITS_PER_DM` dm,
#: coordinate-major (it compresses 40 % better in the wheel than (E, 3)); ``target_vertex``
#: fits uint16.
STORED_DTYPES = {
    "points": "float64",
    "source_vertex": "int32",
    "faces": "int32",
    "parents": "int32",
    "end_vertices": "int32",
    "end_weights": "float64",
    "roll": "float64",
    "default_heads": "float64",
    "default_tails": "float64",
    "weight_indices": "int32",
    "weight_values": "float32",
    "target_offsets": "int64",
    "target_vertex": "uint16",
    "target_delta": "int16",
    "eye_sockets": "int32",
    "eye_caps": "int32",
}


@dataclass(frozen=True)
class TemplateAssets:
    """The template data, in OBJ units/axes (decimetres, +Y up, facing +Z).

    Kept vertices are the body (first `BODY_VERTEX_COUNT`) followed by the helper vertices
    that rig strategies use; `source_vertex` maps each back to its hm08 index. Arrays loaded
    from the package data are read-only.
    """

    source: str  # where the data was derived from, e.g. "anny 0.6.2 data/mpfb2"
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
    macro_sliders: dict[str, list[dict]]  # slider -> macro.json parts {low, high, lowest, highest}
    poses: dict[str, dict[str, list[float]]]  # pose -> {bone: Blender Euler XYZ angles, radians}
    # The closed eyelids (`exporter.body.eyes`), found once on the default body when the data
    # is made rather than in every process (tools/BENCHMARKS.md):
    eye_sockets: np.ndarray  # (S,) int32 sorted ids of the faces inside both eye sockets
    eye_caps: np.ndarray  # (C, 3) int32 triangles across the lid openings that replace them

    def targets(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every macro target by name: (kept-vertex indices (n,), offsets (n, 3)) views."""
        o = self.target_offsets
        return {
            name: (self.target_vertex[o[t] : o[t + 1]], self.target_delta[o[t] : o[t + 1]])
            for t, name in enumerate(self.target_names)
        }


def decode_delta(stored: np.ndarray) -> np.ndarray:
    """(3, E) int16 thousandths of a decimetre -> (E, 3) float32 decimetres.

    Equal bit for bit to parsing the files' decimals as float64 and rounding to float32:
    k / 1000 in float64 is the double nearest the decimal, as the text parser's is.
    """
    out = np.empty((stored.shape[1], 3), np.float32)
    for c in range(3):
        out[:, c] = stored[c] / DELTA_UNITS_PER_DM
    return out


def _broken(folder: Path, what: str) -> InputError:
    return InputError(
        f"the template body data in {folder} is {what}; reinstall the wakeup package "
        "(a source checkout regenerates it with tools/make_template_data.py)"
    )


def _read_manifest(folder: Path) -> dict:
    path = folder / MANIFEST
    if not path.is_file():
        raise _broken(folder, f"missing ({MANIFEST} not found)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise _broken(folder, f"unreadable ({MANIFEST}: {e})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_VERSION:
        found = manifest.get("format") if isinstance(manifest, dict) else None
        raise _broken(folder, f"of format {found!r}, this version reads {FORMAT_VERSION}")
    return manifest


def _read_array(folder: Path, name: str, shape: list[int]) -> np.ndarray:
    """One stored array, memory-mapped read-only, checked against the manifest."""
    try:
        a = np.load(folder / f"{name}.npy", mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise _broken(folder, f"damaged ({name}.npy: {e})") from None
    if a.dtype != np.dtype(STORED_DTYPES[name]) or list(a.shape) != shape:
        raise _broken(
            folder,
            f"damaged ({name}.npy is {a.dtype}{list(a.shape)}, expected "
            f"{STORED_DTYPES[name]}{shape})",
        )
    return a.view(np.ndarray)  # a plain read-only array on the same mapping


def load_assets(folder: Path = DATA_DIR) -> TemplateAssets:
    """The template data from `folder` (the package's own by default).

    Raises `InputError` when the folder is missing, of another format or damaged.
    """
    folder = Path(folder)
    manifest = _read_manifest(folder)
    try:
        shapes = {name: manifest["arrays"][name] for name in STORED_DTYPES}
        arrays = {name: _read_array(folder, name, shapes[name]) for name in STORED_DTYPES}
        arrays["target_vertex"] = arrays["target_vertex"].astype(np.int32)
        arrays["target_delta"] = decode_delta(arrays["target_delta"])
        for name in ("target_vertex", "target_delta"):
            arrays[name].setflags(write=False)
        return TemplateAssets(
            source=str(manifest["source"]),
            bone_names=tuple(manifest["bone_names"]),
            target_names=tuple(manifest["target_names"]),
            macro_sliders=manifest["macro_sliders"],
            poses=manifest["poses"],
            **arrays,
        )
    except (KeyError, TypeError) as e:
        raise _broken(folder, f"incomplete ({MANIFEST} lacks {e})") from None
