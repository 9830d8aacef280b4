"""Stick-figure strips: source and retargeted skeletons side by side, front and side views."""

from __future__ import annotations

import cv2
import numpy as np

SOURCE_COLOR = (200, 120, 40)  # BGR blue-ish
TARGET_COLOR = (40, 120, 230)  # BGR orange
LEFT_TINT = 0.55  # left-side bones drawn lighter, so mirroring shows


def _skip_root(pos: np.ndarray, parents: np.ndarray) -> int:
    """Index of a ground-level root joint (Root, RL_BoneRoot) whose bone is not drawn, or -1."""
    kids = np.flatnonzero(np.asarray(parents) == 0)
    if len(kids) == 1 and np.linalg.norm(pos[kids[0]] - pos[0]) > 0.2 * np.ptp(pos[:, 1]):
        return 0
    return -1


def _draw(img, pos2d, parents, color, left_mask, skip=-1, thickness=2):
    for j, p in enumerate(parents):
        if p < 0 or p == skip:
            continue
        c = color
        if left_mask[j]:
            c = tuple(int(255 - (255 - v) * LEFT_TINT) for v in color)
        a = tuple(round(v) for v in pos2d[p])
        b = tuple(round(v) for v in pos2d[j])
        cv2.line(img, a, b, c, thickness, cv2.LINE_AA)
    for q in pos2d:
        cv2.circle(img, tuple(round(v) for v in q), 2, color, -1, cv2.LINE_AA)


def render_strip(
    source_pos: np.ndarray,
    source_parents: np.ndarray,
    source_left: np.ndarray,
    target_pos: np.ndarray,
    target_parents: np.ndarray,
    target_left: np.ndarray,
    frames: np.ndarray,
    cell: int = 220,
    labels: tuple[str, ...] | None = None,
    centres: tuple[int, int] | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 BGR strip. Positions are world (+Y up, metres), already scaled alike.

    Row 1 is the front view (camera in front of the character: its left on the image right),
    row 2 the side view (the character's forward to the right). Each cell shows the source
    (blue) left of the retargeted rig (orange); left-side bones are paler. `centres` are the
    (source, target) joints kept at the middle of each half cell (default: the mean joint).
    """
    n = len(frames)
    h = 2 * cell + 24
    img = np.full((h, n * cell, 3), 255, np.uint8)
    height = max(float(np.nanmax(target_pos[..., 1])), float(np.nanmax(source_pos[..., 1])), 1e-3)
    scale = 0.8 * cell / (height * 1.05)
    half = cell / 4
    for c, f in enumerate(frames):
        for row, axis in enumerate((0, 2)):
            y0 = 20 + row * cell + 0.92 * cell
            for k, (pos, parents, left, color) in enumerate(
                (
                    (source_pos[f], source_parents, source_left, SOURCE_COLOR),
                    (target_pos[f], target_parents, target_left, TARGET_COLOR),
                )
            ):
                cx = c * cell + half + 2 * half * k
                centre = np.nanmean(pos[:, axis]) if centres is None else pos[centres[k], axis]
                uv = np.stack(
                    [cx + (pos[:, axis] - centre) * scale, y0 - pos[:, 1] * scale], axis=1
                )
                _draw(img, uv, parents, color, left, _skip_root(pos, parents))
            yg = round(y0)
            cv2.line(img, (c * cell + 6, yg), ((c + 1) * cell - 6, yg), (180, 180, 180), 1)
        text = labels[c] if labels else f"frame {int(f)}"
        cv2.putText(img, text, (c * cell + 6, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.line(img, ((c + 1) * cell - 1, 0), ((c + 1) * cell - 1, h), (220, 220, 220), 1)
    return img
