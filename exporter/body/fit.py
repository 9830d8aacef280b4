"""Fit the template's shape, pose and a perspective camera to a person's 2D keypoints and mask.

SMPLify-style (Bogo et al. 2016, as Photo Wake-Up §3 uses it), with scipy's bounded
least-squares (`least_squares`, method "trf"):

    E = E_keypoints + E_pose prior + E_shape prior + E_camera prior + E_posture prior
        + E_interpenetration (+ E_silhouette in the last stage)

- keypoints: reprojection error of each canonical keypoint in per cent of the person's
  height, weighted by its confidence, under a robust soft-L1 loss (outliers cost linearly);
- pose prior: rotation of each joint group away from the natural rest pose over its
  stiffness; joint limits are bounds on the same components (`fit_prior.POSE_GROUPS`);
- shape prior: macro sliders away from the average adult, bounded to a plausible adult
  range (`fit_prior.SHAPE_BOUNDS`);
- camera prior: vertical field of view in a soft 15°-50° range with a weak pull towards a
  30° portrait lens, the camera level with the body (`fit_prior.camera_prior`);
- posture prior: pelvis and chest upright and within 15° of the image plane, legs (and knee
  folds) not turned far into depth (`fit_prior.upright_prior`, `tilt_prior`,
  `stance_prior`); a torso drawn as a line (stick figure) also faces the camera
  (`fit_prior.turn_prior`: its close shoulders are not a turn). Without them a drawing's
  big head and short legs are "explained" by a wide-angle camera looking down on a
  crouching template, and the front/back reconstruction becomes a slanted slab; with them
  a drawing keeps larger keypoint residuals instead. A given neck / mid-hip far from its
  pair's midpoint (an AnimatedDrawings "neck" is the base of the head) is left out
  (`MIDPOINT_TOLERANCE`);
- interpenetration: depth by which limb capsules enter the torso or each other;
- silhouette: template vertices outside the mask, mask contour far from the template
  (`fit_silhouette`).

Stages: (1) camera from the torso keypoints, rest pose; (2) upper arms and thighs turned in
the image plane onto their 2D bones, then camera, focal length and pose; (3) shape joins;
(4) shape, camera and pose refined with the silhouette. The gender slider is never fitted
(keypoints carry no evidence for sex): it is given, or neutral (0.5) unless the silhouette's
width ratios clearly favour a female or male body (`fit_gender`), which refits at that
gender; a body of gender 0.5 or more gets the male body's chest relief (`chest_relief`).
Everything is deterministic (no random starts; forward-difference Jacobians with fixed steps).

Speed: the residuals read only what they need (`fit_model`): about 2,100 template
vertices (landmarks, 1,000 silhouette samples, bone ends, floor and crown) shaped through
per-subset target matrices, forward kinematics over the 21 joints the terms use, and a
Jacobian is one batched evaluation of all its probes (shape columns bring their own rest
frames from a per-stage linear model of the shaped vertices; camera columns share the base's
posed body; pose columns that no residual row reads together share a probe, about 46 probes
down to 31, to the bit the same Jacobian; silhouette samples deep inside the mask, whose
inside term is exactly 0, are skipped). The trust-region steps use LSMR on
one BLAS thread. About 0.3 s of CPU per fit on a quiet machine whatever the image size (the
mask is worked on at about 320 px of person height).

Height and camera distance trade off in one image: the absolute height comes mostly from
the shape prior and the proportions, not from the photo.

The body keeps the world convention (upright, facing +Z, feet on y = 0): the camera moves,
and the result is shifted so the posed body's lowest point rests on the floor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cache, lru_cache

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from exporter.body import fit_camera as fc
from exporter.body import fit_model as fm
from exporter.body import fit_prior as fp
from exporter.body import fit_silhouette as fs
from exporter.body.chest_relief import flat_chest
from exporter.body.fit_gender import gender_evidence
from exporter.body.fit_landmarks import MIDPOINT_KEYPOINTS, Landmarks, template_landmarks
from exporter.body.macros import ShapeParams
from exporter.body.skinning import forward_kinematics, posed_locals, skin_points
from exporter.body.template import Body, Template, load_template
from exporter.character import PhotoCamera
from exporter.errors import OperatingRangeError
from exporter.photo.checks import drawn_as_line
from exporter.photo.keypoints import INDEX, KEYPOINT_NAMES, person_height

__all__ = [
    "BodyFit",
    "FitOptions",
    "camera_sanity",
    "fit_body",
    "keypoint_errors",
    "posed_keypoints",
]

#: Fewest keypoints (with confidence > 0, derived neck / mid-hip not counted) a fit needs.
MIN_KEYPOINTS = 8
_DERIVED = {INDEX["neck"], INDEX["mid_hip"]}
_STAGES = ("camera", "pose", "shape", "silhouette")
_UPPER = ("left_shoulder", "right_shoulder", "neck")
_LOWER = ("left_hip", "right_hip", "mid_hip")


@dataclass(frozen=True)
class FitOptions:
    """Weights and switches of the fit (defaults are what the tests and pipeline use)."""

    focal_px: float | None = None  # fixed focal length; None: fitted around the default
    focal_sigma: float = fp.FOCAL_LOG_SIGMA  # prior std of log(focal / default focal)
    #: weight of the camera prior (vertical field of view, camera level with the body) and of
    #: the body's uprightness (pelvis and chest up axes near world up), `fit_prior`
    camera_weight: float = 1.0
    upright_weight: float = 1.0
    robust_scale: float = 2.0  # soft-L1 scale of keypoint errors, % of person height
    pose_weight: float = 0.5
    shape_weight: float = 0.6
    penetration_weight: float = 3.0
    fit_shape: bool = True
    #: gender slider (0 female … 1 male); None: neutral 0.5 unless the silhouette's
    #: proportions give evidence (`fit_gender.gender_evidence`)
    gender: float | None = None
    use_silhouette: bool = True
    silhouette_weight: float = 2.0
    contour_weight: float = 0.5
    contour_scale: float = 1.5  # soft-L1 scale of the contour distances, % of height
    #: function evaluations (each with one batched Jacobian) of the camera, pose, shape and
    #: silhouette stages
    max_evaluations: tuple[int, int, int, int] = (15, 20, 15, 15)


@dataclass(frozen=True)
class BodyFit:
    """The fitted template: shaped rest body, its pose, the posed mesh and the photo camera."""

    params: ShapeParams
    body: Body  # shaped, rest pose
    rotations: np.ndarray  # (J, 3, 3) per-joint rotations (posed_locals convention)
    root_translation: np.ndarray  # (3,)
    posed_world: np.ndarray  # (J, 4, 4)
    points: np.ndarray  # (V, 3) posed mesh, world
    camera: PhotoCamera  # full-resolution image
    residuals: dict = field(default_factory=dict)


def posed_keypoints(fit: BodyFit, landmarks: Landmarks | None = None) -> np.ndarray:
    """(K, 3) world positions of the canonical keypoints on the fitted, posed body."""
    lm = landmarks or template_landmarks()
    b = fit.body
    return lm.positions(b.points, b.skin, b.rest_world, fit.posed_world)


def keypoint_errors(fit: BodyFit, keypoints: np.ndarray) -> np.ndarray:
    """(K,) pixel distance of each projected template keypoint to `keypoints` (nan: missing)."""
    xy = fit.camera.project(posed_keypoints(fit))
    err = np.linalg.norm(xy - keypoints[:, :2], axis=1)
    return np.where(keypoints[:, 2] > 0, err, np.nan)


def _soft_l1_factor(norm: np.ndarray, scale: float) -> np.ndarray:
    """Factor turning residuals of size `norm` into ones whose square is the soft-L1 cost."""
    z = (norm / scale) ** 2
    rho = 2.0 * (np.sqrt(1.0 + z) - 1.0)
    return np.sqrt(rho / np.maximum(z, 1e-18))


class _Problem:
    """Residuals of one subject for packed vectors x = [camera 6 | log focal | pose | shape]."""

    def __init__(self, template: Template, keypoints: np.ndarray, mask, size, options):
        self.t = template
        self.o = options
        self.lm = template_landmarks()
        self.layout = fp.pose_layout(template.names)
        self.kp = keypoints.astype(np.float64)
        self.present = np.flatnonzero(self.kp[:, 2] > 0)
        self.width, self.height = size
        self.principal = (self.width / 2.0, self.height / 2.0)
        self.f0 = options.focal_px or fc.default_focal(self.width, self.height)
        px = person_height(keypoints.astype(np.float32))
        if px <= 0 and mask is not None and mask.any():
            ys = np.flatnonzero(mask.any(1))
            px = float(ys[-1] - ys[0] + 1)
        self.person_px = max(px, 1.0)
        self.sil = (
            fs.silhouette_target(mask, self.person_px)
            if mask is not None and options.use_silhouette
            else None
        )
        self.lm_rows = self.lm.vertex_rows
        self.verts = _fit_vertices(template)
        self.kin = _kinematics(template)
        self.upright = np.array([template.names.index(n) for n in fp.UPRIGHT_JOINTS])
        #: a stick figure's torso: held facing the camera (`fit_prior.turn_prior`)
        self.drawn_torso = mask is not None and drawn_as_line(keypoints, mask)
        self.legs = fp.leg_segments(template.names)
        # which pose components each residual row can read (`pose_dependency`)
        # (J, n_pose): components turning a joint's frame, and moving its position (a
        # joint's own rotation does not move it)
        self.reach = self.kin.reach()
        parents = np.asarray(template.parents)
        self.moves = np.where((parents >= 0)[:, None], self.reach[parents], False)
        movers = self.kin.movers
        self.lm_reach = _any_of(self.lm.joint_weights != 0, self.moves)  # (K, n_pose)
        self.lm_reach[self.lm_rows] |= _any_of(self.verts.weighted("landmark"), self.reach[movers])
        self.sample_reach = _any_of(self.verts.weighted("sample"), self.reach[movers])
        self.upright_reach = self.reach[self.upright].any(axis=0)
        self.legs_reach = self.moves[(self.legs.mix != 0).any(axis=0)].any(axis=0)
        rest = np.zeros((1, len(template.names), 4, 4)) + np.eye(4)
        self.prior_rows = (  # rows of the camera, upright + tilt (+ turn) and stance priors
            fp.camera_prior(*np.zeros((3, 1))).shape[-1],
            fp.upright_prior(rest, rest, self.upright).shape[-1]
            + len(self.upright) * (2 if self.drawn_torso else 1),
            fp.stance_prior(np.eye(3)[None], rest, self.legs).shape[-1],
        )
        self.n_pose = self.layout.size
        self.n_shape = len(fp.SHAPE_NAMES)
        self.pose0 = 7
        self.shape0 = 7 + self.n_pose
        self.size = self.shape0 + self.n_shape
        self.gender_slot = fp.SHAPE_NAMES.index("gender")
        self.use_sil = False
        self.kp_rows = self.present
        self.model: fm.ShapeModel | None = None
        self.caps: fp.Capsules | None = None
        self._exact: tuple[bytes, Body, fp.Capsules] | None = None
        self._last: tuple[tuple, fm.Rest] | None = None
        #: during a Jacobian: the contour point → sample vertex matching, and the samples
        #: near or outside the mask boundary (the others' inside terms are 0 and stay 0)
        self.match: np.ndarray | None = None
        self.near: np.ndarray | None = None

    def pose_dependency(self) -> np.ndarray:
        """(R, n_pose) whether each row of `residuals` (this stage's, at the current `near`
        and `match`) can change with each pose component: a superset, so a Jacobian may
        probe pose columns that share no row in one evaluation."""
        n = self.n_pose
        camera, posture, stance = self.prior_rows
        pieces = [
            np.repeat(self.lm_reach[self.kp_rows], 2, axis=0),  # x and y of each keypoint
            np.eye(n, dtype=bool),  # the pose prior
            np.zeros((self.n_shape + camera, n), dtype=bool),
            np.repeat(self.upright_reach[None], posture, axis=0),
            np.repeat(self.legs_reach[None], stance, axis=0),
        ]
        caps = self.caps
        pair_reach = [
            self.moves[[caps.head[i], caps.tail[i], caps.head[j], caps.tail[j]]].any(axis=0)
            for i, j in fp.pair_index(caps.names)
        ]
        pieces.append(np.repeat(np.array(pair_reach), len(fp.SAMPLES), axis=0))
        if self.use_sil and self.sil is not None:
            inside = np.zeros_like(self.sample_reach)
            inside[self.near] = self.sample_reach[self.near]
            pieces += [inside, self.sample_reach[self.match]]
        return np.concatenate(pieces)

    # ---------------------------------------------------------------- model evaluation
    def exact(self, s: np.ndarray) -> tuple[Body, fp.Capsules]:
        """The exactly shaped rest body at sliders `s` and its capsules (last one cached;
        the start shapes are cached across fits)."""
        key = s.tobytes()
        if self._exact is None or self._exact[0] != key:
            start = bool(np.all((s == 0.5) | (np.arange(len(s)) == self.gender_slot)))
            body, caps = (_start_body if start else _shaped_body)(self.t, key)
            self._exact = (key, body, caps)
        return self._exact[1], self._exact[2]

    def start_stage(self, s: np.ndarray, uses_shape: bool) -> None:
        """Shape model and capsules of a stage starting at sliders `s`."""
        self.caps = self.exact(s)[1]
        self.model = fm.ShapeModel(self.verts, s) if uses_shape else None
        self._last = None

    def rest(self, s: np.ndarray) -> fm.Rest:
        """Rest frames and subset points of slider vectors `s` (S, n): exact without a linear
        model (then every row must be the same shape), else interpolated."""
        key = (id(self.model), s.tobytes())
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        if self.model is None:
            shaped = self.verts.shaped(s[:1])
        else:
            shaped = self.model.points(s)
        out = self.verts.rest(shaped)
        self._last = (key, out)
        return out

    def residuals(
        self, x: np.ndarray, rest: fm.Rest, which: np.ndarray, bodies: np.ndarray | None = None
    ) -> np.ndarray:
        """Residual vectors (B, R) of parameter vectors x (B, n); row b has shape `which[b]`
        of `rest`. `bodies` (B,): for each row, a row with the same pose and shape (only
        those rows are posed and skinned: a Jacobian's camera columns share the base's body)."""
        cam, focal = x[:, :6], self.f0 * np.exp(x[:, 6])
        pose = x[:, self.pose0 : self.shape0]
        shape = x[:, self.shape0 :]
        rc = fc.rotation(cam)
        rest_world = rest.rest_world[which]
        everyone = (slice(None), slice(None))
        own, back = everyone if bodies is None else np.unique(bodies, return_inverse=True)
        own_which = which[own]
        world = self.kin.world(rest, own_which, pose[own])
        mats = self.kin.skinning_matrices(rest, world, own_which)
        kp3 = self.lm.joint_points(world[..., :3, 3])
        kp3[:, self.lm_rows] += self.verts.skin("landmark", rest, mats, own_which)
        pen = fp.penetration(self.caps, world) / rest.height[own_which][:, None] * 100.0
        kp3, world, pen = kp3[back], world[back], pen[back]
        rows = self.kp_rows
        err = fc.project(kp3[:, rows], cam, focal, self.principal, rc) - self.kp[rows, :2]
        err /= self.person_px / 100.0
        factor = _soft_l1_factor(np.linalg.norm(err, axis=-1), self.o.robust_scale)
        w = np.sqrt(self.kp[rows, 2]) * factor
        parts = [(err * w[..., None]).reshape(len(x), -1)]
        parts.append(self.o.pose_weight * pose / self.layout.sigma)
        parts.append(self.o.shape_weight * (shape - 0.5) / fp.SHAPE_SIGMA)
        cp = fp.camera_prior(x[:, 6], fc.camera_pitch(rc), fc.vertical_fov(focal, self.height))
        cp[:, 0] *= fp.FOCAL_LOG_SIGMA / self.o.focal_sigma
        parts.append(self.o.camera_weight * cp)
        parts.append(self.o.upright_weight * fp.upright_prior(world, rest_world, self.upright))
        parts.append(self.o.camera_weight * fp.tilt_prior(rc, world, rest_world, self.upright))
        if self.drawn_torso:
            parts.append(self.o.camera_weight * fp.turn_prior(rc, world, rest_world, self.upright))
        parts.append(self.o.camera_weight * fp.stance_prior(rc, world, self.legs))
        parts.append(self.o.penetration_weight * pen)
        if self.use_sil and self.sil is not None:
            pts = self.verts.skin("sample", rest, mats, own_which, self.near)[back]
            xy = fc.project(pts, cam, focal, self.principal, rc)
            k = len(rows)
            out = fs.outside_distance(self.sil, xy)
            out = out * _soft_l1_factor(out, self.o.contour_scale)
            if self.near is not None:
                full = np.zeros((len(x), len(self.verts.sample)))
                full[:, self.near] = out
                out = full
            parts.append(self.o.silhouette_weight * np.sqrt(k / out.shape[-1]) * out)
            if self.match is None:  # the chamfer distance itself
                d = np.stack([fs.contour_distance(self.sil, q)[0] for q in xy])
            else:  # fixed nearest points: the chamfer's derivative (envelope theorem)
                m = self.match if self.near is None else np.searchsorted(self.near, self.match)
                d = fs.matched_distance(self.sil, xy, m)
            d = d * _soft_l1_factor(d, self.o.contour_scale)
            parts.append(self.o.contour_weight * np.sqrt(k / d.shape[-1]) * d)
        return np.concatenate(parts, axis=1)

    def posed_world(self, x: np.ndarray, rest: fm.Rest) -> np.ndarray:
        """(J, 4, 4) posed frames of parameter vector `x` (n,) on the first shape of `rest`
        (the joints of `fit_model.Kinematics`; others are 0)."""
        return self.kin.world(rest, np.zeros(1, np.int64), x[None, self.pose0 : self.shape0])[0]

    def contour_match(self, x: np.ndarray, rest: fm.Rest) -> tuple[np.ndarray, np.ndarray]:
        """At `x` (first shape of `rest`): the index of the projected sample vertex nearest to
        each contour point, and the sorted indices of the samples a Jacobian needs (those
        near or outside the mask boundary, and the matched ones)."""
        which = np.zeros(1, dtype=np.int64)
        world = self.posed_world(x, rest)[None]
        pts = self.verts.skin("sample", rest, self.kin.skinning_matrices(rest, world, which), which)
        xy = fc.project(pts[0], x[:6], self.f0 * np.exp(x[6]), self.principal)
        match = fs.nearest(self.sil, xy)
        near = np.union1d(np.flatnonzero(fs.near_boundary(self.sil, xy)), match)
        return match, near

    # ---------------------------------------------------------------- solving
    def solve(self, x: np.ndarray, active: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev):
        """Minimise over the components `active` of x (others fixed); returns (x, result).

        The Jacobian is a forward difference evaluated in one batched call: poses and
        cameras batch through FK and skinning, shape columns bring their own rest frames
        (from the stage's linear shape model).
        """
        x = x.copy()
        act = np.flatnonzero(active)
        lo_a, hi_a = lo[act], hi[act]
        is_shape = act >= self.shape0
        steps = np.where(is_shape, 1e-3, 1e-5)

        def full(z: np.ndarray) -> np.ndarray:
            y = np.repeat(x[None], len(z), axis=0)
            y[:, act] = z
            return y

        def fun(z):
            y = full(z[None])
            return self.residuals(y, self.rest(y[:, self.shape0 :]), np.zeros(1, np.int64))[0]

        is_pose = (act >= self.pose0) & ~is_shape
        shape_cols = np.flatnonzero(is_shape)

        def jac(z):
            h = np.where(z + steps <= hi_a, steps, -steps)
            base = full(z[None])
            # one shape per shape column (and the base); every other probe has the base's
            shapes = np.repeat(base[:, self.shape0 :], 1 + len(shape_cols), axis=0)
            shapes[1 + np.arange(len(shape_cols)), act[shape_cols] - self.shape0] += h[shape_cols]
            rest = self.rest(shapes)
            if self.use_sil and self.sil is not None:
                self.match, self.near = self.contour_match(base[0], rest)
            # pose columns that no residual row reads together share a probe; each row of
            # a probe then changes with one of its columns only, so its difference is that
            # column's, to the bit, as if probed alone
            dependency = self.pose_dependency()[:, act[is_pose] - self.pose0]
            group = np.arange(len(act))
            groups = _probe_groups(dependency.tobytes(), dependency.shape[1])
            group[is_pose] = np.flatnonzero(is_pose)[groups]
            probe_of = np.unique(group, return_inverse=True)[1] + 1
            probes = np.repeat(z[None], probe_of.max() + 1, axis=0)
            probes[probe_of, np.arange(len(act))] += h
            y = full(probes)
            which = np.zeros(len(y), dtype=np.int64)
            which[probe_of[shape_cols]] = 1 + np.arange(len(shape_cols))
            bodies = np.arange(len(y))
            bodies[probe_of[act < self.pose0]] = 0  # camera columns: the base's body
            f = self.residuals(y, rest, which, bodies)
            self.match = self.near = None
            out = (f[probe_of] - f[0]) / h[:, None]
            out[is_pose] = np.where(dependency.T, out[is_pose], 0.0)
            return out.T

        z0 = np.clip(x[act], lo_a, hi_a)
        res = least_squares(
            fun,
            z0,
            jac=jac,
            bounds=(lo_a, hi_a),
            method="trf",
            # LSMR, not "exact" SVD steps: those are 25 % faster on one BLAS thread but end in
            # worse drawing fits (ad_char2/3) at these evaluation budgets
            tr_solver="lsmr",
            x_scale="jac",
            max_nfev=max_nfev,
            ftol=1e-5,
            xtol=1e-7,
            gtol=1e-7,
        )
        x[act] = res.x
        return x, res


#: Limbs started by turning them in the image plane onto their keypoints (joint, from, to).
_LIMB_STARTS = (
    ("upperarm_l", "left_shoulder", "left_elbow"),
    ("upperarm_r", "right_shoulder", "right_elbow"),
    ("thigh_l", "left_hip", "left_knee"),
    ("thigh_r", "right_hip", "right_knee"),
)


def _any_of(rows: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(R, n) whether any joint a row reads (`rows` (R, J)) is turned by each component."""
    return (rows.astype(np.float64) @ reach) > 0


@lru_cache(maxsize=1)
def _probe_groups(dependency: bytes, columns: int) -> np.ndarray:
    """(n,) a probe number per column of a (R, n) bool dependency (its bytes and n), no two
    columns of a probe sharing a row (greedy in column order: deterministic). The last one
    is kept: a stage without the silhouette asks the same at every Jacobian."""
    dep = np.frombuffer(dependency, dtype=bool).reshape(-1, max(columns, 1))[:, :columns]
    dep = dep.astype(np.float64)
    conflict = ((dep.T @ dep) > 0).tolist()
    group: list[int] = []
    for c in range(columns):
        taken = {group[d] for d in range(c) if conflict[c][d]}
        group.append(next(g for g in range(columns) if g not in taken))
    return np.array(group, dtype=np.int64)


def _shaped_body(template: Template, key: bytes) -> tuple[Body, fp.Capsules]:
    """The rest body at the slider vector with bytes `key`, and its capsules."""
    body = template.shape(fp.shape_params(np.frombuffer(key, dtype=np.float64)))
    return body, fp.capsules(body)


#: the fit's start shapes (every slider 0.5 but a given gender) recur in every fit
_start_body = lru_cache(maxsize=4)(_shaped_body)


@cache
def _fit_vertices(template: Template) -> fm.FitVertices:
    """The vertex subset the residuals read: landmark vertices and silhouette samples."""
    lm = template_landmarks()
    return fm.FitVertices(
        template,
        lm.vertex[lm.vertex_rows],
        fs.vertex_sample(template.vertex_count),
        _kinematics(template),
    )


@cache
def _kinematics(template: Template) -> fm.Kinematics:
    """FK over the joints the residuals read: posed ones, landmark joints, capsule ends,
    upright and leg joints."""
    names = template.names
    lm = template_landmarks()
    caps = [j for pair in fp.LIMBS.values() for j in pair[:2]] + list(fp.TORSO_CAPSULE)
    legs = [j for a, b, _ in fp.LEG_SEGMENTS for j in (*a, *b)]
    extra = [names.index(j) for j in (*caps, *fp.UPRIGHT_JOINTS, *legs)]
    extra += np.flatnonzero(lm.joint_weights.any(axis=0)).tolist()
    return fm.Kinematics(template.parents, fp.pose_layout(names), np.array(extra))


def _limb_start(prob: _Problem, x: np.ndarray, kp: np.ndarray, lo, hi) -> np.ndarray:
    """Start each upper limb turned about the camera's view axis onto its 2D bone direction.

    Local descent from the rest A-pose reaches raised arms or wide legs through
    implausible twists; one in-image turn per limb (deterministic, cheap) puts it in the
    right basin. The turn Q (world) is the local rotation ``Rw^T Q Rw`` of the joint with
    rest frame Rw; components outside the group's axes are dropped, bounds are kept.
    """
    x = x.copy()
    parents = prob.t.parents
    cam, focal = x[:6], prob.f0 * np.exp(x[6])
    rc = fc.rotation(cam)
    view = rc.T @ np.array([0.0, 0.0, 1.0])  # towards the camera, world
    world = prob.posed_world(x, prob.rest(x[None, prob.shape0 :]))
    names = prob.t.names
    for joint, a, c in _LIMB_STARTS:
        ka, kc = kp[INDEX[a]], kp[INDEX[c]]
        if ka[2] <= 0 or kc[2] <= 0:
            continue
        j = names.index(joint)
        child = int(np.flatnonzero(parents == j)[0])
        ends = fc.project(world[[j, child], :3, 3], cam, focal, prob.principal)
        d0, d1 = ends[1] - ends[0], kc[:2] - ka[:2]
        angle = np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0])  # image (y down)
        angle = (angle + np.pi) % (2 * np.pi) - np.pi
        if abs(angle) < np.radians(20):
            continue
        q = Rotation.from_rotvec(-angle * view).as_matrix()  # y down: image turns are mirrored
        rw = world[j, :3, :3]
        local = Rotation.from_matrix(rw.T @ q @ rw).as_rotvec()
        g = next(k for k, grp in enumerate(fp.POSE_GROUPS) if grp.joints == (joint,))
        s0, s1 = prob.layout.slots[g]
        x[7 + s0 : 7 + s1] = local[list(prob.layout.axes[g])]
    return np.clip(x, lo, hi)


