"""Source motion: a BVH (or procedural) skeleton's local rotations per frame, plus the facts
retargeting needs about it: units, up axis and heading, in our world convention.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from exporter.body.skinning import forward_kinematics
from exporter.errors import UsageError
from exporter.motion.bvh import Bvh
from exporter.motion.dialects import JointMap
from exporter.motion.rotations import quat_to_matrix, slerp, to_matrix4, unit

# Candidate BVH length units (metres per unit). "cmu" is the CMU ASF unit, 1/0.45 inch.
UNITS: dict[str, float] = {
    "m": 1.0,
    "dm": 0.1,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "cmu": 0.0254 / 0.45,
}
TYPICAL_HEIGHT_M = 1.7

AXES = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "-x": (-1.0, 0.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "-z": (0.0, 0.0, -1.0),
}


@dataclass(frozen=True)
class SourceMotion:
    """A source skeleton and its motion, in the file's own units and axes."""

    names: tuple[str, ...]
    parents: np.ndarray  # (J,) int32
    offsets: np.ndarray  # (J, 3) rest local translations
    end_sites: np.ndarray  # (J, 3), NaN where a joint has no End Site
    rotations: np.ndarray  # (T, J, 4) local quaternions (w, x, y, z)
    translations: np.ndarray  # (T, J, 3) local translations
    fps: float
    source: str = ""

    @property
    def frame_count(self) -> int:
        return int(self.rotations.shape[0])


def nominal_fps(frame_time: float) -> float:
    """Frame rate from a (rounded) frame time: .0083333 s is 120 fps, not 120.0005."""
    fps = 1.0 / frame_time
    whole = round(fps)
    return float(whole) if whole > 0 and abs(fps - whole) < 1e-4 * fps else fps


def from_bvh(bvh: Bvh) -> SourceMotion:
    return SourceMotion(
        names=bvh.names,
        parents=bvh.parents,
        offsets=bvh.offsets,
        end_sites=bvh.end_sites,
        rotations=bvh.local_rotations(),
        translations=bvh.local_translations(),
        fps=nominal_fps(bvh.frame_time),
        source=bvh.source,
    )


def trim(src: SourceMotion, start: float | None, end: float | None) -> SourceMotion:
    """Keep the frames between `start` and `end` seconds (inclusive, None = clip ends)."""
    if start is None and end is None:
        return src
    duration = (src.frame_count - 1) / src.fps
    s = 0.0 if start is None else float(start)
    e = duration if end is None else float(end)
    if s < 0 or e <= s or s > duration:
        raise UsageError(
            f"{s:g} (end {e:g}) selects no frames of {src.source} "
            f"(the clip lasts {duration:.3f} s); give 0 <= start < end",
            option="motion.start",
        )
    i0 = int(np.floor(s * src.fps + 1e-6))
    i1 = min(src.frame_count - 1, int(np.ceil(e * src.fps - 1e-6)))
    if i1 <= i0:
        raise UsageError(
            f"{s:g} (end {e:g}) keeps fewer than two frames of {src.source}",
            option="motion.start",
        )
    sl = slice(i0, i1 + 1)
    return replace(src, rotations=src.rotations[sl], translations=src.translations[sl])


def resample(src: SourceMotion, fps: float) -> SourceMotion:
    """Resample to `fps` over the same duration: quaternion slerp, linear translations."""
    if fps <= 0:
        raise UsageError(f"frame rate {fps} must be positive")
    if abs(fps - src.fps) < 1e-9 * fps:
        return src
    duration = (src.frame_count - 1) / src.fps
    count = int(np.floor(duration * fps + 1e-6)) + 1
    pos = np.arange(count) / fps * src.fps
    i0 = np.clip(np.floor(pos).astype(np.int64), 0, src.frame_count - 1)
    i1 = np.minimum(i0 + 1, src.frame_count - 1)
    w = (pos - i0)[:, None]
    q = slerp(src.rotations[i0], src.rotations[i1], np.broadcast_to(w, (count, len(src.names))))
    t = src.translations[i0] * (1 - w[..., None]) + src.translations[i1] * w[..., None]
    return replace(src, rotations=q, translations=t, fps=float(fps))


