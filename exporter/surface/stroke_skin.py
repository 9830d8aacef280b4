"""Skin weights of a figure whose limbs are strokes (a stick figure): each tube to its drawn bone.

The warped template's weights do not fit a stick figure: its template arm is far shorter
than the drawn one, so the drawn upper arm is weighted to the forearm and hand and the
forearm to the fingers, and its head label covers the arm roots around the neck
(`tools/BENCHMARKS.md`, "Stick figure joints"). With the skeleton on the strokes
(`body.stroke_joints`), every vertex is weighted by its distance, in the bind pose's
image, to the projected bones (a soft minimum over `BLEND` of the figure's height: a blend
only where bones meet), front and back of a tube alike. For the head part the head is one
more bone, a disk centred on the nose through the head's topmost point, carrying the
vertex's own (head and neck) weights; the spine bones, which run on into the head, are
not the head part's.
"""

from __future__ import annotations

import numpy as np

from exporter.body.parts import PART_INDEX, vertex_parts
from exporter.body.stroke_joints import SPINE, TAILS
from exporter.character import PhotoCamera, Skeleton, Skin
from exporter.geometry import segment_distance
from exporter.surface.skin import top_k

#: Width of the blend between two bones, as a share of the figure's height in the image.
BLEND = 0.02
#: Bones of the stroke skin: the re-aimed bones and the hands and feet towards their tips.
BONES = {**TAILS, **{f"hand_{s}": f"middle_01_{s}" for s in "lr"}}
BONES |= {f"foot_{s}": f"ball_{s}" for s in "lr"}


def stroke_skin(
    points: np.ndarray, skin: Skin, skeleton: Skeleton, camera: PhotoCamera, nose: np.ndarray
) -> Skin:
    """`skin` of the mesh `points` (V, 3) re-weighted to the drawn bones of `skeleton`, seen
    through the photo `camera`; `nose` (2,) is the head's centre in the image."""
    names = list(skeleton.names)
    n = len(points)
    xy = camera.project(np.asarray(points, np.float64))
    joints = camera.project(skeleton.bind_world[:, :3, 3])
    bone = np.array([names.index(b) for b in BONES])
    tip = np.array([names.index(t) for t in BONES.values()])
    dist = segment_distance(xy[:, None], joints[bone], joints[tip])
    dominant = skin.indices[np.arange(n), np.argmax(skin.weights, axis=1)]
    head = vertex_parts(skeleton.names, dominant) == PART_INDEX["head"]
    # the head: a disk through its topmost point, for the head part only, which is not
    # weighted to the spine's bones (they run on into the head)
    reach = np.linalg.norm(xy - nose, axis=1)
    radius = reach[np.flatnonzero(head)[np.argmin(xy[head, 1])]] if head.any() else 0.0
    to_head = np.where(head, np.maximum(reach - radius, 0.0), np.inf)
    dist[np.ix_(head, np.isin(bone, [names.index(j) for j in SPINE]))] = np.inf
    closest = np.minimum(dist.min(1), to_head)[:, None]
    blend = BLEND * float(np.ptp(xy[:, 1]))
    dense = np.zeros((n, len(names)))
    rows = np.repeat(np.arange(n), skin.indices.shape[1])
    np.add.at(dense, (rows, skin.indices.ravel()), skin.weights.ravel().astype(np.float64))
    dense *= np.exp(-(to_head[:, None] - closest) / blend)
    dense[:, bone] += np.exp(-(dist - closest) / blend)
    return top_k(dense, skin.indices.shape[1])
