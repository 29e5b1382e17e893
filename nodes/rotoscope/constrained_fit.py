"""Skeleton-aware solve: fit the whole figure to the traced endpoints in every view.

Per keyframe the unknowns are the root position and the rotation of every solvable
joint; bone lengths are the skeleton's times the figure scale, so the figure stays
connected and rigid. The cost is the reprojection error in pixels of every traced
endpoint (and the root mark) in every view under a robust loss (Huber by default, so a
mis-clicked endpoint cannot drag a whole limb). Hand-entered twists are held fixed and
hand-set joints (editor overrides) are not moved.

Why by hand rather than scipy.optimize.least_squares: that solves one keyframe per call
(~10 ms each), far from the 1,000 keyframes/s interactive use needs. Here every keyframe
is one row of a batch: Levenberg-Marquardt with the analytic Jacobian
    dP/dω_a = ω_a × (P − x_a)   (world-frame rotation ω_a of joint a moves the points it carries)
is built for all keyframes at once in numpy, and the small normal equations (~60 unknowns)
are solved batched by LAPACK; a few iterations from the analytic start converge.

A joint whose twist the traced points cannot show (all points it carries lie on its own
axis) gets only its two swing axes; a hand-twisted link gets its two swing axes *with*
the twist change a shortest-arc swing implies (d·Ω = −(r·a)/(1 + r·d)), so re-imposing
the hand twist after a step stays consistent with the Jacobian.

With the temporal pull on, two priors join the reprojection cost, both in pixel units
and scaled by the tracing noise the residuals show (so clean traces stay exact): the
joint-acceleration pull (temporal.py) and the clip prior on every joint's rotation
relative to its parent, learned from the clip (joint_prior.py), which makes short links
(hands, fingers, feet) follow their parent where their own few pixels say little.

The node `rotoscope.constrained_solve` (constrained_solve.py) runs it on a graph's trace.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph.heap import keep_freed_memory
from nodes.anim.motion import HAND_SET, Pose
from nodes.anim.rig import CameraRig, focal_pixel
from nodes.anim.skeleton import Skeleton
from nodes.anim.small_linalg import cross3
from nodes.anim.trace import TraceKey, segment_stack

from .analytic_solve import FIXED, plan_for
from .hinge_twist import apply_hinges
from .joint_merge import PointMap, point_map
from .joint_prior import estimate as estimate_prior
from .joint_prior import information, local_offsets
from .limb_swaps import fix_swaps, relabel
from .outlier_refit import REFIT_ITERATIONS, second_hypothesis
from .spd_batch import apply_inverse, inverse_cholesky, solve_spd
from .spine_twist import split_spine_twist
from .temporal import (
    movement,
    rotation_residuals,
    second_difference,
    second_difference_diag,
    second_difference_t,
    time_fractions,
)

LOSSES = ("huber", "cauchy", "l2")  # the user's; "gm" (Geman-McClure) is the outlier refit's
REFERENCE_NOISE_PX = 3.0  # tracing noise at which `temporal` is the pull's full weight
# The pull on a joint's angle counts as if it moved a point this far out (the same for
# every joint, so short links, whose traced direction is least certain, are smoothed
# more in angle than long ones: measured better on both walks than each link's length)
ANGLE_LEVER_M = 0.2
# the whole-clip step: an inexact Newton step is enough. CG stops when its preconditioned
# residual is CG_RTOL of the block solution's (a constant forcing term: against 0.01,
# 0.05 moved the means over the 16 bench cases by at most 0.3%, 0.1 by up to 0.7%)
CG_RTOL, CG_MAXITER = 5e-2, 8
OUTLIER_ITERATIONS = 2  # of the redescending refit
OUTLIER_FLOOR_PX = 1.0  # its scale on clean traces (σ ~ 0): sub-pixel errors all count
OUTLIER_REJECT_SIGMAS = 4.0  # then dropped: 3 in 10,000 inliers of Gaussian noise
JOINT_PRIOR_SIGMAS = 3.0  # the clip prior is quadratic out to this Mahalanobis distance
_EYE3 = np.eye(3)  # read only: the small per-call allocations add up over many LM steps
_EYE3.flags.writeable = False


@dataclass(frozen=True)
class ConstrainedParams:
    loss: str = "huber"
    loss_px: float = 5.0  # robust scale: endpoints further off than this count less
    iterations: int = 2
    # figure scale. Metric rigs: actor size / skeleton size (0: 1, the skeleton as it is;
    # `estimate_scale` measures it). Orthogonal rigs: px per metre (0: estimated from the
    # traced link lengths)
    scale: float = 0.0
    temporal: float = 0.0  # weight of the acceleration penalty (0: off), see temporal.py
    temporal_px: float = 2.0  # robust scale of that penalty, pixel-equivalent
    temporal_iterations: int = 3  # Levenberg-Marquardt steps of the whole-clip stage
    # weight of the clip prior on each joint's local rotation (joint_prior.py; with the
    # temporal pull, 0: off)
    joint_prior: float = 1.0
    # after the robust fit, refit with a redescending loss (Geman-McClure) at this many
    # times the residuals' robust noise (0: off): outlying endpoints stop pulling
    outlier_sigmas: float = 6.0
    # where that leaves a doubt (one view's left/right limb swap, a short link turned to
    # hide a miss), hypotheses judged by the neighbouring keyframes (limb_swaps.py,
    # outlier_refit.py): a keyframe's result then reads the others solved with it
    neighbours: bool = True


@dataclass(frozen=True, eq=False)
class ConstrainedResult:
    poses: list[Pose]
    rms_px_start: np.ndarray  # (K,) RMS reprojection error of the initial poses
    rms_px: np.ndarray  # (K,) after the fit
    link_rms_px: np.ndarray  # (K, L) per link (NaN where untraced)
    scale: float
    moved_mm: np.ndarray | None = None  # (K, 2) temporal: mean, max point movement, mm
    noise_px: float = 0.0  # tracing noise per pixel coordinate the residuals imply
    # (K,) that estimate per keyframe, NaN where too few coordinates; noise_px is the
    # median of the finite ones (the node's report keeps it per key across edits)
    noise_per_key_px: np.ndarray | None = None
    outliers: np.ndarray | None = None  # (K,) endpoint observations dropped as outliers
    # twist links: how well each keyframe's traces alone show its twist, degrees (1 σ of
    # the unregularised fit; inf where no traced point shows it: it then follows the
    # priors, its parent and its neighbours in time). Temporal stage only
    twist_sd_deg: dict[str, np.ndarray] | None = None
    # knees and elbows (hinge_twist.py): per hinge (child link), (K,) the twist of its
    # parent link about its own axis that makes it hinge, degrees (NaN: held by hand),
    # (K,) True where the key's own bend showed it (else, bent less than 15°: carried
    # from bent keyframes in a whole-clip fit, left at zero in a per-key one), and (K,)
    # the bend, degrees (the twist's error is about the child's direction error / sin)
    hinge_twist_deg: dict[str, np.ndarray] | None = None
    hinge_bent: dict[str, np.ndarray] | None = None
    hinge_bend_deg: dict[str, np.ndarray] | None = None
    # per hinge whose axis keys with its parent's twist entered showed (hinge_twist.fit_axis):
    # that axis's turn about the parent link from the rest pose's, degrees
    hinge_axis_turn_deg: dict[str, float] | None = None
    # one view's left/right limb swaps undone (limb_swaps): (frame, view, limb)
    swaps: tuple[tuple[int, str, str], ...] = ()
    # (K, L, 2, 3) each traced link's joint and tip, metres, in the initial and the
    # solved poses: the fit's own forward kinematics (the hinge and spine twists leave
    # them as they are), for callers that would otherwise redo it; None with a figure
    # scale other than 1 or an orthogonal rig (the fit's points are then not the poses')
    link_ends_start: np.ndarray | None = None
    link_ends: np.ndarray | None = None

    def report(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "keyframes": len(self.poses), "scale": self.scale, "noise_px": self.noise_px,
            "rms_px_start_mean": _mean(self.rms_px_start), "rms_px_mean": _mean(self.rms_px),
            "per_key": {p.frame: {"rms_px_start": float(self.rms_px_start[k]),
                                  "rms_px": float(self.rms_px[k])}
                        for k, p in enumerate(self.poses)}}
        if self.outliers is not None:
            for k, p in enumerate(self.poses):
                out["per_key"][p.frame]["outliers"] = int(self.outliers[k])
            out["outliers"] = int(self.outliers.sum())
            for p in self.poses:
                out["per_key"][p.frame]["swaps_fixed"] = [
                    {"view": v, "limb": limb} for f, v, limb in self.swaps if f == p.frame]
            out["swaps_fixed"] = len(self.swaps)
        if self.twist_sd_deg:
            for k, p in enumerate(self.poses):
                out["per_key"][p.frame]["twist_sd_deg"] = {
                    n: _finite(sd[k]) for n, sd in self.twist_sd_deg.items()}
            out["twist_hidden"] = sorted(n for n, sd in self.twist_sd_deg.items()
                                         if not np.isfinite(sd).any())
            out["twist_sd_deg_median"] = {n: float(np.median(sd[np.isfinite(sd)]))
                                          for n, sd in self.twist_sd_deg.items()
                                          if np.isfinite(sd).any()}
        if self.hinge_twist_deg:
            for k, p in enumerate(self.poses):
                out["per_key"][p.frame]["hinge_twist_deg"] = {
                    n: _finite(t[k]) for n, t in self.hinge_twist_deg.items()}
                if self.hinge_bend_deg:
                    out["per_key"][p.frame]["hinge_bend_deg"] = {
                        n: _finite(b[k]) for n, b in self.hinge_bend_deg.items()}
            out["hinge_straight"] = {n: int((~b).sum()) for n, b in self.hinge_bent.items()}
            if self.hinge_axis_turn_deg:
                out["hinge_axis_turn_deg"] = dict(self.hinge_axis_turn_deg)
        if self.moved_mm is not None:
            for k, p in enumerate(self.poses):
                out["per_key"][p.frame].update(moved_mm_mean=float(self.moved_mm[k, 0]),
                                               moved_mm_max=float(self.moved_mm[k, 1]))
            out["moved_mm_max"] = float(np.max(self.moved_mm[:, 1])) if len(self.poses) else 0.0
        return out


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _mean(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


# --- the per-skeleton model ------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Model:
    skeleton: Skeleton
    pm: PointMap
    order: np.ndarray  # joints forward kinematics must visit, parents first
    dof: np.ndarray  # (nd,) joints with rotation unknowns
    dof_rigid: np.ndarray  # (nd,) True: no own link (3 axes always)
    dof_three: np.ndarray  # (nd,) twist observable: 3 axes when the twist is free
    axis: np.ndarray  # (nd, 3) rest link axis in the parent frame (0 for rigid joints)
    carries: np.ndarray  # (P, nd) point moved by the dof joint
    slot_point: np.ndarray  # (O,) point observed by each observation slot (2L + 1)
    col_joint: np.ndarray  # (ncol,) dof joint of each rotation unknown
    col_axis: np.ndarray  # (ncol,) which of its (up to) three axes
    col_pairs: tuple[np.ndarray, np.ndarray]  # (c, d) column pairs of the same dof joint
    col_first: np.ndarray  # (nd,) each dof joint's first column (a joint's are adjacent)
    col_three: np.ndarray  # dof joints with a third column (indices into dof)
    # `order` grouped by tree depth: the roots, then (joints, their parents) per depth
    roots: np.ndarray
    levels: tuple[tuple[np.ndarray, np.ndarray], ...]


@lru_cache(maxsize=32)
def _model(skeleton: Skeleton) -> _Model:
    pm = point_map(skeleton)
    plan = plan_for(skeleton)
    parents = skeleton.parents

    def chain(j: int) -> list[int]:  # j and its ancestors
        out = []
        while j >= 0:
            out.append(j)
            j = int(parents[j])
        return out

    need: set[int] = set()
    for p in range(pm.n_points):
        for j in (pm.joint[p], pm.end_of[p], pm.frame[p]):
            if j >= 0:
                need.update(chain(int(j)))
    order = np.array(sorted(need), np.int64)
    carries_all = np.zeros((pm.n_points, len(skeleton)), bool)
    for p in range(pm.n_points):
        if pm.frame[p] >= 0:
            carries_all[p, chain(int(pm.frame[p]))] = True
    dof = [j for j in order if plan.joints[j].kind != FIXED and carries_all[:, j].any()]
    tips = skeleton.tip_offsets
    rigid, three, axis = [], [], []
    for a in dof:
        own = plan.joints[a].kind == "link"
        rigid.append(not own)
        r = tips[a] / np.linalg.norm(tips[a]) if own else np.zeros(3)
        axis.append(r)
        three.append(not own or _twist_observable(skeleton, pm, carries_all, dof, a, r))
    slot = np.concatenate([np.stack([pm.start, pm.tip], axis=1).reshape(-1), [pm.root]])
    # two swing axes per joint, a third where the twist is observable (or no own link)
    col_joint = np.array([d for d, t in enumerate(three) for _ in range(3 if t else 2)],
                         np.int64)
    col_axis = np.array([c for t in three for c in range(3 if t else 2)], np.int64)
    carries = carries_all[:, dof]
    return _Model(skeleton, pm, order, np.array(dof, np.int64), np.array(rigid, bool),
                  np.array(three, bool), np.array(axis).reshape(-1, 3), carries,
                  slot.astype(np.int64), col_joint, col_axis,
                  np.nonzero(col_joint[:, None] == col_joint[None, :]),
                  np.searchsorted(col_joint, np.arange(len(dof))),
                  np.flatnonzero(np.bincount(col_joint, minlength=len(dof)) == 3),
                  *_levels(parents, order))


def _levels(parents: np.ndarray, order: np.ndarray
            ) -> tuple[np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """`order`'s roots, and its other joints by tree depth with their parents."""
    depth: dict[int, int] = {}
    for j in order:  # parents first
        p = int(parents[j])
        depth[int(j)] = 0 if p < 0 else depth[p] + 1
    roots = np.array([j for j, d in depth.items() if d == 0], np.int64)
    levels = []
    for d in range(1, max(depth.values(), default=0) + 1):
        js = np.array([j for j, dj in depth.items() if dj == d], np.int64)
        levels.append((js, parents[js].astype(np.int64)))
    return roots, tuple(levels)


