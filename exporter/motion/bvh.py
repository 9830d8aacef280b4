"""BVH reading: the hierarchy with a small line parser, the motion block with one numpy pass.

A BVH joint's local transform is ``translate(offset) @ R`` where ``R`` is the product of its
rotation channels in the order they are listed (``Zrotation Yrotation Xrotation`` means
``Rz @ Ry @ Rx``, i.e. intrinsic Z-Y-X, degrees). Position channels, on any joint, replace
that joint's offset for the frame (the common exporter convention: the root carries absolute
positions). Every malformed input raises `InputError` naming the line and, where it helps,
the joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from exporter.errors import InputError

_ROT = ("Xrotation", "Yrotation", "Zrotation")
_POS = ("Xposition", "Yposition", "Zposition")
_KNOWN_CHANNELS = {c.lower(): c for c in _ROT + _POS}


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file: one skeleton (joints parents first) and its per-frame channels."""

    names: tuple[str, ...]  # joint names (End Sites are not joints)
    parents: np.ndarray  # (J,) int32, -1 for the root
    offsets: np.ndarray  # (J, 3) float64, file units, in the parent's frame
    end_sites: np.ndarray  # (J, 3) float64 End Site offset of a joint, NaN where it has none
    channels: tuple[tuple[str, ...], ...]  # per joint, canonical channel names in file order
    frame_time: float  # seconds per frame
    motion: np.ndarray  # (T, C) float64 channel values, C = total channel count
    source: str = ""  # file name, for messages

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def frame_count(self) -> int:
        return int(self.motion.shape[0])

    @property
    def channel_starts(self) -> np.ndarray:
        """(J,) index of each joint's first channel in a motion row."""
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]])

    def joint_index(self, name: str) -> int:
        return self.names.index(name)

    def local_rotations(self) -> np.ndarray:
        """(T, J, 4) local joint quaternions (w, x, y, z) from the rotation channels."""
        t, j = self.frame_count, len(self.names)
        quats = np.zeros((t, j, 4))
        quats[..., 0] = 1.0
        starts = self.channel_starts
        groups: dict[str, list[tuple[int, list[int]]]] = {}
        for k, chans in enumerate(self.channels):
            cols = [int(starts[k]) + i for i, c in enumerate(chans) if c in _ROT]
            if not cols:
                continue
            order = "".join(c[0] for c in chans if c in _ROT)
            groups.setdefault(order, []).append((k, cols))
        for order, members in groups.items():
            idx = [k for k, _ in members]
            cols = np.array([c for _, c in members])  # (G, n)
            angles = self.motion[:, cols]  # (T, G, n)
            rot = Rotation.from_euler(order.upper(), angles.reshape(-1, len(order)), degrees=True)
            quats[:, idx] = rot.as_quat(scalar_first=True).reshape(t, len(idx), 4)
        return quats

    def local_translations(self) -> np.ndarray:
        """(T, J, 3) local joint translations: offsets, replaced by position channels."""
        t = self.frame_count
        out = np.broadcast_to(self.offsets, (t, *self.offsets.shape)).copy()
        starts = self.channel_starts
        for k, chans in enumerate(self.channels):
            for i, c in enumerate(chans):
                if c in _POS:
                    out[:, k, _POS.index(c)] = self.motion[:, int(starts[k]) + i]
        return out


