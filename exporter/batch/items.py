"""What a batch is made of: sources (photos, item folders, globs, manifests), their unique
output names, and the content key that makes a rerun skip what is already built.

A manifest (`.csv` or `.jsonl`) has one row per item: `photo` (required), an optional `name`,
and any `wakeup build` option under its long name (`annotations`, `mask`, `labels`, `pose`,
`clips`, `motion`, `triangles`, `texture_size`, ...). Relative paths are relative to the
manifest's folder.
"""

from __future__ import annotations

import csv
import dataclasses
import glob
import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from exporter import __version__
from exporter.errors import InputError

PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".tif", ".tiff")
MANIFEST_SUFFIXES = (".csv", ".jsonl")
#: Side files of an item folder (a folder holding `image.*`), by the option they fill; the
#: first name found wins.
SIDE_FILES = {
    "annotations": ("keypoints.json", "subject.json", "char_cfg.yaml"),
    "mask": ("mask.png",),
    "labels": ("labels.png",),
    "pose": ("pose.json",),
}
#: Image names that are side files, never photos, when a plain folder is searched.
NOT_PHOTOS = ("mask", "labels")


@dataclass(frozen=True)
class Source:
    """One item before its options are resolved: the photo, a name when the manifest gives
    one, the manifest row's other fields (or an item folder's side files), and the folder
    relative paths in `fields` start from."""

    photo: Path
    name: str | None = None
    fields: dict = field(default_factory=dict)
    base: Path = Path(".")
    row: int | None = None  # line of the manifest (for messages)


def expand_sources(specs: list[str]) -> list[Source]:
    """Photos, folders (searched recursively), globs and manifests -> sources, in order.

    A folder holding an `image.*` file is one item with its side files (mask.png,
    keypoints.json, labels.png, pose.json); other folders are searched for photos and item
    folders. A path that does not exist and matches no glob is kept, so it becomes a failed
    row ("no such file") rather than ending the batch.
    """
    out: list[Source] = []
    for spec in specs:
        path = Path(spec)
        if any(c in spec for c in "*?[") and not path.exists():
            matches = sorted(glob.glob(spec, recursive=True))
            out += expand_sources(matches) if matches else [Source(path)]
        elif path.is_dir():
            out += _folder_sources(path)
        elif path.suffix.lower() in MANIFEST_SUFFIXES and path.is_file():
            out += read_manifest(path)
        else:
            out.append(Source(path))
    return out


def _folder_sources(folder: Path) -> list[Source]:
    item = sorted(p for p in folder.glob("image.*") if p.suffix.lower() in PHOTO_SUFFIXES)
    if item:
        fields = {}
        for option, names in SIDE_FILES.items():
            found = next((folder / n for n in names if (folder / n).is_file()), None)
            if found is not None:
                fields[option] = str(found)
        return [Source(item[0], folder.name, fields)]
    out: list[Source] = []
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        if p.is_dir():
            out += _folder_sources(p)
        elif p.suffix.lower() in PHOTO_SUFFIXES and p.stem.lower() not in NOT_PHOTOS:
            out.append(Source(p))
    return out


def read_manifest(path: Path) -> list[Source]:
    """The rows of a CSV (header row) or JSONL manifest; InputError for a malformed one."""
    rows: list[tuple[int, dict]] = []
    try:
        if path.suffix.lower() == ".csv":
            with path.open(newline="", encoding="utf-8") as f:
                rows = [(i + 2, dict(r)) for i, r in enumerate(csv.DictReader(f))]
        else:
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if line.strip():
                    row = json.loads(line)
                    if not isinstance(row, dict):
                        raise ValueError("each line must be a JSON object")
                    rows.append((i, row))
    except (OSError, ValueError, csv.Error) as exc:
        raise InputError(f"manifest {path}: {exc}") from exc
    out = []
    for line, row in rows:
        row = {k.strip(): v for k, v in row.items() if k and v not in (None, "")}
        photo = row.pop("photo", None)
        if photo is None:
            raise InputError(f"manifest {path} line {line}: no 'photo'")
        name = row.pop("name", None)
        base = path.parent
        out.append(Source(base / str(photo), None if name is None else str(name), row, base, line))
    return out


def unique_names(sources: list[Source]) -> list[str]:
    """One output folder name per source: the given name, else the photo's name (its folder's
    for `image.*`), made safe for a folder and unique by a -2, -3, ... suffix."""
    names, seen = [], set()
    for s in sources:
        raw = s.name or (s.photo.parent.name if s.photo.stem == "image" else s.photo.stem)
        base = re.sub(r"[^A-Za-z0-9._-]", "_", raw).lstrip(".") or "item"
        name, k = base, 2
        while name in seen:
            name, k = f"{base}-{k}", k + 1
        seen.add(name)
        names.append(name)
    return names


def content_key(kind: str, *parts) -> str:
    """A hash of everything an item's result depends on: the tool version, the bytes of every
    file named in `parts` (photo, side files, clips) and every option's value."""
    h = hashlib.sha256(f"wakeup {__version__} {kind}\n".encode())
    for p in parts:
        h.update(json.dumps(_canonical(p), sort_keys=True).encode())
    return h.hexdigest()


def _canonical(v):
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _canonical(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, os.PathLike):
        return file_digest(Path(v))
    if isinstance(v, dict):
        return {str(k): _canonical(x) for k, x in v.items()}
    if isinstance(v, tuple | list):
        return [_canonical(x) for x in v]
    return v


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes ("missing" when it cannot be read, so the item reruns)."""
    h = hashlib.sha256()
    try:
        with path.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except OSError:
        return "missing"
    return h.hexdigest()
