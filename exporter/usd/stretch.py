"""How far a written character's mesh edges stretch in motion, as UsdSkel skins them.

Where the photo shows a limb touching the body, one connected mesh can have its two sides
skinned to bones that move apart: the edges across the contact stretch into a tear, while
every vertex stays close to its own bone, so the per-vertex `clip_max_deviation_m` cannot see
it. This measures the asset consumers get: each SkelAnimation of the stage is bound in turn
on the stage's session layer (the file is not modified), every skinned mesh is skinned by
UsdSkel at `SAMPLES` evenly spaced times of the clip, and each edge's posed length is compared
with its bind length. Vertices split at UV seams (same bind position) are welded first, so a
seam is not an edge. Lengths are in centimetres whatever the stage's metersPerUnit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel, Vt

from exporter.body.parts import PART_NAMES
from exporter.errors import InputError
from exporter.geometry import unique_edges, weld_ids
from exporter.usd.reader import open_stage

SAMPLES = 24  # times per clip, first and last frame included
OVER_CM = 5.0  # an edge lengthened by more than this counts in `edges_over_5cm`
WARN_CM = 6.0  # `StretchReport.warning` above this: a visible tear
WELD = 1e-6  # weld tolerance, relative to the bind mesh's bounding-box diagonal
PART_LABELS = "wakeup:partLabels"


@dataclass(frozen=True)
class ClipStretch:
    """The worst edge stretching of one clip.

    `time_code` is the stage time of the worst sample, `clip_time` its time in seconds from
    the clip's first sample; `parts` are the body-part labels of the worst edge's ends (None
    when the mesh has none), `bones` the most-weighted joint of each end.
    """

    clip: str
    max_edge_elongation_cm: float
    edges_over_5cm: int
    edges: int
    time_code: float
    clip_time: float
    mesh: str
    parts: tuple[str, str] | None
    bones: tuple[str, str]

    def to_dict(self) -> dict:
        return {
            "max_edge_elongation_cm": round(self.max_edge_elongation_cm, 2),
            "edges_over_5cm": self.edges_over_5cm,
            "edges": self.edges,
            "time_code": round(self.time_code, 4),
            "clip_time": round(self.clip_time, 4),
            "mesh": self.mesh,
            "parts": list(self.parts) if self.parts else None,
            "bones": list(self.bones),
        }


@dataclass(frozen=True)
class StretchReport:
    """`ClipStretch` of every clip of one asset, in stage order."""

    asset: str
    clips: tuple[ClipStretch, ...]

    def to_dict(self) -> dict:
        """{clip name: ClipStretch.to_dict()}."""
        return {c.clip: c.to_dict() for c in self.clips}

    def worst(self) -> ClipStretch | None:
        return max(self.clips, key=lambda c: c.max_edge_elongation_cm, default=None)

    def warning(self, limit_cm: float = WARN_CM) -> str | None:
        """One line naming the clips whose edges stretch by more than `limit_cm`, with the
        worst edge; None when no clip does."""
        over = [c for c in self.clips if c.max_edge_elongation_cm > limit_cm]
        if not over:
            return None
        w = max(over, key=lambda c: c.max_edge_elongation_cm)
        ends = "/".join(w.parts or w.bones)
        listed = ", ".join(f"{c.clip} {c.max_edge_elongation_cm:.1f} cm" for c in over)
        return (
            f"the mesh tears in motion: edges stretch by more than {limit_cm:g} cm in "
            f"{listed} (worst {ends} in {w.clip} at {w.clip_time:.2f} s; "
            f"{w.edges_over_5cm} edges over {OVER_CM:g} cm)"
        )


@dataclass(frozen=True)
class _Target:
    """One skinned mesh, welded: its edges, their bind lengths and the labels of their ends."""

    skinning: UsdSkel.SkinningQuery
    points: Vt.Vec3fArray  # as authored (mesh space)
    to_cm: np.ndarray  # (4, 4) row-vector matrix: skeleton space to stage space, in cm
    edges: np.ndarray  # (E, 2) vertex ids of welded, distinct edges
    bind_cm: np.ndarray  # (E,)
    parts: np.ndarray | None  # (V,) part names
    bones: np.ndarray  # (V,) joint names


def measure_stretch(path: str | Path) -> StretchReport:
    """The `StretchReport` of the USD asset at `path` (.usda, .usdc or .usdz).

    Raises `InputError` when the file cannot be opened or holds no skinned mesh.
    """
    path = Path(path)
    stage = open_stage(path)
    cm = UsdGeom.GetStageMetersPerUnit(stage) * 100.0
    anims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]
    skeletons = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    targets = [_target(skel_q, sk, cm) for skel_q, sk in _skinning(stage)]
    if not targets:
        raise InputError(f"{path.name}: no mesh is skinned to a skeleton")
    clips: list[ClipStretch] = []
    names: set[str] = set()
    for anim in anims:
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            for skel in skeletons:  # the strongest, most local binding: on the Skeleton
                UsdSkel.BindingAPI.Apply(skel).CreateAnimationSourceRel().SetTargets(
                    [anim.GetPath()]
                )
        name = str(anim.GetCustomDataByKey("wakeup:clipName") or anim.GetName())
        name = name if name not in names else str(anim.GetPath())
        names.add(name)
        clips.append(_clip_stretch(name, stage, _skinning(stage), targets))
    return StretchReport(path.name, tuple(clips))


def _skinning(stage: Usd.Stage) -> list[tuple[UsdSkel.SkeletonQuery, UsdSkel.SkinningQuery]]:
    """(skeleton query, skinning query) of every skinned mesh under every SkelRoot, as the
    stage's bindings are now."""
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.TraverseInstanceProxies())
        for binding in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
            skel_q = cache.GetSkelQuery(binding.GetSkeleton())
            for sk in binding.GetSkinningTargets():
                if sk.GetPrim().IsA(UsdGeom.Mesh) and sk.HasJointInfluences():
                    out.append((skel_q, sk))
    return out