def _twist_observable(sk: Skeleton, pm: PointMap, carries: np.ndarray, dof: list[int],
                      a: int, r: np.ndarray) -> bool:
    """Whether some point a's twist moves lies off a's axis, counting only points not
    re-oriented by a descendant with a free rotation of its own (conservatively: any
    descendant link whose twist may be hand-held passes a's twist on)."""
    rest = sk.rest_positions
    tips = rest + sk.tip_offsets
    for p in np.flatnonzero(carries[:, a]):
        f = int(pm.frame[p])
        between = []
        while f != a and f >= 0:
            between.append(f)
            f = int(sk.parents[f])
        if any(j in dof and not sk.joints[j].twist_link for j in between):
            continue
        pos = tips[pm.end_of[p]] if pm.end_of[p] >= 0 else rest[pm.joint[p]]
        v = pos - rest[a]
        if np.linalg.norm(np.cross(v, r)) > 1e-6 * max(np.linalg.norm(v), 1e-9):
            return True
    return False


# --- projection ------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Views:
    ortho: bool
    M: np.ndarray  # (V, 3, 4) pinhole K[R|t]; orthographic: rows 0-1 are A | b
    px_per_m: np.ndarray  # (V,) focal length in px (pinhole) or px per metre (ortho)


def _views(rig: CameraRig, px_per_m: float) -> _Views:
    if rig.method == "orthogonal":
        M = []
        for cam in rig.cameras:
            A = px_per_m * cam.R[:2]
            b = focal_pixel(rig, cam) - cam.R[:2] @ rig.focal_point
            M.append(np.vstack([np.hstack([A, b[:, None]]), [0, 0, 0, 1.0]]))
        return _Views(True, np.array(M), np.full(len(rig.cameras), px_per_m))
    return _Views(False, np.array([c.P for c in rig.cameras]),
                  np.array([c.K[0, 0] for c in rig.cameras]))


def _project(views: _Views, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, N, 3) -> pixels (K, V, N, 2), depth (K, V, N) (1 for orthographic views, 1
    where behind the camera), in front (K, V, N)."""
    M = views.M
    h = np.matmul(P[:, None], M[None, :, :, :3].transpose(0, 1, 3, 2)) + M[None, :, None, :, 3]
    if views.ortho:
        ones = np.ones(h.shape[:3])
        return h[..., :2], ones, ones.astype(bool)
    z = h[..., 2]
    front = z > 1e-9
    zs = np.where(front, z, 1.0)
    return h[..., :2] / zs[..., None], zs, front


def _pixel_jacobian(views: _Views, u: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """d pixels / d P, (K, V, N, 2, 3), at the projections `u` of depth `depth`."""
    M = views.M
    if views.ortho:
        return np.broadcast_to(M[None, :, None, :2, :3], u.shape + (3,))
    return (M[None, :, None, :2, :3] - u[..., None] * M[None, :, None, 2:3, :3]) \
        / depth[..., None, None]


# --- small batched rotation maths ---------------------------------------------

_UNIT_X, _UNIT_Y, _UNIT_Z = (np.eye(3)[i] for i in range(3))
for _a in (_UNIT_X, _UNIT_Y, _UNIT_Z):
    _a.flags.writeable = False


def _perpendicular_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) unit vectors -> two unit vectors completing an orthonormal frame."""
    other = np.where(np.abs(u[..., :1]) < 0.9, _UNIT_X, _UNIT_Y)
    b1 = cross3(u, other)
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    return b1, cross3(u, b1)


# --- state: local rotations (K, J, 3, 3) and root (K, 3) --------------------