def fk(src: SourceMotion) -> tuple[np.ndarray, np.ndarray]:
    """World transforms in file units and axes: per frame (T, J, 4, 4) and rest (J, 4, 4).

    The rest pose is the BVH's zero-rotation pose (offsets only).
    """
    local = to_matrix4(quat_to_matrix(src.rotations), src.translations)
    world = forward_kinematics(src.parents, local)
    rest = forward_kinematics(
        src.parents, to_matrix4(np.broadcast_to(np.eye(3), (len(src.names), 3, 3)), src.offsets)
    )
    return world, rest


def chain_lengths(src: SourceMotion, jmap: JointMap) -> tuple[float, float]:
    """(leg length, standing height) in file units, from bone lengths only (pose-free)."""
    off = np.linalg.norm(src.offsets, axis=1)
    legs = []
    for s in ("l", "r"):
        legs.append(off[jmap.joints[f"calf_{s}"]] + off[jmap.joints[f"foot_{s}"]])
    leg = float(np.mean(legs))
    # Torso: path lengths from the pelvis joint up to the head, plus the head's tip.
    head = jmap.joints["head"]
    pelvis = jmap.joints["pelvis"]
    torso = 0.0
    j = head
    while j >= 0 and j != pelvis:
        torso += off[j]
        j = int(src.parents[j])
    if j != pelvis:
        torso = leg  # head not below pelvis (odd hierarchy): a human torso is about a leg long
    tip = src.end_sites[head]
    neck = jmap.joints.get("neck_01")
    if not np.isnan(tip[0]):
        torso += float(np.linalg.norm(tip))
    elif neck is not None:
        torso += float(off[head])  # head tip unknown: roughly one neck length
    return leg, 1.05 * (leg + torso)


def detect_units(height_units: float) -> tuple[str, float]:
    """The unit that makes the skeleton closest to a typical adult height (log distance)."""
    best = min(
        UNITS.items(),
        key=lambda kv: abs(np.log(max(height_units, 1e-9) * kv[1] / TYPICAL_HEIGHT_M)),
    )
    return best


def detect_basis(
    world: np.ndarray, jmap: JointMap, up_axis: str | None = None, fps: float = 30.0
) -> tuple[np.ndarray, str]:
    """(3, 3) rotation from the file's axes to ours (+Y up, facing +Z at the start), and the
    detected up-axis name. Up is snapped to a file axis; heading is the mean over the first
    half second of the hip and shoulder left-right lines.
    """
    pos = world[:, :, :3, 3]
    j = jmap.joints
    hips = 0.5 * (pos[:, j["thigh_l"]] + pos[:, j["thigh_r"]])
    if up_axis is None:
        up_vec = np.mean(pos[:, j["head"]] - hips, axis=0)
        k = int(np.argmax(np.abs(up_vec)))
        up_axis = ("-" if up_vec[k] < 0 else "") + "xyz"[k]
    up = np.array(AXES[up_axis])
    n = max(1, min(len(pos), round(0.5 * fps)))
    lat = (pos[:n, j["thigh_l"]] - pos[:n, j["thigh_r"]]) + (
        pos[:n, j["upperarm_l"]] - pos[:n, j["upperarm_r"]]
    )
    lat = np.mean(lat, axis=0)
    lat = lat - np.dot(lat, up) * up
    if np.linalg.norm(lat) < 1e-9:
        lat = np.cross(up, [0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    lat = unit(lat)
    fwd = np.cross(lat, up)
    return np.stack([lat, up, fwd]), up_axis


def rest_basis(rest: np.ndarray, jmap: JointMap, up_axis: str) -> np.ndarray:
    """(3, 3) rotation for the zero-rotation rest pose: the same up axis, heading from the
    rest pose's own hip line, so that it does not depend on where a (trimmed) clip starts."""
    up = np.array(AXES[up_axis])
    pos = rest[:, :3, 3]
    j = jmap.joints
    lat = pos[j["thigh_l"]] - pos[j["thigh_r"]]
    lat = lat - np.dot(lat, up) * up
    if np.linalg.norm(lat) < 1e-9 * max(float(np.ptp(pos)), 1e-9):
        lat = np.cross(up, [0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    lat = unit(lat)
    return np.stack([lat, up, np.cross(lat, up)])


def to_world(world: np.ndarray, basis: np.ndarray, scale: float) -> np.ndarray:
    """Transforms (…, 4, 4) in file axes/units to ours: rotate by `basis`, scale translations."""
    out = world.copy()
    out[..., :3, :3] = basis @ world[..., :3, :3]
    out[..., :3, 3] = (world[..., :3, 3] @ basis.T) * scale
    return out
