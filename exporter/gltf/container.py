"""The GLB container: one JSON chunk and one binary chunk, and a builder for the binary part.

Kept apart from the glTF semantics (writer.py / reader.py) so both directions share one
implementation of the byte layout (glTF 2.0 spec, "Binary glTF Layout"). Output is
deterministic: JSON keys keep insertion order, floats use Python's shortest repr, padding
bytes are fixed (spaces for JSON, zeros for BIN).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field

import numpy as np

MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942

# accessor componentType codes and numpy dtypes
COMPONENT = {
    np.dtype(np.int8): 5120,
    np.dtype(np.uint8): 5121,
    np.dtype(np.int16): 5122,
    np.dtype(np.uint16): 5123,
    np.dtype(np.uint32): 5125,
    np.dtype(np.float32): 5126,
}
DTYPE = {code: dt for dt, code in COMPONENT.items()}
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


@dataclass
class BinaryBuilder:
    """Collects buffer views and accessors into one little-endian binary buffer."""

    chunks: list[bytes] = field(default_factory=list)
    size: int = 0
    buffer_views: list[dict] = field(default_factory=list)
    accessors: list[dict] = field(default_factory=list)

    def view(self, data: bytes, target: int | None = None) -> int:
        """Append raw bytes (4-byte aligned) as a buffer view; returns its index."""
        entry: dict = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        self.buffer_views.append(entry)
        padded = _pad(data, b"\x00")
        self.chunks.append(padded)
        self.size += len(padded)
        return len(self.buffer_views) - 1

    def accessor(
        self,
        array: np.ndarray,
        kind: str,
        target: int | None = None,
        bounds: bool = False,
        normalized: bool = False,
    ) -> int:
        """Store `array` (N, width) or (N,) as an accessor of `kind`; returns its index.

        Matrices (N, 4, 4) are stored column-major as glTF requires.
        """
        a = np.asarray(array)
        if kind == "MAT4":
            a = np.ascontiguousarray(np.swapaxes(a, -1, -2))
        a = np.ascontiguousarray(a.reshape(len(a), TYPE_WIDTH[kind]))
        entry: dict = {
            "bufferView": self.view(a.tobytes(), target),
            "componentType": COMPONENT[a.dtype],
            "count": len(a),
            "type": kind,
        }
        if normalized:
            entry["normalized"] = True
        if bounds:
            cast = float if a.dtype.kind == "f" else int
            entry["min"] = [cast(x) for x in a.min(axis=0)]
            entry["max"] = [cast(x) for x in a.max(axis=0)]
        self.accessors.append(entry)
        return len(self.accessors) - 1

    def data(self) -> bytes:
        return b"".join(self.chunks)


def pack_glb(document: dict, binary: bytes) -> bytes:
    """The .glb bytes of a glTF JSON `document` and its binary buffer 0."""
    text = json.dumps(document, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    js = _pad(text.encode("utf-8"), b" ")
    chunks = struct.pack("<II", len(js), CHUNK_JSON) + js
    if binary:
        bn = _pad(binary, b"\x00")
        chunks += struct.pack("<II", len(bn), CHUNK_BIN) + bn
    return MAGIC + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def unpack_glb(data: bytes) -> tuple[dict, bytes]:
    """(JSON document, binary chunk) of .glb bytes; raises ValueError when malformed."""
    if len(data) < 20 or data[:4] != MAGIC:
        raise ValueError("not a binary glTF file (missing 'glTF' magic)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise ValueError(f"glTF container version {version} is not supported (only 2)")
    if length > len(data):
        raise ValueError(f"file is truncated: header says {length} bytes, found {len(data)}")
    offset, document, binary = 12, None, b""
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + size]
        if kind == CHUNK_JSON and document is None:
            document = json.loads(body.decode("utf-8"))
        elif kind == CHUNK_BIN and not binary:
            binary = body
        offset += 8 + size
    if document is None:
        raise ValueError("the glb has no JSON chunk")
    return document, binary


def read_accessor(document: dict, binary: bytes, index: int) -> np.ndarray:
    """Accessor `index` as a numpy array (N, width), (N,) for scalars, (N, 4, 4) for MAT4.

    Supports tightly packed or strided views in buffer 0 and normalised integers (returned
    as float32 in [0, 1] / [-1, 1]); sparse accessors are not supported.
    """
    acc = document["accessors"][index]
    if "sparse" in acc:
        raise ValueError(f"accessor {index} is sparse; sparse accessors are not supported")
    dtype = DTYPE[acc["componentType"]]
    width = TYPE_WIDTH[acc["type"]]
    count = acc["count"]
    if "bufferView" not in acc:
        out = np.zeros((count, width), dtype=dtype)
    else:
        view = document["bufferViews"][acc["bufferView"]]
        if view.get("buffer", 0) != 0:
            raise ValueError("only the glb's own binary buffer (buffer 0) is supported")
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        item = dtype.itemsize * width
        stride = view.get("byteStride", item)
        raw = np.frombuffer(binary, dtype=np.uint8, count=stride * (count - 1) + item, offset=start)
        if stride == item:
            out = raw.view(dtype.newbyteorder("<")).reshape(count, width)
        else:
            rows = np.lib.stride_tricks.as_strided(raw, (count, item), (stride, 1))
            out = np.ascontiguousarray(rows).view(dtype.newbyteorder("<")).reshape(count, width)
    if acc.get("normalized"):
        out = out.astype(np.float32) / np.float32(np.iinfo(dtype).max)
        if dtype.kind == "i":
            out = np.maximum(out, -1.0)
    if acc["type"] == "MAT4":
        return np.swapaxes(out.reshape(count, 4, 4), 1, 2)
    return out[:, 0] if width == 1 else out