def _target(skel_q: UsdSkel.SkeletonQuery, sk: UsdSkel.SkinningQuery, cm: float) -> _Target:
    """One skinned mesh welded and measured in its bind pose, its vertices labelled."""
    mesh = UsdGeom.Mesh(sk.GetPrim())
    points = mesh.GetPointsAttr().Get()
    # skinned points are in skeleton space; the skeleton prim's transform takes them to the
    # stage. At bind, skinning is the geomBindTransform.
    skel_xf = UsdGeom.Xformable(skel_q.GetPrim()).ComputeLocalToWorldTransform(
        Usd.TimeCode.Default()
    )
    to_cm = np.array(skel_xf, np.float64) @ np.diag([cm, cm, cm, 1.0])
    bind = _apply(np.array(sk.GetGeomBindTransform(), np.float64) @ to_cm, points)
    edges = welded_edges(
        bind,
        np.array(mesh.GetFaceVertexCountsAttr().Get(), np.int64),
        np.array(mesh.GetFaceVertexIndicesAttr().Get(), np.int64),
    )
    order = sk.GetJointOrder() or skel_q.GetJointOrder()
    joints = np.array([str(j).rsplit("/", 1)[-1] for j in order])
    idx, w = sk.ComputeVaryingJointInfluences(len(points))
    k = sk.GetNumInfluencesPerComponent()
    heaviest = np.array(w, np.float64).reshape(-1, k).argmax(1)[:, None]
    main = np.take_along_axis(np.array(idx, np.int64).reshape(-1, k), heaviest, 1)[:, 0]
    labels = sk.GetPrim().GetAttribute(PART_LABELS)
    parts = None
    if labels and labels.HasValue():
        names = np.array([*PART_NAMES, "?"])
        lab = np.array(labels.Get(), np.int64)
        parts = names[np.where((lab >= 0) & (lab < len(PART_NAMES)), lab, len(PART_NAMES))]
    return _Target(sk, points, to_cm, edges, _lengths(bind, edges), parts, joints[main])


def _apply(m: np.ndarray, points) -> np.ndarray:
    """Points (N, 3) through the row-vector matrix `m` (Gf's layout)."""
    p = np.array(points, np.float64)
    return p @ m[:3, :3] + m[3, :3]


def _lengths(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    d = points[edges[:, 0]] - points[edges[:, 1]]
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def welded_edges(points: np.ndarray, counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(E, 2) distinct undirected edges of the polygon mesh, vertices closer than `WELD` times
    the bounding-box diagonal merged into their lowest id (seam splits are one vertex)."""
    diag = float(np.linalg.norm(np.ptp(points, axis=0))) if len(points) else 0.0
    rep = weld_ids(points, WELD * max(diag, 1e-12))
    starts = np.cumsum(counts) - counts
    face = np.repeat(np.arange(len(counts)), counts)
    pos = np.arange(len(indices))
    nxt = np.where(pos + 1 == starts[face] + counts[face], starts[face], pos + 1)
    e = np.sort(np.stack([rep[indices], rep[indices[nxt]]], 1), axis=1)
    return unique_edges(e[e[:, 0] != e[:, 1]])


def _clip_stretch(
    name: str,
    stage: Usd.Stage,
    queries: list[tuple[UsdSkel.SkeletonQuery, UsdSkel.SkinningQuery]],
    targets: list[_Target],
) -> ClipStretch:
    """Skin every target at `SAMPLES` times over the bound clip's time samples."""
    samples = sorted({t for skel_q, _ in queries for t in _anim_times(skel_q)})
    samples = samples or [stage.GetStartTimeCode()]
    times = np.linspace(samples[0], samples[-1], SAMPLES if len(samples) > 1 else 1)
    worst = (-np.inf, samples[0], 0, 0)  # elongation, time, target, edge
    over = 0
    for i, ((skel_q, sk), tg) in enumerate(zip(queries, targets, strict=True)):
        if not len(tg.edges):
            continue
        longest = np.full(len(tg.edges), -np.inf)
        for t in times:
            code = Usd.TimeCode(float(t))
            pts = Vt.Vec3fArray(tg.points)
            if not sk.ComputeSkinnedPoints(skel_q.ComputeSkinningTransforms(code), pts, code):
                raise InputError(f"UsdSkel could not skin {sk.GetPrim().GetPath()} at {t}")
            grow = _lengths(_apply(tg.to_cm, pts), tg.edges) - tg.bind_cm
            j = int(grow.argmax())
            if grow[j] > worst[0]:
                worst = (float(grow[j]), float(t), i, j)
            np.maximum(longest, grow, out=longest)
        over += int((longest > OVER_CM).sum())
    grow, t, i, j = worst
    tg = targets[i]
    a, b = tg.edges[j] if len(tg.edges) else (0, 0)
    return ClipStretch(
        clip=name,
        max_edge_elongation_cm=max(grow, 0.0),
        edges_over_5cm=over,
        edges=sum(len(x.edges) for x in targets),
        time_code=t,
        clip_time=(t - samples[0]) / stage.GetTimeCodesPerSecond(),
        mesh=str(tg.skinning.GetPrim().GetPath()),
        parts=None if tg.parts is None else (str(tg.parts[a]), str(tg.parts[b])),
        bones=(str(tg.bones[a]), str(tg.bones[b])),
    )


def _anim_times(skel_q: UsdSkel.SkeletonQuery) -> list[float]:
    anim = skel_q.GetAnimQuery()
    return list(anim.GetJointTransformTimeSamples()) if anim else []
