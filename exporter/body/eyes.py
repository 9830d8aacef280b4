"""The template with closed eyes: its eye sockets replaced by a cap across each lid opening.

The MakeHuman base mesh models each eye as an open pocket (the eyeball is a separate proxy
the project does not ship): a ray of the front camera through the lid opening hits the back
of the socket, centimetres behind the lids, so the template's front views would hand the warp
a pit in the depth and normals there, which the surface turns into a fold across the eyes.
`eye_caps` finds each socket and the triangles spanning its rim (the lid margins), using
only existing vertices; `capped_faces` swaps them in, so the views see a closed eyelid and
labels and skin weights apply unchanged.

The socket is found on the rest template seen straight from the front, once, when the
template data is made (tools/make_template_data.py ships the result): from the
deepest face seen in the lid opening, the faces reachable without crossing a face that is
seen from the front more than `SOCKET_DEPTH` ahead of it (the lids and the face around).
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from exporter.body.fit_landmarks import default_body_landmarks
from exporter.body.template import Template, load_template
from exporter.character import PhotoCamera
from exporter.geometry import edge_face_pairs
from exporter.maps.raster import rasterize
from exporter.photo.keypoints import INDEX

#: A face seen from the front this far (m) ahead of the socket's back is outside the socket:
#: a lid or the face around (the back lies far behind the lids: tools/BENCHMARKS.md).
SOCKET_DEPTH = 0.010
#: Half size (m) of the window around an eye point searched for the socket's back, and the
#: radius (m) around it the socket may span (its opening is 30 mm wide).
WINDOW = (0.010, 0.005)
REACH = 0.04
#: Pixel size (m) of the front raster that tells which faces are seen.
PIXEL = 0.0002


def socket_faces(points: np.ndarray, faces: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Sorted ids of the faces of the socket behind the lid opening around `eye` (3,).

    `points` is the rest template (metres, facing +Z).
    """
    half = round(REACH / PIXEL)
    pose = np.eye(4)
    pose[:3, 3] = [eye[0], eye[1], eye[2] + 10.0]  # far away: nearly orthographic
    camera = PhotoCamera(2 * half, 2 * half, 10.0 / PIXEL, (half, half), pose)
    centre = points[faces].mean(1)
    # Only the faces near the eye can be seen in the image, or hide what is.
    column = np.flatnonzero(np.linalg.norm(centre - eye, axis=1) < 1.5 * REACH)
    seen = rasterize(points, faces[column], camera)
    visible = np.zeros(len(faces), bool)
    visible[column[seen.tri[seen.tri >= 0]]] = True
    wx, wy = (round(w / PIXEL) for w in WINDOW)
    tri = seen.tri[half - wy : half + wy, half - wx : half + wx]
    depth = np.where(tri >= 0, seen.depth[half - wy : half + wy, half - wx : half + wx], -np.inf)
    back = int(column[tri.flat[np.argmax(depth)]])
    blocked = visible & (centre[:, 2] > centre[back, 2] + SOCKET_DEPTH)
    free = ~blocked & (np.linalg.norm(centre - eye, axis=1) < REACH)
    _, pairs = edge_face_pairs(faces)
    link = pairs[free[pairs[:, 0]] & free[pairs[:, 1]]]
    graph = coo_matrix((np.ones(len(link)), (link[:, 0], link[:, 1])), (len(faces),) * 2)
    _, component = connected_components(graph, directed=False)
    inside = component == component[back]
    # Absorb faces with two or three edges on the socket (the grazing faces at the corners),
    # so that the rim is one simple loop.
    while True:
        touching = np.zeros(len(faces), np.int64)
        for a, b in (pairs.T, pairs[:, ::-1].T):
            np.add.at(touching, a[inside[b] & ~inside[a]], 1)
        ears = touching >= 2
        if not ears.any():
            return np.flatnonzero(inside)
        inside |= ears