def _fk(model: _Model, Q: np.ndarray, root: np.ndarray, scale: float
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World joint rotations (K, J, 3, 3), joint positions (K, J, 3) and points (K, P, 3)
    (the first two views of one (K, J, 3, 4) array; zero for joints no point needs)."""
    pm = model.pm
    plan = _fk_plan(model, scale)
    K, J = Q.shape[:2]
    # each joint's [W | x] = its parent's [W | x] [[Q, offset], [0, 1]]: one product per
    # tree depth for both, not per joint (and not one for each). The joints in depth
    # order (`plan.order`), so a depth's own rows are one slice: only its parents are
    # gathered, and the product is written in place (the same products, the same bits)
    n = len(plan.order)
    local = np.empty((K, n, 4, 4))
    local[..., :3, :3] = Q[:, plan.order]
    local[..., :3, 3] = plan.offsets
    local[..., 3, :3] = 0.0
    local[..., 3, 3] = 1.0
    Td = np.empty((K, n, 3, 4))
    r = plan.n_roots
    Td[:, :r, :, :3] = local[:, :r, :3, :3]
    Td[:, :r, :, 3:] = root[:, None, :, None]
    for lo, hi, ps in plan.levels:
        np.matmul(Td[:, ps], local[:, lo:hi], out=Td[:, lo:hi])
    T = np.zeros((K, J, 3, 4))
    T[:, plan.order] = Td
    W, x = T[..., :3], T[..., 3]
    P = np.zeros((K, pm.n_points, 3))
    P[:, plan.jp] = x[:, plan.joint_of]
    if len(plan.end_of):
        P[:, plan.tip] = x[:, plan.end_of] + np.einsum("kjab,jb->kja", W[:, plan.end_of],
                                                      plan.tip_off)
    return W, x, P


@dataclass(frozen=True, eq=False)
class _FKPlan:
    """`_fk`'s constants for a model and figure scale."""

    order: np.ndarray  # the joints FK visits, roots first, then by tree depth
    n_roots: int
    # per depth: its slice of `order` (lo, hi) and its joints' parents' places in `order`
    levels: tuple[tuple[int, int, np.ndarray], ...]
    offsets: np.ndarray  # (len(order), 3) each one's offset at this scale
    jp: np.ndarray  # (P,) True: the point is at a joint
    joint_of: np.ndarray  # those points' joints
    tip: np.ndarray  # (P,) True: the point is a link's tip
    end_of: np.ndarray  # those points' links
    tip_off: np.ndarray  # their tip offsets at this scale


@lru_cache(maxsize=64)
def _fk_plan(model: _Model, scale: float) -> _FKPlan:
    sk, pm = model.skeleton, model.pm
    jp = pm.end_of < 0
    e = pm.end_of[~jp]
    order = np.concatenate([model.roots, *(js for js, _ in model.levels)]).astype(np.int64)
    place = {int(j): i for i, j in enumerate(order)}
    levels, lo = [], len(model.roots)
    for js, ps in model.levels:
        levels.append((lo, lo + len(js), np.array([place[int(p)] for p in ps], np.int64)))
        lo += len(js)
    return _FKPlan(order, len(model.roots), tuple(levels), sk.offsets[order] * scale, jp,
                   pm.joint[jp], ~jp, e, sk.tip_offsets[e] * scale)


def _impose_twist(model: _Model, Q: np.ndarray, twist: np.ndarray) -> None:
    """Set the hand-entered twist (K, nd) degrees (NaN: free) about each link's rest axis,
    keeping its direction: Q = swing(r -> Q r) · T(θ), as the analytic solve builds it."""
    ks, ds = np.nonzero(np.isfinite(twist))
    if not len(ks):
        return
    from nodes.anim.rotations import shortest_arc

    joints = model.dof[ds]
    r = model.axis[ds]
    d = np.einsum("nab,nb->na", Q[ks, joints], r)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    swing = Rotation.from_quat(shortest_arc(r, d))
    t = Rotation.from_rotvec(np.deg2rad(twist[ks, ds])[:, None] * r)
    Q[ks, joints] = (swing * t).as_matrix()


def _parent_frames(model: _Model, W: np.ndarray) -> np.ndarray:
    """(K, J, 3, 3) world rotations -> (K, nd, 3, 3) each dof joint's parent's (identity
    for a root)."""
    parents = model.skeleton.parents[model.dof]
    Wp = W[:, np.maximum(parents, 0)]
    Wp[:, parents < 0] = _EYE3
    return Wp


def _basis_masks(model: _Model, twist: np.ndarray
                 ) -> tuple[np.ndarray, bool, np.ndarray, np.ndarray]:
    """What `_bases` reads of the hand-entered twists (K, nd): the held ones, whether
    any is, where a third axis is free, the rigid joints' rows (fixed for a problem)."""
    held = np.isfinite(twist) & ~model.dof_rigid[None]
    three = (model.dof_three[None] & ~held) | model.dof_rigid[None]
    return held, bool(held.any()), three, model.dof_rigid[None].repeat(len(twist), 0)


def _bases(model: _Model, W: np.ndarray, Wp: np.ndarray, twist: np.ndarray,
           frozen: np.ndarray, masks: tuple | None = None) -> np.ndarray:
    """(K, nd, 3, 3) world axes of each dof joint's unknowns (zero columns = not free);
    Wp: `_parent_frames(model, W)`; masks: `_basis_masks(model, twist)`."""
    K, nd = twist.shape
    held, any_held, three, rigid = masks if masks is not None else _basis_masks(model, twist)
    B = np.zeros((K, nd, 3, 3))
    u = np.einsum("knab,nb->kna", W[:, model.dof], model.axis)  # world link direction
    b1, b2 = _perpendicular_basis(np.where(model.dof_rigid[None, :, None], _UNIT_Z, u))
    B[..., 0], B[..., 1] = b1, b2
    if any_held:  # a hand-held twist: the swing axes carry the twist change they imply
        r_w = np.einsum("knab,nb->kna", Wp, model.axis)  # rest axis through the parent
        denom = 1.0 + np.einsum("kni,kni->kn", r_w, u)
        ok = denom > 1e-6
        for c, b in enumerate((b1, b2)):
            coupling = np.where(held & ok, -np.einsum("kni,kni->kn", r_w, b)
                                / np.where(ok, denom, 1), 0.0)
            B[..., c] = b + coupling[..., None] * u
    B[..., 2] = u
    B[rigid] = _EYE3
    B[..., 2] *= three[..., None]
    B[frozen] = 0.0
    return B


@dataclass(frozen=True, eq=False)
class _MomentPlan:
    """`_moment_normal`'s constants for a model. Its 'joints' are the root translation
    (0) and the dof joints (1 + d), three slots each; every unknown is one slot."""

    sets: np.ndarray  # (P, nd + 1) float: the point moves with that joint
    slot: np.ndarray  # (n,) each unknown's slot (3 joint + axis)
    # (n * n,) H's entries as flat places in R (`_moment_normal`) with a zero appended:
    # R_cd where d's joint is c's or below it, R_dc where it is strictly above, the zero
    # where neither joint moves the other's points
    pick: np.ndarray


@lru_cache(maxsize=32)
def _moment_plan(model: _Model) -> _MomentPlan:
    C = np.concatenate([np.ones((model.carries.shape[0], 1), bool), model.carries], axis=1)
    cj = np.concatenate([[0, 0, 0], 1 + model.col_joint])
    ca = np.concatenate([[0, 1, 2], model.col_axis])
    # two joints move a point together only along one chain, so the points both move
    # are the deeper one's: its set (a tree's chains nest; asserted)
    both = C[:, cj].T.astype(np.int64) @ C[:, cj].astype(np.int64)  # (n, n) points shared
    count = C.sum(axis=0)[cj]
    own = (both > 0) & (both == count[None, :])  # the column's set is the shared one
    if not np.all((both == 0) | own | own.T):  # pragma: no cover
        raise AssertionError("carried point sets that do not nest")
    n = len(cj)
    flat = np.arange(n * n).reshape(n, n)
    pick = np.where(own, flat, np.where(own.T, flat.T, n * n))
    return _MomentPlan(C.astype(float), cj * 3 + ca, pick.ravel())


def _moment_normal(model: _Model, Dw: np.ndarray, b: np.ndarray, P: np.ndarray,
                   x: np.ndarray, root: np.ndarray, B: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton H (K, n, n) and g (K, n) from the weighted pixel Jacobians of the
    points Dw (K, V, P, 2, 3) (each row d: a pixel coordinate's gradient by the point,
    times the square root of its weight) and each point's weighted residual b (K, P, 3),
    without the Jacobian of the unknowns. A rotation unknown c of joint a moves point p by
    J_pc = axis_c x (P_p - x_a) = E_p ξ_c, with E_p = [-[P_p]x | I] and the unknown's twist
    ξ_c = (axis_c, x_a x axis_c) (a translation's: (0, e_i)); a row d of p sees the twist
    through r = E_pᵀ d = (P_p x d, d), so
        H_cd = ξ_c . (sum r rᵀ) ξ_d,   g_c = ξ_c . sum_p E_pᵀ b_p
    over the rows of the points both unknowns move: the deeper joint's (a point moves
    with its chain's joints only). One 6x6 sum per joint, then every pair of unknowns at
    once as one product per key: the work is per point and per joint, not per point and
    pair of unknowns (the dense Jacobian is mostly zeros). Double precision; positions
    relative to the root, so the sums lose little to cancellation."""
    plan = _moment_plan(model)
    K, V, Np = Dw.shape[:3]
    m = plan.sets.shape[1]
    Pc = P - root[:, None]
    r = np.empty((K, Np, V, 2, 6))  # each point's rows, point-major
    r[..., 3:] = Dw.transpose(0, 2, 1, 3, 4)
    r[..., :3] = cross3(Pc[:, :, None, None, :], r[..., 3:])
    rows = r.reshape(K, Np, 2 * V, 6)
    F = np.empty((K, Np, 42))
    # sum r rᵀ; the left factor made contiguous first: matmul on the transposed view
    # took ~2x the copy and the product together (the same bits)
    F[..., :36] = (np.ascontiguousarray(rows.transpose(0, 1, 3, 2)) @ rows).reshape(K, Np, 36)
    F[..., 36:39] = cross3(Pc, b)  # E_pᵀ b_p = (P_p x b_p, b_p)
    F[..., 39:] = b
    S = (F.transpose(0, 2, 1) @ plan.sets).transpose(0, 2, 1)  # (K, m, 42) per joint's set
    E = S[..., :36].reshape(K, m, 6, 6)
    Z = np.zeros((K, m, 3, 6))  # each joint's three twists (rows)
    Z[:, 0, :, 3:] = _EYE3
    Bt = B.transpose(0, 1, 3, 2)
    Z[:, 1:, :, :3] = Bt
    Z[:, 1:, :, 3:] = cross3((x[:, model.dof] - root[:, None])[..., None, :], Bt)
    Zs = Z.reshape(K, 3 * m, 6)[:, plan.slot]  # (K, n, 6) every unknown's twist
    N = (Z @ E).reshape(K, 3 * m, 6)[:, plan.slot]  # ... times its joint's sum
    n = Zs.shape[1]
    R = np.empty((K, n * n + 1))
    R[:, n * n] = 0.0
    # R_cd = ξ_c . E_(d's joint) ξ_d: right where d's is deeper; H picks it (symmetric)
    np.matmul(Zs, N.transpose(0, 2, 1), out=R[:, :n * n].reshape(K, n, n))
    H = np.take(R, plan.pick, axis=1).reshape(K, n, n)
    g = (Z @ S[..., 36:, None]).reshape(K, 3 * m)[:, plan.slot]
    return H, g


def _view_row_sum(t: np.ndarray) -> np.ndarray:
    """(K, V, P, 2, 3) -> (K, P, 3): the sum over views and a pixel's two rows, added in
    `sum(axis=(1, 3))`'s order (views outer, rows inner: the same bits), by whole-array
    adds: numpy's reduction over two strided axes cost ~3x them."""
    out = t[:, 0, :, 0] + t[:, 0, :, 1]
    for v in range(t.shape[1]):
        for a in range(t.shape[3]):
            if v or a > 1:
                out += t[:, v, :, a]
    return out


def _robust(e2: np.ndarray, loss: str, delta: float | np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Squared residual lengths -> (cost, IRLS weight); `delta` a scale or an array that
    broadcasts against e2."""
    if loss == "l2" or (np.all(delta <= 0) if isinstance(delta, np.ndarray) else delta <= 0):
        return e2, np.ones_like(e2)
    s = np.sqrt(e2)
    if loss == "huber":
        inside = s <= delta
        return np.where(inside, e2, 2 * delta * s - delta ** 2), \
            np.where(inside, 1.0, delta / np.maximum(s, 1e-300))
    q = e2 / delta ** 2
    if loss == "gm":  # Geman-McClure, redescending: a far-off endpoint's pull fades out
        return delta ** 2 * q / (1.0 + q), 1.0 / (1.0 + q) ** 2
    return delta ** 2 * np.log1p(q), 1.0 / (1.0 + q)


# --- observations ----------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Obs:
    px: np.ndarray  # (K, V, O, 2) traced endpoints, slot 2l/2l+1 = link l start/tip, 2L = root
    seen: np.ndarray  # (K, V, O)
    twist: np.ndarray  # (K, nd) hand-entered twist of dof joints, degrees (NaN: none)
    frozen: np.ndarray  # (K, nd) hand-set: do not move
    conf: np.ndarray | None = None  # (K, V, O) a detected end's confidence (else 1): weight


def _observations(model: _Model, rig: CameraRig, keys: Sequence[TraceKey],
                  poses: Sequence[Pose]) -> _Obs:
    links = model.pm.links
    K, V, L = len(keys), len(rig.cameras), len(links)
    px = np.zeros((K, V, 2 * L + 1, 2))
    seen = np.zeros((K, V, 2 * L + 1), bool)
    conf = np.ones((K, V, 2 * L + 1))
    col = {link: li for li, link in enumerate(links)}
    names = model.skeleton.names
    dof_col = {names[j]: d for d, j in enumerate(model.dof)}
    twist = np.full((K, len(model.dof)), np.nan)
    frozen = np.zeros((K, len(model.dof)), bool)
    # each key's (V, L, 2, 2) segments as the parse stacked them (`segment_array`, made
    # once per key and shared with the triangulation and the link uncertainty): slots
    # 2l / 2l + 1 are link l's start and tip, NaN where untraced
    seg = segment_stack(keys, rig.names, links).reshape(K, V, 2 * L, 2)
    traced = np.isfinite(seg).all(axis=-1)
    px[:, :, :2 * L] = np.where(traced[..., None], seg, 0.0)
    seen[:, :, :2 * L] = traced
    for k, (key, pose) in enumerate(zip(keys, poses, strict=True)):
        confidence = getattr(key, "confidence", None) or {}
        for v, view in enumerate(rig.names):
            segs = key.segments.get(view, {})
            for link, c in confidence.get(view, {}).items():
                li = col.get(link)
                if li is not None and c is not None and segs.get(link) is not None:
                    conf[k, v, 2 * li: 2 * li + 2] = c
            r = key.root.get(view)
            if r is not None:
                px[k, v, 2 * L], seen[k, v, 2 * L] = r, True
        for name, value in key.twist.items():
            d = dof_col.get(name)
            if d is not None and not model.dof_rigid[d]:
                twist[k, d] = value
        # hand-set joints: the usual key has none, found by one scan in C, not a Python
        # step per joint
        if HAND_SET not in pose.provenance.values():
            continue
        for name, how in pose.provenance.items():
            d = dof_col.get(name)
            if d is not None and how == HAND_SET:
                frozen[k, d] = True
    px = _undistort(rig, px, seen)
    return _Obs(px, seen, np.where(frozen, np.nan, twist), frozen,
                None if (conf == 1).all() else conf)


def _undistort(rig: CameraRig, px: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Calibrated cameras with lens distortion: fit to undistorted pixels (the model is
    a pinhole; `Camera.undistort` is the exact inverse of `Camera.project`'s distortion)."""
    out = px
    for v, cam in enumerate(rig.cameras):
        if rig.method == "calibrated" and cam.distorted and seen[:, v].any():
            out = px.copy() if out is px else out
            out[:, v][seen[:, v]] = cam.undistort(px[:, v][seen[:, v]])
    return out


# --- Levenberg-Marquardt, batched over keyframes -----------------------------

@dataclass
class _State:
    Q: np.ndarray  # (K, J, 3, 3)
    root: np.ndarray  # (K, 3)

    def copy(self) -> _State:
        return _State(self.Q.copy(), self.root.copy())

    def take(self, mask: np.ndarray, other: _State) -> None:
        self.Q[mask], self.root[mask] = other.Q[mask], other.root[mask]


@dataclass(frozen=True, eq=False)
class _Prior:
    """The whole-clip stage's priors, pixel-equivalent (so they add to the reprojection
    cost in px²).

    Acceleration (temporal.py): at each interior keyframe, every dof joint's local rotation
    relative to its neighbours' slerp times `s_rot` (px per radian) and the root's offset
    from their lerp times `s_root` (px per metre), robust (Huber) at `delta` px; None:
    off. Clip prior (joint_prior.py): each joint's offset from its clip mean under the
    information `clip_info` (px² per rad², parent frame), Huber at `clip_delta` px."""

    times: np.ndarray | None = None  # (K,) keyframe times; None: no acceleration term
    s_rot: np.ndarray | None = None  # (K - 2,)
    s_root: np.ndarray | None = None  # (K - 2,)
    delta: float = 0.0
    clip_mean: np.ndarray | None = None  # (nd, 4) unit quaternions
    clip_info: np.ndarray | None = None  # (nd, 3, 3)
    clip_delta: float = 0.0


def _same_state(a: _State, b: _State) -> bool:
    return np.array_equal(a.root, b.root) and np.array_equal(a.Q, b.Q)


class _Problem:
    def __init__(self, model: _Model, views: _Views, obs: _Obs, params: ConstrainedParams,
                 scale: float, loss_px: np.ndarray | None = None,
                 shared: list | None = None, scratch: dict | None = None):
        self.model, self.views, self.obs, self.params, self.scale = model, views, obs, params, scale
        # robust scale: params.loss_px, or one per keyframe (K, 1, 1)
        self.loss_px = params.loss_px if loss_px is None else loss_px
        self.last_normal: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_damping: np.ndarray | None = None  # per key, where `solve` left it
        self._masks: tuple | None = None  # `_basis_masks` of its twists, made once
        self._last_eval: tuple[_State, _Prior | None, dict[str, np.ndarray]] | None = None
        # the last remembered evaluation of the problems of one fit (`shared`, handed on
        # by the fit to the problems it derives): another loss, another set of endpoints
        # seen or priors need not redo its kinematics and projection
        self._shared = shared if shared is not None else [None]
        # the fit's scratch, shared the same way (limb_swaps / outlier_refit keep what
        # both ask of the same fit there)
        self.scratch = scratch if scratch is not None else {}
        S = np.zeros((len(model.slot_point), model.pm.n_points))
        S[np.arange(len(model.slot_point)), model.slot_point] = 1.0
        self.scatter = S  # observation slot -> point

    def derived(self, obs: _Obs, params: ConstrainedParams,
                loss_px: np.ndarray | None = None) -> _Problem:
        """A problem of the same fit (model, views, scale) sharing its evaluations."""
        return _Problem(self.model, self.views, obs, params, self.scale, loss_px, self._shared,
                        self.scratch)

    def evaluated(self, st: _State, prior: _Prior | None = None) -> dict[str, np.ndarray]:
        """`evaluate`, or this problem's last evaluation when it was of the same state
        (compared by value: a state may be changed in place after it was evaluated); the
        kinematics and projection from the fit's last one when that was of this state."""
        last = self._last_eval
        if last is not None and last[1] is prior and _same_state(last[0], st):
            return last[2]
        other = self._shared[0]
        geo = None
        # (this problem's own too: the clip stage evaluates, with its priors, the state
        # the outlier stage's problem just evaluated without them)
        if other is not None and _same_state(other[0], st):
            o = other[1]
            if o.model is self.model and o.views is self.views and o.scale == self.scale \
                    and (o.obs.px is self.obs.px or np.array_equal(o.obs.px, self.obs.px)):
                geo = other[2]
        return self._remember(st, prior, self.evaluate(st, prior, geo))

    def _remember(self, st: _State, prior: _Prior | None, ev: dict[str, np.ndarray]
                  ) -> dict[str, np.ndarray]:
        kept = st.copy()
        self._last_eval = (kept, prior, ev)
        self._shared[0] = (kept, self, ev)
        return ev

    def evaluate(self, st: _State, prior: _Prior | None = None,
                 geo: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Costs, residuals and robust weights of state `st`; `geo`: an evaluation of the
        same state on the same traced pixels (its kinematics and projection are these)."""
        slot = self.model.slot_point
        if geo is None:
            W, x, P = _fk(self.model, st.Q, st.root, self.scale)
            u, depth, front = _project(self.views, P)
            e = u[:, :, slot] - self.obs.px
            Wpar = _parent_frames(self.model, W)
        else:
            W, x, P, u, depth, front, e, Wpar = (geo[n] for n in (
                "W", "x", "P", "u", "depth", "front", "e", "Wpar"))
        seen = self.obs.seen & front[:, :, slot]
        e2 = np.where(seen, np.einsum("kvoa,kvoa->kvo", e, e), 0.0)
        rho, w = _robust(e2, self.params.loss, self.loss_px)
        if self.obs.conf is not None:  # detections count by their confidence
            rho, w = rho * self.obs.conf, w * self.obs.conf
        w = np.where(seen, w, 0.0)
        cost = np.where(seen, rho, 0.0).sum(axis=(1, 2))
        out = dict(W=W, Wpar=Wpar, x=x, P=P, u=u, depth=depth, front=front, e=e, e2=e2, w=w,
                   seen=seen, cost=cost)
        if prior is not None:
            out.update(self._prior_terms(st, Wpar, prior))
            out["cost"] = cost + out.pop("prior_cost")
        return out

    def _prior_terms(self, st: _State, Wp: np.ndarray, prior: _Prior) -> dict[str, np.ndarray]:
        """Per-key prior cost (the acceleration term counted at its centre key) and what
        the normal equations need: robust weights times scale², residuals, parent frames
        (Wp: the dof joints' parents' world rotations)."""
        model = self.model
        K = st.root.shape[0]
        cost = np.zeros(K)
        out: dict[str, np.ndarray] = {"Wp": Wp}
        # the state's rotations are orthonormal by construction (scipy's matrices turned
        # by scipy's rotation steps): scipy's check and re-orthogonalisation would change
        # nothing
        q = Rotation.from_matrix(st.Q[:, model.dof].reshape(-1, 3, 3), assume_valid=True) \
            .as_quat() \
            .reshape(K, len(model.dof), 4)
        if prior.times is not None and K >= 3 and prior.s_rot is not None \
                and prior.s_root is not None:
            a = time_fractions(prior.times)
            r = rotation_residuals(q, prior.times)  # (K-2, nd, 3) local
            s2 = prior.s_rot[:, None] ** 2
            rho, w = _robust(s2 * np.einsum("kni,kni->kn", r, r), "huber", prior.delta)
            rr = second_difference(st.root, a)
            rrho, rw = _robust(prior.s_root ** 2 * np.einsum("ki,ki->k", rr, rr), "huber",
                               prior.delta)
            cost[1:-1] += rho.sum(axis=1) + rrho
            out.update(acc_a=a, acc_w=w * s2, acc_r=r, acc_root_w=rw * prior.s_root ** 2,
                       acc_root_r=rr)
        if prior.clip_info is not None and prior.clip_mean is not None:
            cv = local_offsets(q, prior.clip_mean)  # parent frame
            c2 = np.einsum("kni,nij,knj->kn", cv, prior.clip_info, cv)
            crho, cw = _robust(c2, "huber", prior.clip_delta)
            cost = cost + crho.sum(axis=1)
            # the information with its robust weight and the offset, both in the parent
            # frame (`_add_prior` takes the unknowns' axes there)
            out["clip_info_w"] = cw[..., None, None] * prior.clip_info[None]
            out["clip_cv"] = cv
        out["prior_cost"] = cost
        return out

    def normal_equations(self, st: _State, ev: dict[str, np.ndarray]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Newton H (K, n, n), gradient g (K, n) and the column axes (K, ncol, 3).

        Observations of one point in one view are first summed (weighted mean), so the
        rows are 2 per point and view (its pixel Jacobian times the root of the summed
        weight), not 2 per endpoint and view; H and g are then sums over the points each
        joint moves (`_moment_normal`)."""
        model = self.model
        w, e = ev["w"], ev["e"]
        D = _pixel_jacobian(self.views, ev["u"], ev["depth"])
        wsum = w @ self.scatter  # (K, V, P)
        we = ((w[..., None] * e).transpose(0, 1, 3, 2) @ self.scatter).transpose(0, 1, 3, 2)
        Dw = D * np.sqrt(wsum)[..., None, None]
        b = _view_row_sum(D * we[..., None])  # (K, P, 3)
        if self._masks is None:
            self._masks = _basis_masks(model, self.obs.twist)
        B = _bases(model, ev["W"], ev["Wpar"], self.obs.twist, self.obs.frozen,
                   self._masks)  # (K, nd, 3, 3)
        axes = B.transpose(0, 1, 3, 2)[:, model.col_joint, model.col_axis]  # (K, ncol, 3)
        H, g = _moment_normal(model, Dw, b, ev["P"], ev["x"], st.root, B)
        if "Wp" in ev:  # evaluated with priors
            self._add_prior(ev, B, H, g)
        return H, g, axes

    def _add_prior(self, ev: dict[str, np.ndarray], B: np.ndarray, H: np.ndarray,
                   g: np.ndarray) -> None:
        """Per key: the priors' gradient, the clip prior's Hessian and the acceleration
        term's diagonal blocks (its coupling between keys is `_coupling`). A rotation prior
        on joint a touches only a's own columns (a world-frame unknown turns only a's local
        rotation), the root's only the translation. Per joint, in its parent's frame (the
        priors' own), as a vector y and a matrix X on the unknowns' axes there, G = Wpᵀ B
        (B: `_bases`, columns, zero where not free): g_c += G_c . y, H_cd += G_c . X G_d,
        one 3x3 block per joint placed at its columns."""
        K = len(g)
        G = ev["Wp"].transpose(0, 1, 3, 2) @ B
        y = np.zeros(B.shape[:3])
        X = np.zeros(B.shape)
        if "acc_w" in ev:
            a, w = ev["acc_a"], ev["acc_w"]
            y += second_difference_t(w[..., None] * ev["acc_r"], a)  # (K, nd, 3)
            dg = second_difference_diag(w, a)  # (K, nd)
            for i in range(3):
                X[..., i, i] = dg
            rw = ev["acc_root_w"]
            g[:, :3] += second_difference_t(rw[:, None] * ev["acc_root_r"], a)
            H[:, :3, :3] += second_difference_diag(rw, a)[:, None, None] * _EYE3
        if "clip_info_w" in ev:  # the weighted information and its pull on the offset
            X += ev["clip_info_w"]
            y += (ev["clip_info_w"] @ ev["clip_cv"][..., None])[..., 0]
        slot, src, dst = _prior_blocks(self.model)
        Gt = G.transpose(0, 1, 3, 2)
        g[:, 3:] += (Gt @ y[..., None]).reshape(K, -1)[:, slot]
        Hf = H.reshape(K, -1)  # a view: H is made contiguous
        Hf[:, dst] += (Gt @ X @ G).reshape(K, -1)[:, src]

    def _coupling(self, ev: dict[str, np.ndarray], axes: np.ndarray
                  ) -> Callable[[np.ndarray], np.ndarray]:
        """x (K, n) -> the acceleration term's Hessian times x, less its diagonal blocks
        (already in each key's H): what ties the keys of the clip together."""
        model = self.model
        cj = model.col_joint
        a, w, rw, Wp = ev["acc_a"], ev["acc_w"], ev["acc_root_w"], ev["Wp"]
        dw, drw = second_difference_diag(w, a), second_difference_diag(rw, a)

        first = model.col_first
        nd = len(first)
        # each column's axis in its joint's parent frame: x -> local rotation change is
        # then one reduceat (a joint's columns are adjacent), and back one product
        local_axes = np.einsum("kcba,kcb->kca", Wp[:, cj], axes)
        # the root's offset rides as one more "joint" (its own three axes), so one pass
        # of the second difference serves both
        w_all = np.concatenate([w, rw[:, None]], axis=1)[..., None]
        dw_all = np.concatenate([dw, drw[:, None]], axis=1)[..., None]

        def apply(x: np.ndarray) -> np.ndarray:
            u = np.empty((x.shape[0], nd + 1, 3))
            u[:, :nd] = np.add.reduceat(x[:, 3:, None] * local_axes, first, axis=1)
            u[:, nd] = x[:, :3]
            y = second_difference_t(w_all * second_difference(u, a), a) - dw_all * u
            out = np.empty_like(x)
            out[:, 3:] = (local_axes * y[:, cj]).sum(axis=2)
            out[:, :3] = y[:, nd]
            return out

        return apply

    def step(self, st: _State, ev: dict[str, np.ndarray], axes: np.ndarray, H: np.ndarray,
             g: np.ndarray, lam: np.ndarray) -> _State:
        n = g.shape[1]
        diag = np.einsum("kii->ki", H)
        floor = 1e-9 * diag.mean(axis=1, keepdims=True) + 1e-12  # unobserved unknowns stay
        A = H  # built afresh every iteration: damp it in place
        A[:, np.arange(n), np.arange(n)] += lam[:, None] * diag + floor
        delta = -solve_spd(A, g)  # A: H (positive semidefinite) damped
        # kept for `_fit_covariance`: the last normal equations, lightly damped
        self.last_normal = (A, axes, ev["W"])
        return self.apply_step(st, ev, axes, delta)

    def apply_step(self, st: _State, ev: dict[str, np.ndarray], axes: np.ndarray,
                   delta: np.ndarray) -> _State:
        """The state moved by `delta` (K, n): root offsets, then world-frame rotation
        unknowns turned into each joint's parent-frame rotation."""
        model = self.model
        new = st.copy()
        new.root += delta[:, :3]
        # world rotation vector per dof joint: the sum of its columns' axis * coefficient,
        # added as the one-hot product adds them ((first + second) + third: the same
        # bits) without its multiplications by zero
        x = delta[:, 3:, None] * axes
        first = model.col_first
        omega = x[:, first] + x[:, first + 1]
        three = model.col_three
        if len(three):
            omega[:, three] += x[:, first[three] + 2]
        local = np.einsum("knba,knb->kna", ev["Wpar"], omega)  # parent-frame rotation vector
        # the step's rotations by scipy (from_rotvec in C: ~4x cheaper than Rodrigues'
        # formula in numpy on these ~500 small vectors)
        turn = Rotation.from_rotvec(local.reshape(-1, 3)).as_matrix().reshape(local.shape + (3,))
        new.Q[:, model.dof] = turn @ st.Q[:, model.dof]
        _impose_twist(model, new.Q, self.obs.twist)
        return new

    def solve(self, st: _State, iterations: int, prior: _Prior | None = None,
              resume: tuple[np.ndarray, dict[str, np.ndarray]] | None = None) -> _State:
        """Levenberg-Marquardt per keyframe, `iterations` steps. `resume`: (damping,
        evaluation) of `st` as an earlier call left them (`last_damping`), to go on with
        it as if that call had made more steps (the same steps: each key's fit reads only
        its own row)."""
        K = st.root.shape[0]
        lam, ev = resume if resume is not None else (np.full(K, 1e-3), None)
        if ev is None:
            ev = self.evaluated(st, prior)
        for _ in range(iterations):
            H, g, axes = self.normal_equations(st, ev)
            trial = self.step(st, ev, axes, H, g, lam)
            tev = self.evaluate(trial, prior)
            better = tev["cost"] <= ev["cost"] * (1 + 1e-12) + 1e-18
            # accept per keyframe; a rejected keyframe retries with more damping
            st.take(better, trial)
            # with priors some terms are not per key (the acceleration's centre keys):
            # evaluate the mix afresh (block-Jacobi steps, neighbours as they are)
            ev = self.evaluate(st, prior) if prior is not None else tev if better.all() else \
                {name: np.where(better.reshape((-1,) + (1,) * (arr.ndim - 1)), arr, ev[name])
                 for name, arr in tev.items()}
            lam = np.where(better, np.maximum(lam / 3, 1e-7), lam * 10)
        self._remember(st, prior, ev)
        self.last_damping = lam
        return st

    def solve_clip(self, st: _State, iterations: int, prior: _Prior) -> _State:
        """Levenberg-Marquardt over the whole clip at once: each key's normal equations
        (data and clip prior) joined by the acceleration term into one symmetric system,
        solved by conjugate gradients preconditioned with each key's own block (damped H
        inverted once per step), so a step costs about one per-key solve. One damping for
        the clip; a step is kept if the clip's total cost falls."""
        lam = 1e-3
        ev = self.evaluated(st, prior)
        for _ in range(iterations):
            H, g, axes = self.normal_equations(st, ev)
            n = g.shape[1]
            diag = np.einsum("kii->ki", H)
            floor = 1e-9 * diag.mean(axis=1, keepdims=True) + 1e-12
            couple = self._coupling(ev, axes) if "acc_w" in ev else None
            for _attempt in range(4):
                A = H.copy()
                A[:, np.arange(n), np.arange(n)] += lam * diag + floor
                delta = -np.linalg.solve(A, g[..., None])[..., 0] if couple is None \
                    else _clip_step(A, couple, g)
                trial = self.apply_step(st, ev, axes, delta)
                tev = self.evaluate(trial, prior)
                if tev["cost"].sum() <= ev["cost"].sum() * (1 + 1e-12) + 1e-18:
                    st, ev = trial, tev
                    lam = max(lam / 3, 1e-7)
                    break
                lam *= 10
            else:
                break  # no step lowers the cost: converged as far as it goes
        self._remember(st, prior, ev)
        return st


def _clip_step(A: np.ndarray, couple: Callable[[np.ndarray], np.ndarray], g: np.ndarray
               ) -> np.ndarray:
    """Solve (blockdiag(A) + coupling) delta = -g for the whole clip, (K, n): conjugate
    gradients preconditioned by the inverted per-key blocks, a few iterations from the
    block solution (an inexact Newton step is enough). By hand: scipy's `cg` costs more
    per iteration in its own bookkeeping than this matrix-vector product. The blocks'
    inverses as L⁻ᵀ L⁻¹ from their Cholesky factors (spd_batch: half the cost of `inv`)."""
    factors = inverse_cholesky(A)

    def pre(v: np.ndarray) -> np.ndarray:
        return apply_inverse(factors, v)

    b = -g
    x = pre(b)
    r = -couple(x)  # b - A x - couple(x), with A x = b to rounding
    z = pre(r)
    p = z
    rz = float((r * z).sum())
    stop = CG_RTOL ** 2 * float((b * x).sum())  # x = pre(b)
    for _ in range(CG_MAXITER):
        if rz <= stop:
            break
        Ap = (A @ p[..., None])[..., 0] + couple(p)
        alpha = rz / float((p * Ap).sum())
        x = x + alpha * p
        r = r - alpha * Ap
        z = pre(r)
        rz, old = float((r * z).sum()), rz
        p = z + (rz / old) * p
    return x


# --- public API ------------------------------------------------------------

def estimate_scale(rig: CameraRig, skeleton: Skeleton, keys: Sequence[TraceKey]) -> float:
    """Median ratio of triangulated link lengths to the skeleton's (links >= 10 cm):
    px per metre for an orthogonal rig, actor/skeleton size for a metric one."""
    from .triangulate import triangulate_keys

    lengths = np.linalg.norm(skeleton.tip_offsets, axis=1)
    ratios = []
    for seg in triangulate_keys(rig, list(keys), skeleton.links):
        for name, s in seg.segments.items():
            ref = lengths[skeleton.index(name)]
            if ref >= 0.10:
                ratios.append(np.linalg.norm(s[1] - s[0]) / ref)
    if not ratios:
        raise ValueError("no traced link of 10 cm or more to estimate the figure scale from")
    return float(np.median(ratios))


def constrained_solve(skeleton: Skeleton, rig: CameraRig, keys: Sequence[TraceKey],
                      init: Sequence[Pose], params: ConstrainedParams = ConstrainedParams()
                      ) -> ConstrainedResult:
    """Fit every keyframe (sorted by frame) starting from `init` (the analytic solve,
    one pose per key, same frames). Returns the poses and per-key residuals."""
    keep_freed_memory()  # its temporaries' pages reused, not faulted in afresh (heap.py)
    if params.loss not in LOSSES:
        raise ValueError(f"unknown loss {params.loss!r}; use one of {LOSSES}")
    by_frame = {p.frame: p for p in init}
    keys = sorted(keys, key=lambda k: k.frame)
    missing = [k.frame for k in keys if k.frame not in by_frame]
    if missing:
        raise ValueError(f"no initial pose for keyframes {missing}")
    poses0 = [by_frame[k.frame] for k in keys]
    ortho = rig.method == "orthogonal"
    scale = params.scale if params.scale > 0 else \
        (estimate_scale(rig, skeleton, keys) if ortho else 1.0)
    model = _model(skeleton)
    views = _views(rig, scale if ortho else 1.0)
    fig_scale = 1.0 if ortho else scale
    obs = _observations(model, rig, keys, poses0)
    quats0 = np.array([p.quats for p in poses0]).reshape(-1, len(skeleton), 4)
    root0 = np.array([p.root for p in poses0]).reshape(-1, 3)
    Q0 = Rotation.from_quat(quats0.reshape(-1, 4)).as_matrix().reshape(quats0.shape[:2] + (3, 3))
    if ortho:  # the analytic solve leaves pixel data at the rest root: start from the mark
        root0 = _ortho_root_start(rig, obs, model, Q0, root0, views, fig_scale)
    st = _State(Q0.copy(), root0.copy())
    _impose_twist(model, st.Q, obs.twist)
    prob = _Problem(model, views, obs, params, fig_scale)
    start = prob.evaluated(_State(Q0, root0))  # the fit's own start when no twist is held
    st = prob.solve(st, params.iterations)
    full = prob  # every endpoint, the user's loss: what the residual report measures
    rejected = np.zeros(len(keys), np.int64)
    swaps: tuple[tuple[int, str, str], ...] = ()
    twist_sd = None
    if params.outlier_sigmas > 0 and params.loss != "l2" and params.iterations > 0:
        prob, st, rejected, perm, swap_list = _reject_outliers(
            prob, st, params, np.array([k.frame for k in keys], float))
        if swap_list:  # the report's residuals are those of the labels the fit used
            full = full.derived(relabel(full.obs, perm), params)
            swaps = tuple((keys[k].frame, rig.names[v], limb) for k, v, limb in swap_list)
    moved = None
    if params.temporal > 0 and len(keys) >= 3:
        times = np.array([k.frame for k in keys], float)
        ev0 = prob.evaluated(st)
        before = ev0["P"]
        # the pull is worth as much as the traces are noisy (a MAP prior weighs by σ²):
        # clean traces are left alone, `temporal` is the weight at 3 px
        noise = _robust_noise_px(ev0, 3 + len(model.col_joint))
        strength = params.temporal * min(noise / REFERENCE_NOISE_PX, 3.0) \
            * _px_per_m(views, st.root)
        clip = None
        if params.joint_prior > 0 and noise > 0:
            cov, seen, joint_cov = _fit_covariance(prob, st)
            cov = cap_covariance(noise ** 2 * cov, np.deg2rad(MEAS_CAP_DEG) ** 2)
            clip = estimate_prior(st.Q[:, model.dof], cov, seen, orthonormal=True)
            twist_sd = _twist_sd(model, joint_cov, noise)
        prior = _Prior(times, strength[1:-1] * ANGLE_LEVER_M * fig_scale, strength[1:-1],
                       params.temporal_px,
                       clip.mean if clip is not None else None,
                       information(clip, noise, params.joint_prior) if clip is not None
                       else None, JOINT_PRIOR_SIGMAS * noise)
        st = prob.solve_clip(st, params.temporal_iterations, prior)
    end = full.evaluated(st)  # every endpoint: the residual report re-evaluates the same
    if params.temporal > 0 and len(keys) >= 3:  # the points do not depend on what is seen
        moved = movement(before, end["P"]) * 1000.0 / fig_scale
    quats = Rotation.from_matrix(st.Q.reshape(-1, 3, 3), assume_valid=True).as_quat() \
        .reshape(quats0.shape)  # orthonormal by construction (see `_prior_terms`)
    # knees and elbows hinge: the parent's twist from the bend (world pose unchanged);
    # straight keys carry it from bent ones only where the clip is solved as a whole
    # and a spine's twist, of which the traces show only the sum, is shared evenly
    held = _held(skeleton, keys, poses0)
    hinged = apply_hinges(skeleton, quats, np.array([k.frame for k in keys], float), held,
                          carry=params.temporal > 0 and len(keys) >= 3)
    quats = _keep_sign(split_spine_twist(skeleton, hinged.quats, held), quats0)
    out = [Pose(skeleton, p.frame, st.root[k].copy(), quats[k], dict(p.provenance))
           for k, p in enumerate(poses0)]
    unknowns = 3 + len(model.col_joint)
    pm = model.pm
    ends = (lambda P: np.stack([P[:, pm.start], P[:, pm.tip]], axis=2)) \
        if fig_scale == 1.0 and not ortho else (lambda P: None)
    return ConstrainedResult(out, _rms(start), _rms(end), _link_rms(end, len(model.pm.links)),
                             float(scale), moved, _noise_px(end, unknowns),
                             _noise_per_key(end, unknowns), rejected, twist_sd,
                             hinge_twist_deg=hinged.twist_deg, hinge_bent=hinged.bent,
                             hinge_bend_deg=hinged.bend_deg,
                             hinge_axis_turn_deg=hinged.axis_turn_deg, swaps=swaps,
                             link_ends_start=ends(start["P"]), link_ends=ends(end["P"]))


def _held(skeleton: Skeleton, keys: Sequence[TraceKey], poses: Sequence[Pose]) -> np.ndarray:
    """(K, J) joints the hinge and spine twists must not change: hand-set or hand-twisted."""
    held = np.zeros((len(keys), len(skeleton)), bool)
    for k, (key, p) in enumerate(zip(keys, poses, strict=True)):
        hand = HAND_SET in p.provenance.values()  # the usual key: none (a C scan)
        if not (hand or key.twist or key.heading):
            continue
        for n in {*key.twist, *key.heading,
                  *(n for n, v in p.provenance.items() if hand and v == HAND_SET)}:
            if n in skeleton.names:
                held[k, skeleton.index(n)] = True
    return held


def _reject_outliers(prob: _Problem, st: _State, params: ConstrainedParams,
                     times: np.ndarray
                     ) -> tuple[_Problem, _State, np.ndarray, np.ndarray, list]:
    """From the robust fit, a redescending loss (Geman-McClure) at `outlier_sigmas` times
    the residuals' robust noise finds the fit that outlying endpoints (a detector's
    10-30 px misses, a left/right swap in one view) no longer pull; endpoints still
    further off than OUTLIER_REJECT_SIGMAS σ there are dropped, and the rest is fitted
    again with the user's loss. Before that, one view's left/right limb swaps are undone
    (limb_swaps) and short links' misses told apart by time (outlier_refit). Returns the
    problem without them, the state, how many endpoint observations each keyframe lost,
    the slot permutation that undid the swaps (K, V, O) and the swaps (key, view, limb)."""
    model = prob.model
    # each keyframe's own noise, so a keyframe's result does not depend on which others
    # are solved with it
    sig = np.nan_to_num(_robust_noise_per_key(prob.evaluated(st), 3 + len(model.col_joint)))
    scale = np.maximum(params.outlier_sigmas * sig, OUTLIER_FLOOR_PX)[:, None, None]
    gm = prob.derived(prob.obs, replace(params, loss="gm"), scale)
    st = gm.solve(st, OUTLIER_ITERATIONS)
    cut = np.maximum(OUTLIER_REJECT_SIGMAS * sig, OUTLIER_FLOOR_PX)[:, None, None]
    perm = np.broadcast_to(np.arange(prob.obs.seen.shape[2]), prob.obs.seen.shape)
    swaps: list = []
    obs = prob.obs
    if params.neighbours:
        # bone lengths and time see what triangulation cannot: a swapped limb (limb_swaps),
        # a short link hiding a miss by turning (outlier_refit)
        st, perm, swaps = fix_swaps(gm, st, scale, cut, times,
                                    _px_per_m(prob.views, st.root), REFIT_ITERATIONS)
        if swaps:
            obs = relabel(prob.obs, perm)
            gm = prob.derived(obs, gm.params, scale)
        st, _ = second_hypothesis(gm, st, scale, cut, times, _px_per_m(prob.views, st.root),
                                  REFIT_ITERATIONS)
    ev = gm.evaluated(st)
    far = ev["seen"] & (ev["e2"] > cut ** 2)
    kept = prob.derived(replace(obs, seen=obs.seen & ~far), params)
    kept.last_normal = gm.last_normal
    if params.temporal <= 0:  # every keyframe alike (the temporal stage refits anyway)
        st = kept.solve(st, OUTLIER_ITERATIONS)
    return kept, st, far.sum(axis=(1, 2)), perm, swaps




# the fit's variance in a direction the traces barely constrain is meaningless (huge, or
# numerically negative): counted as this much, about a typical motion spread, so the clip
# prior neither trusts nor doubts such a direction
MEAS_CAP_DEG = 10.0
TWIST_HIDDEN_DEG = 30.0  # a twist the traces pin down no better than this is not shown


def cap_covariance(C: np.ndarray, cap: float) -> np.ndarray:
    """(..., 3, 3) covariances with every direction's variance at most `cap`. Directions
    the traces do not constrain (a chain's twist split, a hidden twist) come out of the
    inverted normal equations huge or, numerically, negative: both mean 'unknown'. A
    direction the joint has no unknown for (a hinge's, a rigid link's) is an exact zero
    that rounding puts either side of 0: |ev| keeps it ~0 both ways, where sending the
    negatives to `cap` flipped it between 0 and cap on a 1e-13 px change of the traces
    (and with it the clip prior, moving joints by degrees)."""
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    ev, V = np.linalg.eigh(C)
    ev = np.minimum(np.abs(ev), cap)
    return (V * ev[..., None, :]) @ np.swapaxes(V, -1, -2)


def _twist_sd(model: _Model, full: tuple[np.ndarray, np.ndarray, np.ndarray], noise: float
              ) -> dict[str, np.ndarray]:
    """Per twist link, (K,) the standard deviation (degrees) of its world twist, its turn
    about its own axis in the world (a pelvis's heading by its hips, a chest's by its
    shoulders): the sum of its own and its ancestors' rotation unknowns along that axis,
    from the fit's full covariance σ² H⁻¹; inf where the traces do not show it."""
    sk = model.skeleton
    C, axes, W = full
    links = _twist_columns(model)
    if not links:
        return {}
    d = np.array([t[0] for t in links])
    j = np.array([t[1] for t in links])
    cols = np.array([t[2] for t in links])  # (T, ncol)
    u = np.einsum("ktab,tb->kta", W[:, j], model.axis[d])  # world link directions
    g = np.einsum("kci,kti->ktc", axes, u) * cols  # (K, T, ncol): every link at once
    var = noise ** 2 * ((g @ C) * g).sum(axis=2)
    sd = np.rad2deg(np.sqrt(np.abs(var)))
    # a joint without its own twist unknown keeps a twist by convention, not data
    shown = model.dof_three[d] & (var > 0) & (sd < TWIST_HIDDEN_DEG)
    sd = np.where(shown, sd, np.inf)
    return {sk.names[jt]: sd[:, t].copy() for t, jt in enumerate(j)}


@lru_cache(maxsize=32)
def _twist_columns(model: _Model) -> tuple[tuple[int, int, np.ndarray], ...]:
    """Per twist link with its own link: (dof index, joint, (ncol,) True for the rotation
    unknowns of it and its ancestors), made once per model."""
    sk = model.skeleton
    out = []
    for d, j in enumerate(model.dof):
        if model.dof_rigid[d] or not sk.joints[j].twist_link:
            continue
        chain, a = set(), int(j)
        while a >= 0:
            chain.add(a)
            a = int(sk.parents[a])
        out.append((d, int(j), np.isin(model.dof[model.col_joint], list(chain))))
    return tuple(out)


def _fit_covariance(prob: _Problem, st: _State
                    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each dof joint's local-rotation covariance per keyframe from the Gauss-Newton
    normal equations, H⁻¹ mapped to the parent frame (K, nd, 3, 3), in rad² per px² of
    tracing noise; (K, nd) whether the joint's unknowns were observed at all; and the
    rotation unknowns' full covariance (K, ncol, ncol) with their world axes and the
    world joint rotations (for `_twist_sd`)."""
    model = prob.model
    if prob.last_normal is not None:  # the fit's last step (its state one step back)
        H, axes, W = prob.last_normal
    else:
        ev = prob.evaluate(st)
        H, _, axes = prob.normal_equations(st, ev)
        W = ev["W"]
        n = H.shape[1]
        H[:, np.arange(n), np.arange(n)] += 1e-9 * np.einsum("kii->ki", H).mean(
            axis=1, keepdims=True) + 1e-12
    diag = np.einsum("kii->ki", H)
    Lt, Li = inverse_cholesky(H)  # H⁻¹ = L⁻ᵀ L⁻¹: its rotation block from L⁻¹'s columns
    C = Lt[:, 3:] @ Li[:, :, 3:]
    K, nd = len(C), len(model.dof)
    slot, src, dst = _joint_blocks(model)
    # each joint's block of C and its unknowns' axes, three slots per joint (zero where
    # it has fewer unknowns): the world covariance of its rotation is Bᵀ C_jj B, and the
    # parent frame's (B Wp)ᵀ C_jj (B Wp)
    Cb = np.zeros((K, nd * 9))
    Cb[:, dst] = C.reshape(K, -1)[:, src]
    Bp = np.zeros((K, nd * 3, 3))
    Bp[:, slot] = axes
    G = Bp.reshape(K, nd, 3, 3) @ _parent_frames(model, W)
    local = G.transpose(0, 1, 3, 2) @ Cb.reshape(K, nd, 3, 3) @ G
    observed = np.zeros((K, nd * 3), bool)
    observed[:, slot] = diag[:, 3:] > 0
    return local, observed.reshape(K, nd, 3).any(axis=2), (C, axes, W)


@lru_cache(maxsize=32)
def _joint_blocks(model: _Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each rotation unknown's slot (3 per dof joint + axis), and the flat (ncol, ncol)
    entries of each joint's own block with their flat (nd, 3, 3) places."""
    slot = model.col_joint * 3 + model.col_axis
    ncol = len(slot)
    c, d = model.col_pairs  # column pairs of one joint
    return slot, c * ncol + d, model.col_joint[c] * 9 + model.col_axis[c] * 3 \
        + model.col_axis[d]


@lru_cache(maxsize=32)
def _prior_blocks(model: _Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_add_prior`'s places: each rotation unknown's slot (3 per dof joint + axis), and
    the flat (nd, 3, 3) entries of each joint's block with their flat places in H (the
    rotation unknowns after the root's three)."""
    slot, _, blk = _joint_blocks(model)
    c, d = model.col_pairs
    n = 3 + len(slot)
    return slot, blk, (3 + c) * n + 3 + d


def _keep_sign(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Same hemisphere as the initial quaternions (q and -q are one rotation)."""
    flip = (q * ref).sum(axis=-1, keepdims=True) < 0
    return np.where(flip, -q, q)


def _px_per_m(views: _Views, root: np.ndarray) -> np.ndarray:
    """(K,) pixels per metre at the figure, averaged over views: turns 3D distances into
    the pixel units of the reprojection cost."""
    if views.ortho:
        return np.full(len(root), views.px_per_m.mean())
    depth = np.einsum("vj,kj->kv", views.M[:, 2, :3], root) + views.M[None, :, 2, 3]
    f = views.px_per_m[None]
    return np.mean(f / np.maximum(depth, 1e-6), axis=1)


def _ortho_root_start(rig: CameraRig, obs: _Obs, model: _Model, Q: np.ndarray,
                      root: np.ndarray, views: _Views, scale: float) -> np.ndarray:
    """Root placement for orthographic views is linear: one least-squares step."""
    prob = _Problem(model, views, obs, ConstrainedParams(loss="l2"), scale)
    st = _State(Q.copy(), root.copy())
    ev = prob.evaluate(st)
    D = _pixel_jacobian(views, ev["u"], ev["depth"])[:, :, model.slot_point]
    M = np.einsum("kvo,kvoai,kvoaj->kij", ev["seen"].astype(float), D, D)
    b = np.einsum("kvoai,kvoa->ki", D,
                  np.where(ev["seen"][..., None], ev["e"], 0.0))
    ok = np.linalg.matrix_rank(M) == 3
    new = root.copy()
    new[ok] -= np.linalg.solve(M[ok], b[ok][..., None])[..., 0]
    return new


def _robust_noise_per_key(ev: dict[str, np.ndarray], unknowns: int) -> np.ndarray:
    """(K,) tracing noise per pixel coordinate from each keyframe's median residual
    length (a 2D Gaussian's is 1.1774 σ), corrected for the unknowns the fit absorbed,
    so a few outliers do not inflate it; NaN where too few coordinates."""
    seen = ev["seen"]
    K = seen.shape[0]
    coords = 2 * seen.sum(axis=(1, 2))
    ok = coords > unknowns
    out = np.full(K, np.nan)
    if ok.any():
        s = np.sqrt(np.where(seen, ev["e2"], np.nan)[ok].reshape(int(ok.sum()), -1))
        med = _row_nanmedian(s) / np.sqrt(2 * np.log(2))
        out[ok] = med * np.sqrt(coords[ok] / (coords[ok] - unknowns))
    return out


def _row_nanmedian(s: np.ndarray) -> np.ndarray:
    """np.nanmedian(s, axis=1) of a (K, N) array with a finite value in every row, the
    same numbers: one sort (NaN last) and the middle of each row's finite values, without
    nanmedian's per-row Python work."""
    srt = np.sort(s, axis=1)
    n = np.isfinite(s).sum(axis=1)
    rows = np.arange(len(s))
    lo, hi = srt[rows, (n - 1) // 2], srt[rows, n // 2]
    return np.where(n % 2 == 1, lo, (lo + hi) / 2)


def _robust_noise_px(ev: dict[str, np.ndarray], unknowns: int) -> float:
    """The median of `_robust_noise_per_key` (0 when no keyframe has enough)."""
    per = _robust_noise_per_key(ev, unknowns)
    per = per[np.isfinite(per)]
    return float(np.median(per)) if per.size else 0.0


def _noise_px(ev: dict[str, np.ndarray], unknowns: int) -> float:
    """Tracing noise per pixel coordinate estimated from the fitted residuals (median
    over keyframes, corrected for the unknowns the fit absorbed)."""
    coords = 2 * ev["seen"].sum(axis=(1, 2))
    ok = coords > unknowns
    if not ok.any():
        return 0.0
    per_key = np.sqrt(ev["e2"].sum(axis=(1, 2))[ok] / (coords[ok] - unknowns))
    return float(np.median(per_key))


def _noise_per_key(ev: dict[str, np.ndarray], unknowns: int) -> np.ndarray:
    """`_noise_px`'s per-keyframe values, NaN where a keyframe has too few coordinates."""
    coords = 2 * ev["seen"].sum(axis=(1, 2))
    ok = coords > unknowns
    out = np.full(len(coords), np.nan)
    out[ok] = np.sqrt(ev["e2"].sum(axis=(1, 2))[ok] / (coords[ok] - unknowns))
    return out


def _rms(ev: dict[str, np.ndarray]) -> np.ndarray:
    n = ev["seen"].sum(axis=(1, 2))
    return np.sqrt(ev["e2"].sum(axis=(1, 2)) / np.maximum(n, 1))


def _link_rms(ev: dict[str, np.ndarray], L: int) -> np.ndarray:
    e2 = ev["e2"][:, :, :2 * L].reshape(ev["e2"].shape[0], -1, L, 2)
    n = ev["seen"][:, :, :2 * L].reshape(e2.shape).sum(axis=(1, 3))
    with np.errstate(invalid="ignore"):
        return np.where(n > 0, np.sqrt(e2.sum(axis=(1, 3)) / np.maximum(n, 1)), np.nan)


def params_from(values: Mapping[str, Any]) -> ConstrainedParams:
    fields = ConstrainedParams.__dataclass_fields__
    return ConstrainedParams(**{k: v for k, v in values.items() if k in fields})


# The names the refit modules (limb_swaps, outlier_refit) type their arguments by; they
# receive the instances and never import the classes at run time (no import cycle).
Problem = _Problem
FitState = _State