def read_bvh(path: str | Path) -> Bvh:
    """Parse a BVH file; raises `InputError` (naming line / joint) on any malformed input."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read BVH {path}: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_bvh(text, source=path.name)


def parse_bvh(text: str, source: str = "<bvh>") -> Bvh:
    """Parse BVH text (LF, CRLF or CR line ends, spaces or tabs)."""
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    names, parents, offsets, ends, channels, motion_line = _parse_hierarchy(lines, source)
    frame_time, motion = _parse_motion(lines, motion_line, channels, names, source)
    return Bvh(
        names=tuple(names),
        parents=np.array(parents, dtype=np.int32),
        offsets=np.array(offsets, dtype=np.float64).reshape(-1, 3),
        end_sites=np.array(ends, dtype=np.float64).reshape(-1, 3),
        channels=tuple(tuple(c) for c in channels),
        frame_time=frame_time,
        motion=motion,
        source=source,
    )


def _fail(source: str, line: int, message: str) -> InputError:
    return InputError(f"{source}, line {line}: {message}")


def _parse_hierarchy(lines: list[str], source: str):
    """Walk HIERARCHY ... MOTION; returns the joint tables and the MOTION line index."""
    tokens: list[tuple[str, int]] = []  # (token, 1-based line)
    motion_line = -1
    for i, line in enumerate(lines):
        words = line.split()
        if words and words[0].upper() == "MOTION":
            motion_line = i
            break
        tokens.extend((w, i + 1) for w in words)
    if not tokens or tokens[0][0].upper() != "HIERARCHY":
        raise _fail(source, tokens[0][1] if tokens else 1, "expected HIERARCHY: not a BVH file")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    ends: list[list[float]] = []
    channels: list[list[str]] = []
    stack: list[int] = []  # open joints; -2 marks an open End Site
    opened_at: list[int] = []
    pending: int | None = None  # joint (or -2) declared, waiting for its '{'
    pos = 1
    n = len(tokens)

    def need(count: int, what: str, line: int) -> list[tuple[str, int]]:
        if pos + count > n:
            where = names[stack[-1]] if stack and stack[-1] >= 0 else "the hierarchy"
            raise _fail(source, line, f"file ends while reading {what} of {where} (truncated?)")
        return tokens[pos : pos + count]

    def number(tok: tuple[str, int], what: str) -> float:
        try:
            value = float(tok[0])
        except ValueError:
            raise _fail(source, tok[1], f"{what}: {tok[0]!r} is not a number") from None
        if not np.isfinite(value):
            raise _fail(source, tok[1], f"{what}: {tok[0]!r} is not a finite number")
        return value

    while pos < n:
        word, line = tokens[pos]
        key = word.upper()
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and names:
                raise _fail(
                    source,
                    line,
                    "a second ROOT: files with several skeletons are not supported; "
                    "export one skeleton per BVH",
                )
            if key == "JOINT" and not stack:
                raise _fail(source, line, "JOINT outside of any ROOT")
            if stack and stack[-1] == -2:
                raise _fail(source, line, "JOINT inside an End Site")
            # The name is the rest of the line (names may, rarely, hold spaces).
            rest = [t for t, ln in tokens[pos + 1 :] if ln == line]
            name_words = [t for t in rest if t != "{"]
            if not name_words:
                raise _fail(source, line, f"{word} without a name")
            name = " ".join(name_words)
            if name in names:
                raise _fail(source, line, f"joint name {name!r} is used twice")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([np.nan] * 3)
            ends.append([np.nan] * 3)
            channels.append([])
            pending = len(names) - 1
            pos += 1 + len(name_words)
        elif key == "END":
            if not stack:
                raise _fail(source, line, "End Site outside of any joint")
            pos += 2 if pos + 1 < n and tokens[pos + 1][0].upper() == "SITE" else 1
            pending = -2
        elif word == "{":
            if pending is None:
                raise _fail(source, line, "'{' without a ROOT, JOINT or End Site before it")
            stack.append(pending)
            opened_at.append(line)
            pending = None
            pos += 1
        elif word == "}":
            if not stack:
                raise _fail(source, line, "unbalanced '}'")
            j = stack.pop()
            opened_at.pop()
            if j >= 0 and np.isnan(offsets[j][0]):
                raise _fail(source, line, f"joint {names[j]!r} has no OFFSET")
            pos += 1
        elif key == "OFFSET":
            vals = need(4, "the OFFSET", line)[1:]
            if not stack:
                raise _fail(source, line, "OFFSET outside of any joint")
            owner = stack[-1]
            what = "End Site OFFSET" if owner == -2 else f"OFFSET of joint {names[owner]!r}"
            xyz = [number(t, what) for t in vals]
            if owner == -2:
                parent = stack[-2]
                if np.isnan(ends[parent][0]):
                    ends[parent] = xyz
            else:
                offsets[owner] = xyz
            pos += 4
        elif key == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise _fail(source, line, "CHANNELS outside of a joint")
            j = stack[-1]
            count_tok = need(2, "CHANNELS", line)[1]
            try:
                count = int(count_tok[0])
            except ValueError:
                raise _fail(
                    source, line, f"CHANNELS count {count_tok[0]!r} of {names[j]!r} is not a number"
                ) from None
            if not 0 <= count <= 6:
                raise _fail(source, line, f"joint {names[j]!r}: {count} channels (0 to 6 allowed)")
            chan_toks = need(2 + count, "CHANNELS", line)[2:]
            chans = []
            for tok, ln in chan_toks:
                canon = _KNOWN_CHANNELS.get(tok.lower())
                if canon is None:
                    raise _fail(source, ln, f"joint {names[j]!r}: unknown channel {tok!r}")
                if canon in chans:
                    raise _fail(source, ln, f"joint {names[j]!r}: channel {canon} listed twice")
                chans.append(canon)
            channels[j] = chans
            pos += 2 + count
        else:
            raise _fail(source, line, f"unexpected {word!r} in the HIERARCHY")

    last_line = tokens[-1][1]
    if stack:
        j = stack[-1]
        what = "an End Site" if j == -2 else f"joint {names[j]!r}"
        raise _fail(
            source,
            last_line,
            f"file ends inside {what} opened at line {opened_at[-1]} (truncated BVH?)",
        )
    if not names:
        raise _fail(source, last_line, "no ROOT joint in the HIERARCHY")
    if motion_line < 0:
        raise _fail(source, last_line, "no MOTION section after the HIERARCHY (truncated BVH?)")
    return names, parents, offsets, ends, channels, motion_line


def _header_value(lines: list[str], i: int, key: str, source: str) -> str:
    if i >= len(lines):
        raise _fail(source, i + 1, f"file ends before '{key}:' (truncated BVH?)")
    line = lines[i].strip()
    head, sep, value = line.partition(":")
    if not sep or " ".join(head.split()).lower() != key.lower():
        raise _fail(source, i + 1, f"expected '{key}:' but found {line[:40]!r}")
    return value.strip()


def _parse_motion(lines, motion_line, channels, names, source):
    """Frames / Frame Time header and the (T, C) value block, vectorised."""
    i = motion_line + 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    frames_txt = _header_value(lines, i, "Frames", source)
    try:
        frames = int(frames_txt)
    except ValueError:
        raise _fail(source, i + 1, f"Frames: {frames_txt!r} is not a whole number") from None
    if frames <= 0:
        raise _fail(source, i + 1, f"Frames: {frames}; a clip needs at least one frame")
    i += 1
    ft_txt = _header_value(lines, i, "Frame Time", source)
    try:
        frame_time = float(ft_txt)
    except ValueError:
        raise _fail(source, i + 1, f"Frame Time: {ft_txt!r} is not a number") from None
    if not np.isfinite(frame_time) or frame_time <= 0.0:
        raise _fail(
            source, i + 1, f"Frame Time is {ft_txt}; it must be a positive number of seconds"
        )
    first = i + 1
    width = sum(len(c) for c in channels)
    body = lines[first:]
    joined = "\n".join(body)
    try:
        values = np.array(joined.split(), dtype=np.float64)
        ok = values.size == frames * width and bool(np.isfinite(values).all())
    except ValueError:
        ok = False
    if not ok:
        _diagnose(body, first, frames, width, channels, names, source)
    if width == 0:
        return frame_time, np.zeros((frames, 0))
    return frame_time, values.reshape(frames, width)


def _diagnose(body, first, frames, width, channels, names, source) -> None:
    """Slow path, only on bad data: find the first bad line and say what is wrong with it."""
    owner = [names[j] for j, c in enumerate(channels) for _ in c]
    seen = 0
    last = first
    for k, line in enumerate(body):
        words = line.split()
        if not words:
            continue
        lineno = first + k + 1
        last = lineno
        seen += 1
        for col, w in enumerate(words):
            try:
                v = float(w)
            except ValueError:
                v = None
            if v is None or not np.isfinite(v):
                joint = owner[col] if col < width else "no joint (extra value)"
                raise _fail(
                    source, lineno, f"value {col + 1} ({w!r}, channel of {joint}) is not a number"
                )
        if len(words) != width:
            if seen > frames:
                break
            joint = owner[len(words)] if len(words) < width else None
            hint = f"; values stop at a channel of {joint}" if joint else ""
            raise _fail(
                source,
                lineno,
                f"frame {seen} has {len(words)} values, the HIERARCHY declares {width}{hint} "
                "(truncated or corrupted BVH?)",
            )
    if seen != frames:
        raise _fail(
            source,
            last,
            f"the header says Frames: {frames} but the file holds {seen} frame lines "
            "(truncated BVH, or a wrong Frames count)",
        )
    raise _fail(source, last, "malformed MOTION data")


def format_bvh(bvh: Bvh, decimals: int = 6) -> str:
    """BVH text for `bvh` (the inverse of `parse_bvh`, for tests, tools and round trips)."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(bvh.parents.tolist()):
        children.setdefault(p, []).append(j)
    out = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if bvh.parents[j] < 0 else "JOINT"
        out.append(f"{pad}{kind} {bvh.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET " + " ".join(f"{v:.{decimals}f}" for v in bvh.offsets[j]))
        if bvh.channels[j]:
            out.append(f"{pad}\tCHANNELS {len(bvh.channels[j])} " + " ".join(bvh.channels[j]))
        for c in children.get(j, []):
            emit(c, depth + 1)
        if not np.isnan(bvh.end_sites[j][0]):
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t{{")
            out.append(
                f"{pad}\t\tOFFSET " + " ".join(f"{v:.{decimals}f}" for v in bvh.end_sites[j])
            )
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {bvh.frame_count}", f"Frame Time: {bvh.frame_time:.7f}"]
    fmt = f"%.{decimals}f"
    rows = np.char.mod(fmt, bvh.motion)
    out += [" ".join(r) for r in rows]
    return "\n".join(out) + "\n"