#: A neck or mid-hip keypoint further than this (% of the person's height) from the
#: midpoint of its shoulders or hips follows another definition than the template's (an
#: AnimatedDrawings "neck" is the base of the head) and is left out of the fit.
MIDPOINT_TOLERANCE = 6.0


def _drop_inconsistent(kp: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """`kp` without derived keypoints that disagree with their pair's midpoint, and their names.

    The template places neck and mid-hip exactly at the shoulders' and hips' midpoints
    (`fit_landmarks.MIDPOINT_KEYPOINTS`); a given point far from that midpoint cannot be met
    by any pose and would drag the torso (or the camera) towards an implausible tilt.
    """
    out = kp.copy()
    dropped = []
    px = max(float(person_height(kp)), 1.0)
    for name, (a, b) in MIDPOINT_KEYPOINTS.items():
        k, ka, kb = kp[INDEX[name]], kp[INDEX[a]], kp[INDEX[b]]
        if k[2] <= 0 or ka[2] <= 0 or kb[2] <= 0:
            continue
        off = np.linalg.norm(k[:2] - 0.5 * (ka[:2] + kb[:2])) / px * 100.0
        if off > MIDPOINT_TOLERANCE:
            out[INDEX[name], 2] = 0.0
            dropped.append(name)
    return out, tuple(dropped)


def _check_keypoints(kp: np.ndarray) -> None:
    present = [i for i in range(len(KEYPOINT_NAMES)) if kp[i, 2] > 0 and i not in _DERIVED]
    upper = [n for n in _UPPER if kp[INDEX[n], 2] > 0]
    lower = [n for n in _LOWER if kp[INDEX[n], 2] > 0]
    if len(present) < MIN_KEYPOINTS or not upper or not lower:
        missing = [n for i, n in enumerate(KEYPOINT_NAMES) if kp[i, 2] <= 0]
        raise OperatingRangeError(
            f"only {len(present)} body keypoints found (the fit needs at least {MIN_KEYPOINTS}, "
            "including a shoulder and a hip); missing: "
            + ", ".join(missing)
            + ". Photo Wake-Up needs a whole, visible person; add the keypoints with "
            "--annotations"
        )


@cache
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread():
    """Context limiting BLAS/LAPACK to one thread: the fit's matrices are small, threaded
    OpenBLAS spins on a busy 2-core machine, and the result must not depend on the thread
    count (the CLI sets OPENBLAS_NUM_THREADS=1, a library caller may not)."""
    return _blas_controller().limit(limits=1, user_api="blas")


def fit_body(subject, template: Template | None = None, options: FitOptions | None = None):
    """Fit the template to a `Subject` (image size, mask and keypoints are used): `BodyFit`.

    Raises OperatingRangeError when too few keypoints are present to constrain the body.

    Examples
    --------
    >>> from exporter.photo import analyze
    >>> fit = fit_body(analyze("photo.jpg").subject)  # doctest: +SKIP
    >>> fit.residuals["silhouette_iou"] > 0.5, fit.params.as_dict()["gender"]  # doctest: +SKIP
    (True, 0.5)
    """
    with _one_blas_thread():
        return _fit_body(subject, template, options)


def _fit_body(subject, template: Template | None, options: FitOptions | None) -> BodyFit:
    started = time.perf_counter()
    options = options or FitOptions()
    template = template or load_template()
    kp = np.asarray(subject.keypoints, dtype=np.float32)
    _check_keypoints(kp)
    kp, dropped = _drop_inconsistent(kp)
    h, w = subject.mask.shape if subject.mask is not None else subject.image.shape[:2]
    prob = _Problem(template, kp, subject.mask, (w, h), options)

    n = prob.size
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    lo[6], hi[6] = (-1e-9, 1e-9) if options.focal_px else (-1.0, 1.0)
    lo[prob.pose0 : prob.shape0], hi[prob.pose0 : prob.shape0] = prob.layout.low, prob.layout.high
    sb = np.array([fp.SHAPE_BOUNDS[s] for s in fp.SHAPE_NAMES])
    lo[prob.shape0 :], hi[prob.shape0 :] = sb[:, 0], sb[:, 1]

    x = np.zeros(n)
    x[prob.shape0 :] = 0.5
    gi = prob.shape0 + fp.SHAPE_NAMES.index("gender")
    if options.gender is not None:
        x[gi] = float(np.clip(options.gender, 0.0, 1.0))
    rb = prob.exact(x[prob.shape0 :])[0]
    rest_kp = prob.lm.positions(rb.points, rb.skin, rb.rest_world, rb.rest_world)
    x[:6] = fc.initial_camera(kp, rest_kp, prob.f0, prob.principal)

    idx = np.arange(n)
    cam = idx < 6
    camf = idx < (6 if options.focal_px else 7)
    pose = (idx >= prob.pose0) & (idx < prob.shape0)
    shape = (idx >= prob.shape0) & (idx != gi)
    stages: list[tuple[str, np.ndarray, bool]] = [
        ("camera", cam, False),
        ("pose", camf | pose, False),
    ]
    if options.fit_shape:
        stages.append(("shape", camf | pose | shape, False))
    if prob.sil is not None:
        stages.append(("silhouette", camf | pose | (shape if options.fit_shape else False), True))
    report: dict = {}
    for name, active, sil in stages:
        prob.use_sil = sil
        prob.kp_rows = (
            np.array([INDEX[k] for k in fc.TORSO if kp[INDEX[k], 2] > 0])
            if name == "camera"
            else prob.present
        )
        if name == "pose":
            x = _limb_start(prob, x, kp, lo, hi)
        prob.start_stage(x[prob.shape0 :], bool(active[prob.shape0 :].any()))
        x, res = prob.solve(x, active, lo, hi, options.max_evaluations[_STAGES.index(name)])
        report[name] = {"cost": float(res.cost), "evaluations": int(res.nfev)}

    fit = _result(prob, x, kp, subject.mask, report, time.perf_counter() - started)
    fit.residuals["dropped_keypoints"] = list(dropped)
    if options.gender is None:
        evidence = gender_evidence(fit, template, kp, subject.mask)
        if evidence.verdict != "none":
            fit = _fit_body(subject, template, replace(options, gender=evidence.gender))
        fit.residuals["gender_evidence"] = evidence.report()
    return fit


def _result(prob: _Problem, x, kp, mask, stages: dict, seconds: float) -> BodyFit:
    cam, focal = x[:6], prob.f0 * np.exp(x[6])
    pose, shape = x[prob.pose0 : prob.shape0], x[prob.shape0 :]
    params = fp.shape_params(shape)
    body = prob.t.shape(params)
    if params.gender >= 0.5:  # no evidence for a bust: the male body's chest relief
        body = flat_chest(body, prob.t)
    rotations = prob.layout.rotations(pose)
    world0 = forward_kinematics(body.parents, posed_locals(body.rest_local, rotations))
    points0 = skin_points(body.points, body.skin, body.rest_world, world0)
    # rest the posed body on the floor; the camera moves with it, the image is unchanged
    root = np.array([0.0, -float(points0[:, 1].min()), 0.0])
    world = forward_kinematics(body.parents, posed_locals(body.rest_local, rotations, root))
    points = points0 + root
    camera = fc.photo_camera(cam, focal, prob.width, prob.height, offset=root)
    fit = BodyFit(params, body, rotations, root, world, points, camera)
    err = keypoint_errors(fit, kp)
    present = np.isfinite(err)
    residuals = {
        "keypoint_px": {
            KEYPOINT_NAMES[i]: round(float(err[i]), 3) for i in np.flatnonzero(present)
        },
        "mean_px": float(np.nanmean(err)),
        "person_height_px": float(prob.person_px),
        "mean_percent_height": float(np.nanmean(err) / prob.person_px * 100.0),
        "max_percent_height": float(np.nanmax(err) / prob.person_px * 100.0),
        "penetration_mm": float(fp.penetration(fp.capsules(body), world).max() * 1000.0),
        "focal_px": float(focal),
        **camera_sanity(camera, body, world),
        "stages": stages,
        "seconds": round(seconds, 3),
    }
    if mask is not None and mask.any():
        residuals.update(silhouette_overlap(points, body.faces, camera, mask))
    return BodyFit(params, body, rotations, root, world, points, camera, residuals)


def camera_sanity(camera: PhotoCamera, body: Body, posed_world: np.ndarray) -> dict:
    """Plausibility numbers of a fitted camera and body (degrees).

    - ``camera_fov_deg``: vertical field of view;
    - ``camera_pitch_deg``: world up out of the image plane (a level camera: 0);
    - ``body_tilt_deg``: the body's up axis (the chest frame's, posed) out of the image plane,
      i.e. how far the camera looks down on (or up at) the torso;
    - ``body_lean_deg``: the pelvis's and the chest's up axes from world up (the larger).
    """
    rot = np.linalg.inv(camera.world_from_camera)[:3, :3]
    chest = body.names.index(fp.UPRIGHT_JOINTS[-1])
    up = posed_world[chest, :3, :3] @ body.rest_world[chest, :3, :3].T @ np.array([0.0, 1, 0])
    lean = max(
        fp.body_lean(posed_world, body.rest_world, body.names.index(n)) for n in fp.UPRIGHT_JOINTS
    )
    return {
        "camera_fov_deg": float(fc.vertical_fov(camera.focal_px, camera.height)),
        "camera_pitch_deg": float(np.degrees(fc.camera_pitch(rot))),
        "body_tilt_deg": float(np.degrees(abs(fc.out_of_plane(rot, up)))),
        "body_lean_deg": lean,
    }


def silhouette_overlap(points, faces, camera: PhotoCamera, mask: np.ndarray) -> dict:
    """IoU of the template silhouette with `mask`, and the share of template pixels outside it.

    Rendered at the silhouette stage's working resolution (about 320 px of person).
    """
    import cv2

    from exporter.maps.raster import rasterize
    from exporter.maps.silhouette import mask_iou

    ys = np.flatnonzero(mask.any(1))
    scale = min(1.0, fs.WORK_HEIGHT / max(float(ys[-1] - ys[0] + 1), 1.0))
    h, w = mask.shape
    sw, sh = max(1, round(w * scale)), max(1, round(h * scale))
    small = camera.cropped(0.0, 0.0, sw / w, sw, sh)
    tmask = rasterize(points, faces, small).mask
    m = cv2.resize(mask.astype(np.uint8) * 255, (sw, sh), interpolation=cv2.INTER_AREA) >= 128
    return {
        "silhouette_iou": mask_iou(tmask, m),
        "template_outside_mask": float((tmask & ~m).sum() / max(tmask.sum(), 1)),
    }
