"""The fit's view of the template: only the vertices its residuals read, batched over shapes.

The fit's residuals need the joint frames, the landmark vertices and the silhouette sample
vertices, not the whole 13k-vertex mesh. `FitVertices` is that subset (plus the bone-end
vertices the heads and tails are averaged from, and floor / crown candidates for the floor
offset and the body's height), shaped exactly with `Template.shaped_subset` or through a
linear model around a point (`ShapeModel`). `Rest` carries S shapes' rest frames at once, so
a forward-difference Jacobian's shape columns are evaluated in the same batched call as its
pose and camera columns. Values equal `Template.shape(...)` restricted to the subset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exporter.body import fit_prior as fp
from exporter.body.rig import rigid_inverse
from exporter.body.template import OBJ_TO_METRES, Template

#: Floor and crown candidates: body vertices within this height (m) of the default body's
#: lowest / highest point (the soles and the top of the skull, whatever the shape).
EXTREME_BAND = 0.01


@dataclass(frozen=True)
class Rest:
    """Rest-pose rig and subset vertices of S shapes (leading axis S)."""

    points: np.ndarray  # (S, U, 3) rest positions of the subset, world convention
    rest_world: np.ndarray  # (S, J, 4, 4)
    rest_local: np.ndarray  # (S, J, 4, 4)
    bind_inverse: np.ndarray  # (S, J, 4, 4) inverse rest frames (for skinning)
    height: np.ndarray  # (S,) top of the body (m above the floor)


def rodrigues(v: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation matrices of rotation vectors (…, 3)."""
    theta2 = (v * v).sum(-1)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    k = np.zeros((*v.shape, 3))
    k[..., 0, 1], k[..., 0, 2] = -v[..., 2], v[..., 1]
    k[..., 1, 0], k[..., 1, 2] = v[..., 2], -v[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -v[..., 1], v[..., 0]
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


class Kinematics:
    """Forward kinematics of the joints the fit reads, and their skinning matrices.

    Only the posed joints (`fit_prior.POSE_GROUPS`), the `extra` joints the residuals read
    and their ancestors are evaluated. A joint that is never rotated (hands, fingers, toes)
    moves its vertices exactly as its nearest rotated ancestor does (its skinning matrix
    ``world_parent @ rest_local @ inv(rest_world_parent @ rest_local)`` is the parent's), so
    skin indices are mapped onto that ancestor and its matrix is used.
    """

    def __init__(self, parents: np.ndarray, layout: fp.PoseLayout, extra: np.ndarray):
        parents = np.asarray(parents)
        self.parents = parents
        posed = np.unique(np.concatenate(layout.joints))
        need = set(posed.tolist()) | set(np.asarray(extra).tolist())
        for j in list(need):
            while parents[j] >= 0:
                j = int(parents[j])
                need.add(j)
        self.joints = np.array(sorted(need))  # parents come first
        self.is_posed = np.isin(self.joints, posed)
        # pose vector → rotation vectors of the posed joints (a group's share is equal)
        self.posed = self.joints[self.is_posed]
        self.map = np.zeros((len(self.posed) * 3, layout.size))
        for (a, _), joints, axes in zip(layout.slots, layout.joints, layout.axes, strict=True):
            for j in joints:
                row = 3 * int(np.searchsorted(self.posed, j))
                for col, axis in enumerate(axes):
                    self.map[row + axis, a + col] = 1.0 / len(joints)
        # skinning: every joint stands for its nearest posed ancestor (or the root)
        effective = np.arange(len(parents))
        rotated = set(posed.tolist())
        for j in range(len(parents)):
            if j not in rotated and parents[j] >= 0:
                effective[j] = effective[parents[j]]
        self.movers = np.unique(effective)  # joints whose skinning matrices are computed
        self.mover_of = np.searchsorted(self.movers, effective)  # joint → index in movers
        self._parent_slot = [
            -1 if parents[j] < 0 else int(np.searchsorted(self.joints, parents[j]))
            for j in self.joints
        ]

    def rotations(self, pose: np.ndarray) -> np.ndarray:
        """(B, P, 3, 3) rotations of the posed joints `self.posed` for pose vectors (B, n)."""
        rv = (pose @ self.map.T).reshape(len(pose), len(self.posed), 3)
        return rodrigues(rv)

    def world(self, rest: Rest, which: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(B, J, 4, 4) posed frames (only `self.joints` are filled, others are 0) of pose
        vectors `pose` (B, n) on shapes `which` (B,)."""
        rot = self.rotations(pose)
        local = rest.rest_local[:, self.joints][which]  # (B, N, 4, 4)
        local[:, self.is_posed, :3, :3] = local[:, self.is_posed, :3, :3] @ rot
        world = np.zeros((len(pose), len(self.parents), 4, 4))
        done = np.empty_like(local)
        for k, p in enumerate(self._parent_slot):
            done[:, k] = local[:, k] if p < 0 else done[:, p] @ local[:, k]
        world[:, self.joints] = done
        return world

    def reach(self) -> np.ndarray:
        """(J, n) whether pose component c turns joint j's posed frame (c rotates j or one of
        its ancestors); joints outside `self.joints` are never read."""
        moves = (self.map != 0).reshape(len(self.posed), 3, -1).any(axis=1)  # (P, n)
        out = np.zeros((len(self.parents), self.map.shape[1]), dtype=bool)
        for j in self.joints:
            a = int(j)
            while a >= 0:
                k = np.searchsorted(self.posed, a)
                if k < len(self.posed) and self.posed[k] == a:
                    out[j] |= moves[k]
                a = int(self.parents[a])
        return out

    def skinning_matrices(self, rest: Rest, world: np.ndarray, which: np.ndarray) -> np.ndarray:
        """(B, M, 3, 4) LBS matrices of the movers (index joints with `mover_of`)."""
        m = self.movers
        return (world[:, m] @ rest.bind_inverse[:, m][which])[..., :3, :]


class FitVertices:
    """The subset of kept vertices the fit evaluates, with their skin weights."""

    def __init__(
        self,
        template: Template,
        landmark_ids: np.ndarray,
        sample_ids: np.ndarray,
        kinematics: Kinematics,
    ):
        default = template.shape()
        y = default.points[:, 1]
        floor = np.flatnonzero(y < y.min() + EXTREME_BAND)
        top = np.flatnonzero(y > y.max() - EXTREME_BAND)
        self.ids = np.unique(
            np.concatenate([landmark_ids, sample_ids, template.bone_end_ids, floor, top])
        ).astype(np.int64)
        self.template = template
        self.landmark = np.searchsorted(self.ids, landmark_ids)
        self.sample = np.searchsorted(self.ids, sample_ids)
        self.floor = np.searchsorted(self.ids, floor)
        self.top = np.searchsorted(self.ids, top)
        skin = template.skin(4)
        self._skin = {}
        for name, pos in (("landmark", self.landmark), ("sample", self.sample)):
            vid = self.ids[pos]
            w = np.asarray(skin.weights[vid], dtype=np.float64)
            # the exact float64 partition of unity, as `skinning.skin_points` uses
            mover = kinematics.mover_of[np.asarray(skin.indices[vid])]
            dense = np.zeros((len(vid), len(kinematics.movers)))  # (P, movers) weights
            np.add.at(dense, (np.arange(len(vid))[:, None], mover), w / w.sum(1, keepdims=True))
            self._skin[name] = dense
        parents = np.asarray(template.parents)
        self._child = np.flatnonzero(parents >= 0)
        self._parent = parents[self._child]

    def weighted(self, which_set: str) -> np.ndarray:
        """(P, M) whether each "landmark" or "sample" vertex has skin weight on each mover
        (`Kinematics.movers`)."""
        return self._skin[which_set] != 0

    def shaped(self, s: np.ndarray) -> np.ndarray:
        """(S, U, 3) subset of the shaped points (OBJ units) at slider vectors `s` (S, n)."""
        return self.template.shaped_subset([fp.shape_params(v) for v in s], self.ids)

    def rest(self, shaped: np.ndarray) -> Rest:
        """`Rest` of subset points (S, U, 3) in OBJ units, as `Template.body_from_points`."""
        pts = shaped * OBJ_TO_METRES
        pts[..., 1] -= pts[:, self.floor, 1].min(axis=-1)[:, None]
        _, _, world = self.template.rest_frames(pts, self.ids)
        local = world.copy()
        local[:, self._child] = rigid_inverse(world[:, self._parent]) @ world[:, self._child]
        return Rest(pts, world, local, rigid_inverse(world), pts[:, self.top, 1].max(axis=-1))

    def skin(
        self,
        which_set: str,
        rest: Rest,
        mats: np.ndarray,
        which: np.ndarray,
        subset: np.ndarray | None = None,
    ) -> np.ndarray:
        """(B, P, 3) posed positions of the "landmark" or "sample" vertices (or the `subset`
        of them: indices into that set).

        `mats` (B, M, 3, 4) from `Kinematics.skinning_matrices`, `which` (B,) the shape of
        each pose.
        """
        w = self._skin[which_set]
        pos = self.landmark if which_set == "landmark" else self.sample
        if subset is not None:
            w, pos = w[subset], pos[subset]
        b, m = mats.shape[:2]
        blended = (w @ mats.reshape(b, m, 12)).reshape(b, len(pos), 3, 4)
        p = rest.points[:, pos][which]  # (B, P, 3)
        return np.einsum("bpij,bpj->bpi", blended[..., :3], p) + blended[..., 3]


class ShapeModel:
    """Subset points linear in the sliders around a point `s0` (rebuilt per stage).

    MakeHuman's targets mix piecewise-linearly per slider (and multilinearly across them), so a
    central-difference slope is exact inside a piece and a chord across a breakpoint. The
    final body is always shaped exactly.
    """

    STEP = 0.05

    def __init__(self, verts: FitVertices, s0: np.ndarray):
        self.s0 = s0.copy()
        n = len(s0)
        lo = np.repeat(s0[None], n, axis=0)
        hi = lo.copy()
        i = np.arange(n)
        lo[i, i] = np.maximum(0.0, s0 - self.STEP)
        hi[i, i] = np.minimum(1.0, s0 + self.STEP)
        shaped = verts.shaped(np.concatenate([s0[None], lo, hi]))
        self.p0 = shaped[0]
        grads = (shaped[1 + n :] - shaped[1 : 1 + n]) / (hi[i, i] - lo[i, i])[:, None, None]
        self.grad = np.moveaxis(grads, 0, -1).reshape(-1, n)  # (U * 3, n)

    def points(self, s: np.ndarray) -> np.ndarray:
        """(S, U, 3) subset points at slider vectors `s` (S, n)."""
        d = (s - self.s0) @ self.grad.T
        return self.p0 + d.reshape(len(s), *self.p0.shape)
