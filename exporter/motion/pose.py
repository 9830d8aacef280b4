"""Start poses: the editor's `pose.json`, clips that begin in the edited pose, the still.

The paper's user interface lets the user "modify pose and have the model perform an action
starting from the modified pose" and "keep some body parts fixed". A `pose.json` (written
by `wakeup edit`, schema `schemas/pose.schema.json`) holds per joint a rotation D relative to
the fitted pose, applied in the joint's frame (``local = rest_local @ R_fit @ D``). The
character is bound in the fitted pose (`body.skeleton.skeleton_from_fit`), so in the character's
joint frames the edited local rotation is ``rest_local[j, :3, :3] @ D[j]`` (`edited_locals`).
On the plain template (`wakeup template`) the same edits apply to the template's rest pose.

`lead_in` puts the edited pose in front of a clip and eases into the clip's first frame
(slerp, smoothstep weights); `still_clip` is the one-frame clip holding the edited pose.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from exporter.character import Clip, Skeleton
from exporter.errors import InputError
from exporter.motion.rotations import matrix_to_quat, quat_to_matrix, slerp

FORMAT = "wakeup.pose"
VERSION = 1
UNIT_TOLERANCE = 1e-3  # |norm - 1| accepted for a written quaternion (files round to 6 digits)
STILL_NAME = "pose"


def _no_duplicates(pairs: list[tuple[str, object]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key!r} appears twice")
        out[key] = value
    return out


def read_pose(path: str | Path, names: tuple[str, ...]) -> np.ndarray:
    """(J, 3, 3) edits D of a `pose.json`, in the order of `names` (the rig's joints).

    Joints the file leaves out stay unedited (identity). Raises `InputError` naming the file
    and, where it applies, the joint: not JSON, not a wakeup pose file, an unknown joint, a
    quaternion that is not four finite numbers of unit length.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"pose file {path}: cannot be read ({exc})") from exc
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicates)
    except ValueError as exc:
        raise InputError(
            f"pose file {path}: not valid JSON ({exc}); write it with `wakeup edit` "
            "(schemas/pose.schema.json)"
        ) from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"pose file {path}: not a wakeup pose file (format must be {FORMAT!r})")
    if doc.get("version", VERSION) != VERSION:
        raise InputError(
            f"pose file {path}: version {doc.get('version')!r} is not supported (only {VERSION})"
        )
    if doc.get("relative_to", "fit") != "fit":
        raise InputError(
            f"pose file {path}: relative_to {doc.get('relative_to')!r}; only 'fit' is supported"
        )
    joints = doc.get("joints")
    if not isinstance(joints, dict):
        raise InputError(f"pose file {path}: 'joints' must map joint names to [w, x, y, z]")
    index = {n: i for i, n in enumerate(names)}
    delta = np.repeat(np.eye(3)[None], len(names), axis=0)
    for name, q in joints.items():
        if name not in index:
            raise InputError(
                f"pose file {path}: unknown joint {name!r} (the rig's joints: {', '.join(names)})"
            )
        ok = isinstance(q, list) and len(q) == 4
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q)
        arr = np.asarray(q, dtype=np.float64) if ok else np.zeros(0)
        if not ok or not np.isfinite(arr).all():
            raise InputError(
                f"pose file {path}: joint {name!r} needs four finite numbers [w, x, y, z], "
                f"got {json.dumps(q)[:80]}"
            )
        norm = float(np.linalg.norm(arr))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise InputError(
                f"pose file {path}: joint {name!r} quaternion has length {norm:.6g}, "
                "not 1 (a rotation [w, x, y, z] must be a unit quaternion)"
            )
        delta[index[name]] = quat_to_matrix(arr / norm)
    return delta


def edited_locals(skeleton: Skeleton, delta: np.ndarray) -> np.ndarray:
    """(J, 3, 3) local rotations of the edited pose in the skeleton's joint frames."""
    delta = np.asarray(delta, dtype=np.float64)
    if delta.shape != (len(skeleton.names), 3, 3):
        raise ValueError(f"pose edits have shape {delta.shape}, skeleton has {len(skeleton.names)}")
    return np.asarray(skeleton.rest_local, dtype=np.float64)[:, :3, :3] @ delta


def lead_in_frames(seconds: float, fps: float) -> int:
    """Frames before the clip's first frame: at least one (the edited pose itself);
    `seconds` >= 0 (`MotionOptions.pose_blend`)."""
    return max(1, round(seconds * fps))


def lead_in(clip: Clip, skeleton: Skeleton, pose: np.ndarray, seconds: float = 0.5) -> Clip:
    """The clip preceded by a lead-in from the edited pose `pose` ((J, 3, 3) local rotations).

    Lead-in frame k of n (k = 0 .. n-1) is the slerp from the pose to the clip's first frame
    with weight smoothstep(k / n), so the result starts exactly in the pose, has no velocity
    jump at either end of the blend, and from frame n on is the clip unchanged. Translations
    ease the same way from the rest (bind) translations. The result is not marked as a loop:
    it plays lead-in + one pass of the clip.
    """
    n = lead_in_frames(seconds, clip.fps)
    s = np.arange(n) / n
    w = s * s * (3.0 - 2.0 * s)  # (n,)
    q_pose = matrix_to_quat(np.asarray(pose, dtype=np.float64))  # (J, 4)
    q0 = clip.rotations[0].astype(np.float64)
    shape = (n, *q_pose.shape)
    rot = slerp(
        np.broadcast_to(q_pose, shape),
        np.broadcast_to(q0, shape),
        np.repeat(w[:, None], len(q0), 1),
    )
    rot = np.where(rot[..., :1] < 0, -rot, rot)
    t_pose = np.asarray(skeleton.rest_local, dtype=np.float64)[:, :3, 3]
    t0 = clip.translations[0].astype(np.float64)
    tr = t_pose[None] + w[:, None, None] * (t0 - t_pose)[None]
    scales = clip.scales
    if scales is not None:
        scales = np.concatenate([np.repeat(scales[:1], n, 0), scales])
    return Clip(
        clip.name,
        clip.fps,
        np.concatenate([rot.astype(np.float32), clip.rotations]),
        np.concatenate([tr.astype(np.float32), clip.translations]),
        scales,
        False,
    )


def still_clip(skeleton: Skeleton, pose: np.ndarray, fps: float, name: str = STILL_NAME) -> Clip:
    """A one-frame clip holding the edited pose (rest translations), for engines to show it."""
    rot = matrix_to_quat(np.asarray(pose, dtype=np.float64))[None].astype(np.float32)
    tr = np.asarray(skeleton.rest_local, dtype=np.float64)[None, :, :3, 3].astype(np.float32)
    return Clip(name, float(fps), rot, tr, None, False)