def _rim_loop(faces: np.ndarray, socket: np.ndarray) -> np.ndarray:
    """The socket's rim as one vertex loop, in the order the remaining faces run round it."""

    def directed(f: np.ndarray) -> set[tuple[int, int]]:
        return {
            (int(a), int(b)) for a, b in np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        }

    inner = directed(faces[socket])
    # The socket's edges run by no other socket face: the kept face across runs them reversed.
    boundary = [(b, a) for a, b in inner if (b, a) not in inner]
    after = dict(boundary)
    if len(after) != len(boundary):
        raise ValueError("the eye socket's rim is not one simple loop")
    start = min(after)
    loop = [start]
    while after[loop[-1]] != start:
        loop.append(after[loop[-1]])
        if len(loop) > len(after):
            raise ValueError("the eye socket's rim is not one simple loop")
    if len(loop) != len(after):
        raise ValueError("the eye socket's rim is not one loop")
    return np.array(loop)


def _cap(points: np.ndarray, loop: np.ndarray) -> np.ndarray:
    """Triangles spanning the rim `loop`, zipping the upper lid's margin to the lower's.

    The opening is an almond, monotone from one corner to the other along x: the two chains
    between the corners are merged in x order, each step one triangle.
    """
    x = points[loop, 0]
    a, b = int(np.argmin(x)), int(np.argmax(x))
    rolled = np.roll(loop, -a)
    k = (b - a) % len(loop)
    one = list(rolled[: k + 1])  # corner a -> corner b one way round
    two = [*rolled[k:], rolled[0]]  # corner b -> corner a the other way
    two = two[::-1]  # both chains now run from corner a to corner b
    tris = []
    i = j = 0
    while i < len(one) - 1 or j < len(two) - 1:
        step_one = j == len(two) - 1 or (
            i < len(one) - 1 and points[one[i + 1], 0] <= points[two[j + 1], 0]
        )
        if step_one:
            tris.append((one[i], two[j], one[i + 1]))
            i += 1
        else:
            tris.append((one[i], two[j], two[j + 1]))
            j += 1
    # `one` runs the way the kept faces go round the hole, `two` against it: each triangle
    # runs its rim edge opposite to the kept face across it, so the cap faces outward.
    tris = [t for t in tris if len(set(t)) == 3]  # the first and last steps meet at a corner
    return np.array(tris, dtype=np.int32)


def eye_caps(
    points: np.ndarray, faces: np.ndarray, eyes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(sorted ids of the socket faces behind the eye points `eyes` (2, 3), the cap triangles
    that replace them), in the order `capped_faces` takes them.

    `points` is the rest template (metres, facing +Z).
    """
    faces = np.asarray(faces, dtype=np.int32)
    sockets = [socket_faces(points, faces, eye) for eye in np.asarray(eyes)]
    caps = [_cap(points, _rim_loop(faces, s)) for s in sockets]
    return np.sort(np.concatenate(sockets)).astype(np.int32), np.concatenate(caps)


def capped_faces(faces: np.ndarray, sockets: np.ndarray, caps: np.ndarray) -> np.ndarray:
    """`faces` without the faces `sockets`, then `caps`: a closed surface over the same
    vertices (the sockets' inner vertices are left unused)."""
    keep = np.ones(len(faces), bool)
    keep[sockets] = False
    return np.ascontiguousarray(np.concatenate([faces[keep], caps]), dtype=np.int32)


def template_eye_caps(template: Template) -> tuple[np.ndarray, np.ndarray]:
    """`eye_caps` of `template`'s default body at its eye landmarks: what
    tools/make_template_data.py ships as the template's `eye_sockets` and `eye_caps`."""
    body = template.shape()
    eyes = default_body_landmarks(template).vertex[[INDEX["left_eye"], INDEX["right_eye"]]]
    return eye_caps(body.points, template.faces, body.points[eyes])


@cache
def closed_template_faces() -> np.ndarray:
    """The template's faces with both eyes closed, for the template's views: its sockets and
    caps are found when the template data is made (`template_eye_caps`, ~0.3 s that every
    process paid before: tools/BENCHMARKS.md); read-only."""
    template = load_template()
    faces = capped_faces(template.faces, template.eye_sockets, template.eye_caps)
    faces.setflags(write=False)
    return faces
