"""The analytic solve: joint rotations from triangulated segments (thesis §3.1).

Analytic and exact, no search. Walk the tree from the root; every joint's local rotation
(relative to its parent) is found from the traced segments attached to it:

* A joint that is a traced link (it has a tip at non-zero distance) gets
      Q = S · T(θ)
  with S the shortest-arc rotation taking the link's rest direction r (the tip offset, in
  the parent's frame at rest) onto the traced direction d expressed in the parent's frame,
  and T(θ) the rotation by θ about r.

  **Twist** θ is therefore the angle, right-handed about the link's own axis (joint -> tip),
  between the solved pose and the swing-only pose S: rotating the swing-only limb about
  its own axis by θ gives the solved limb (S T(θ) = R_d(θ) S). Conversely the twist of any
  rotation Q is the angle of the twist factor of its swing-twist decomposition about r
  (`twist_angles`), so a hand-entered value reads back exactly. θ is the hand-entered
  value from the trace (`TraceKey.twist`, meant for the near-vertical links whose twist a
  segment cannot show), else the link's `default_twist`.

* A joint that has no traced link of its own (a zero-length bone, e.g. the CMU root whose
  children all start at its origin) is oriented by the start points of the traced links
  rigidly attached to it (children, and grandchildren through motionless joints): the
  rotation that best maps their rest positions onto the traced ones (Kabsch, by SVD).

* Anything else (motionless or untraced joints) stays at rest.

"Traced direction" is set by `aim`: "segment" (the thesis's) takes each link's own traced
segment; "tip" (metric data) aims from where the solved figure puts the joint at the traced
tip (averaged with the starts of child links drawn there), and fits joints that carry
traced off-axis points (chest and shoulders, pelvis and hips) to all of them, so noise does
not pile up down a chain. Both are exact on noiseless data; see `solve_observations`.

A link missing from a keyframe keeps its rotation from the previous keyframe of the batch
in which it was present (flagged CARRIED), or rest if there is none (flagged REST).
Manual overrides (from the editor's limb tweaks) are then applied per keyframe and link
as `Q <- O · Q` with O = Euler offsets [x, y, z] in degrees composed in the joint's own
channel order: the limb is rotated about its parent's axes at the joint (flagged HAND_SET).

The thesis's own check is kept: each rest segment is rotated by the solved world rotation
and compared with the traced segment; the angle per link is reported (`check_angles`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim.motion import CARRIED, HAND_SET, REST, SOLVED, Pose
from nodes.anim.rotations import (
    IDENTITY,
    kabsch,
    quat_matrices,
    quat_multiply,
    shortest_arc,
    twist_angles,
    wahba,
)
from nodes.anim.segments import Segments3D
from nodes.anim.skeleton import Skeleton

LINK, RIGID, FIXED = "link", "rigid", "fixed"


# --- the plan: how each joint of a skeleton is solved ----------------------

@dataclass(frozen=True)
class JointPlan:
    kind: str  # LINK, RIGID or FIXED
    link: int = -1  # LINK: column of this joint's own traced link
    extra: tuple[int, ...] = ()  # LINK: columns of off-axis link starts rigid in this frame
    extra_local: np.ndarray | None = None  # LINK: (n, 3) their rest positions, joint frame
    attached: tuple[int, ...] = ()  # RIGID: columns of links whose start is rigid in this frame
    local: np.ndarray | None = None  # RIGID: (n, 3) rest positions of those starts, joint frame


@dataclass(frozen=True, eq=False)
class SolvePlan:
    skeleton: Skeleton
    links: tuple[str, ...]  # columns of the arrays the solver reads
    joints: tuple[JointPlan, ...]
    root_attached: tuple[int, ...]  # columns whose start is rigid in the root frame
    root_local: np.ndarray  # (n, 3) their rest positions relative to the root joint
    tip_peers: tuple[tuple[int, ...], ...] = ()  # per link column: child links starting at its tip


@lru_cache(maxsize=32)
def plan_for(skeleton: Skeleton) -> SolvePlan:
    links = tuple(skeleton.links)
    col = {skeleton.index(n): c for c, n in enumerate(links)}
    plans = []
    tol = 1e-6 * skeleton.height()  # once: height() is linear in joints
    for i in range(len(skeleton)):
        cols, local = _attached_starts(skeleton, i, col)
        if i in col:
            r = skeleton.tip_offsets[i] / np.linalg.norm(skeleton.tip_offsets[i])
            off = np.linalg.norm(np.cross(local, r), axis=1) > tol
            plans.append(JointPlan(LINK, link=col[i], extra=tuple(np.array(cols, int)[off]),
                                   extra_local=local[off]))
            continue
        if len(cols) >= 3 and _spans_plane(local):
            plans.append(JointPlan(RIGID, attached=tuple(cols), local=local))
        else:
            plans.append(JointPlan(FIXED))
    rcols, rlocal = _attached_starts(skeleton, 0, col)
    if 0 in col:  # the root's own link starts at the root itself
        rcols, rlocal = [col[0]] + rcols, np.vstack([np.zeros((1, 3)), rlocal])
    peers = tuple(tuple(col[c] for c in skeleton.children(skeleton.index(n)) if c in col and
                        np.allclose(skeleton.offsets[c], skeleton.tip_offsets[skeleton.index(n)]))
                  for n in links)
    return SolvePlan(skeleton, links, tuple(plans), tuple(rcols), rlocal.reshape(-1, 3), peers)


def _attached_starts(skeleton: Skeleton, i: int, col: Mapping[int, int]
                     ) -> tuple[list[int], np.ndarray]:
    """Traced links whose joint sits rigidly in joint i's frame: its children, and further
    descendants reached only through joints that stay at rest (not traced, not rigid)."""
    cols, local = [], []
    stack = [(c, skeleton.offsets[c]) for c in skeleton.children(i)]
    while stack:
        j, pos = stack.pop()
        if j in col:
            cols.append(col[j])
            local.append(pos)
        elif not skeleton.joints[j].traceable or np.linalg.norm(skeleton.tip_offsets[j]) < 1e-9:
            stack.extend((c, pos + skeleton.offsets[c]) for c in skeleton.children(j))
    return cols, np.array(local, float).reshape(-1, 3)


def _spans_plane(local: np.ndarray) -> bool:
    c = local - local.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return len(s) >= 2 and s[1] > 1e-6 * max(s[0], 1e-12)


# --- the batched solve -----------------------------------------------------

@dataclass(frozen=True, eq=False)
class Observations:
    """Arrays the solver reads, one row per keyframe, one column per plan link."""

    frames: np.ndarray  # (K,)
    starts: np.ndarray  # (K, L, 3) traced joint positions
    ends: np.ndarray  # (K, L, 3) traced tip positions
    valid: np.ndarray  # (K, L) link traced at that keyframe
    twist: np.ndarray  # (K, L) hand-entered twist, degrees; NaN = link default
    root: np.ndarray  # (K, 3) traced root mark; NaN where none
    metric: bool
    heading: np.ndarray | None = None  # (K, L) hand-entered world heading, deg; NaN = none


def observations(plan: SolvePlan, segs: Sequence[Segments3D]) -> Observations:
    K, L = len(segs), len(plan.links)
    starts = np.zeros((K, L, 3))
    ends = np.zeros((K, L, 3))
    valid = np.zeros((K, L), bool)
    twist = np.full((K, L), np.nan)
    root = np.full((K, 3), np.nan)
    col = {n: c for c, n in enumerate(plan.links)}
    rows, cols, both = _traced(col, segs)
    if len(rows):
        starts[rows, cols], ends[rows, cols] = both[:, 0], both[:, 1]
        valid[rows, cols] = True
    for k, s in enumerate(segs):
        for name, t in s.twist.items():
            c = col.get(name)
            if c is not None:
                twist[k, c] = t
        if s.root is not None:
            root[k] = s.root
    units = {s.units for s in segs}
    if len(units) > 1:
        raise ValueError(f"segments mix units {sorted(units)}")
    frames = np.array([s.frame for s in segs], dtype=np.int64)
    heading = np.full((K, L), np.nan)
    for k, s in enumerate(segs):
        for name, h in getattr(s, "heading", {}).items():
            c = col.get(name)
            if c is not None:
                heading[k, c] = h
    return Observations(frames, starts, ends, valid, twist, root, units != {"px"}, heading)


def _traced(col: Mapping[str, int], segs: Sequence[Segments3D]
            ) -> tuple[list[int], list[int], np.ndarray]:
    """Every traced segment of the plan's links: key rows, link columns, (n, 2, 3) ends.
    Gathered first, then written with one fancy-indexed assignment (an element write per
    link and key dominated the batched solve)."""
    rows, cols, arrays = [], [], []
    for k, s in enumerate(segs):
        for name, seg in s.segments.items():
            c = col.get(name)
            if c is not None:
                rows.append(k)
                cols.append(c)
                arrays.append(seg)
    both = np.concatenate(arrays, axis=0).reshape(-1, 2, 3) if arrays else \
        np.zeros((0, 2, 3))
    return rows, cols, both


def traced_vectors(plan: SolvePlan, segs: Sequence[Segments3D]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """`observations`' valid (K, L) and ends - starts (K, L, 3), the same bits, alone:
    all the check reads (not twists, root marks and headings)."""
    K, L = len(segs), len(plan.links)
    valid = np.zeros((K, L), bool)
    vec = np.zeros((K, L, 3))
    rows, cols, both = _traced({n: c for c, n in enumerate(plan.links)}, segs)
    if len(rows):
        vec[rows, cols] = both[:, 1] - both[:, 0]
        valid[rows, cols] = True
    return valid, vec


Overrides = Mapping[int, Mapping[str, Sequence[float]]]


@dataclass(frozen=True, eq=False)
class Solution:
    quats: np.ndarray  # (K, J, 4) local rotations
    world: np.ndarray  # (K, J, 4) world rotations
    root: np.ndarray  # (K, 3) metres (rest root height when the segments are in pixels)
    provenance: np.ndarray  # (K, J) object array of SOLVED/CARRIED/REST/HAND_SET


AIMS = ("segment", "tip")
# the provenance kinds as 0-d object arrays: np.where picks them into an object array
# without making a string array and a Python str per element first (`astype(object)`)
_SOLVED, _REST = np.array(SOLVED, dtype=object), np.array(REST, dtype=object)


def solve_observations(plan: SolvePlan, obs: Observations,
                       overrides: Overrides | None = None, aim: str = "segment",
                       carry_start: np.ndarray | None = None) -> Solution:
    """Solve every keyframe at once, joint by joint down the tree.

    `aim` "segment" (the thesis's): each link turns onto its own traced segment's
    direction. "tip" (metric data only; pixel data falls back to "segment"): each link aims
    from where the solved figure puts its joint at the traced tip, averaged with the traced
    starts of the child links that begin there. Both are exact on noiseless data; with
    noise "tip" keeps direction errors from piling up along a chain (the hand follows the
    traced hand, not the sum of every arm segment's error), and a joint with traced
    off-axis points (chest and shoulders, pelvis and hips) is fitted to all of them, which
    also reads its twist from the data unless a twist was entered by hand.

    `carry_start` (K,): the first row each row may carry a missing link from (default: any
    earlier row), so several independent windows can be solved in one batch."""
    if aim not in AIMS:
        raise ValueError(f"aim must be one of {AIMS}, got {aim!r}")
    sk = plan.skeleton
    K, J = len(obs.frames), len(sk)
    quats = np.tile(IDENTITY, (K, J, 1))
    world = np.tile(IDENTITY, (K, J, 1))
    # the world rotations as matrices too: each level rotates by its parents' (twice)
    wmat = np.tile(np.eye(3), (K, J, 1, 1))
    prov = np.full((K, J), REST, dtype=object)
    offs = _override_rotations(sk, obs.frames, overrides or {})
    tip_mode = aim == "tip" and obs.metric
    rest_root = np.tile(sk.rest_positions[0], (K, 1))
    if tip_mode:
        targets, tvalid = _tip_targets(plan, obs)
        pos = np.zeros((K, J, 3))
    else:
        targets, tvalid = obs.ends - obs.starts, obs.valid
    simple = _simple_links(plan, obs, offs, tip_mode)
    # joints that stay at rest below a parent (no override): one step per level too
    rest = [plan.joints[i].kind == FIXED and sk.parents[i] >= 0 and i not in offs
            for i in range(J)]
    for level in _levels(sk):
        batch = [i for i in level if simple[i]]
        if batch:  # most joints: one vectorised step for the whole level
            _solve_level(sk, plan, batch, obs, targets, tvalid, tip_mode, carry_start,
                         quats, world, wmat, prov, pos if tip_mode else None)
        still = [i for i in level if rest[i]]
        if still:
            _rest_level(sk, still, quats, world, wmat, prov, pos if tip_mode else None)
        for i in level:
            if not simple[i] and not rest[i]:
                _solve_joint(sk, plan, i, obs, targets, tvalid, tip_mode, carry_start, offs,
                             rest_root, quats, world, wmat, prov, pos if tip_mode else None)
    root = pos[:, 0] if tip_mode else _roots(plan, obs, world[:, 0])
    return Solution(quats, world, root, prov)


def _levels(sk: Skeleton) -> list[list[int]]:
    """Joints grouped by depth in the tree (parents before children)."""
    depth = np.zeros(len(sk), np.int64)
    for i, p in enumerate(sk.parents):
        depth[i] = depth[p] + 1 if p >= 0 else 0
    order = np.argsort(depth, kind="stable")
    bounds = np.flatnonzero(np.diff(depth[order])) + 1
    return [list(map(int, g)) for g in np.split(order, bounds)] if len(sk) else []


def _simple_links(plan: SolvePlan, obs: Observations, offs: dict, tip_mode: bool
                  ) -> np.ndarray:
    """(J,) joints solved by the plain swing + twist of `_solve_level`: traced links below
    the root with no off-axis fit, no override and no heading."""
    sk = plan.skeleton
    out = np.zeros(len(sk), bool)
    for i, jp in enumerate(plan.joints):
        if jp.kind != LINK or sk.parents[i] < 0 or i in offs or (tip_mode and jp.extra):
            continue
        if obs.heading is not None and not np.isnan(obs.heading[:, jp.link]).all():
            continue
        out[i] = True
    return out


@lru_cache(maxsize=256)
def _level_plan(plan: SolvePlan, idx: tuple[int, ...]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A level's joints, their parents, link columns, rest offsets (n, 3, 1), unit rest
    link axes (n, 3) and default twists: the same on every call."""
    sk = plan.skeleton
    ix = np.array(idx, dtype=np.int64)
    cols = np.array([plan.joints[i].link for i in idx], dtype=np.int64)
    r = sk.tip_offsets[ix] / np.linalg.norm(sk.tip_offsets[ix], axis=1, keepdims=True)
    default = np.array([sk.joints[i].default_twist for i in idx], float)
    return ix, sk.parents[ix], cols, sk.offsets[ix][:, :, None], r, default


def _solve_level(sk: Skeleton, plan: SolvePlan, idx: list[int], obs: Observations,
                 targets: np.ndarray, tvalid: np.ndarray, tip_mode: bool,
                 carry_start: np.ndarray | None, quats: np.ndarray, world: np.ndarray,
                 wmat: np.ndarray, prov: np.ndarray, pos: np.ndarray | None) -> None:
    """`_solve_link` and `_carry` for many joints of one depth at once (in place). The
    rotations by hand (`quat_multiply`, the parents' matrices `wmat`): a level is ~5
    joints x K keys, where scipy's per-call cost was most of the solve (docs/solve.md)."""
    K, n = len(obs.frames), len(idx)
    ix, par, cols, offsets, r, default = _level_plan(plan, tuple(idx))
    parent = wmat[:, par]  # (K, n, 3, 3)
    if pos is not None:
        pos[:, ix] = pos[:, par] + (parent @ offsets)[..., 0]
        d = targets[:, cols] - pos[:, ix]
    else:
        d = targets[:, cols]
    local = (d[..., None, :] @ parent)[..., 0, :]  # parent^T d: in the parent's frame
    norm = np.sqrt(np.einsum("...i,...i->...", local, local))
    ok = tvalid[:, cols] & (norm > 1e-12)
    rr = np.empty_like(local)
    rr[...] = r
    local = np.where(ok[..., None], local / np.where(norm > 1e-12, norm, 1.0)[..., None], rr)
    q = shortest_arc(rr.reshape(-1, 3), local.reshape(-1, 3)).reshape(K, n, 4)
    twist = obs.twist[:, cols]
    theta = np.deg2rad(np.where(np.isnan(twist), default, twist))
    if theta.any():
        t = Rotation.from_rotvec((theta[..., None] * rr).reshape(-1, 3)).as_quat()
        q = quat_multiply(q, t.reshape(K, n, 4))
    # carrying, every column at once (as `_carry`)
    p = np.where(ok, _SOLVED, _REST)
    if not ok.all():
        rows = np.arange(K)[:, None]
        last = np.maximum.accumulate(np.where(ok, rows, -1), axis=0)
        if carry_start is not None:
            last = np.where(last >= np.asarray(carry_start)[:, None], last, -1)
        carried = ~ok & (last >= 0)
        kk, cc = np.nonzero(carried)
        q[kk, cc] = q[last[kk, cc], cc]
        q[~ok & (last < 0)] = IDENTITY
        p[carried] = CARRIED
    prov[:, ix] = p
    quats[:, ix] = q
    w = quat_multiply(world[:, par], q)
    world[:, ix] = w
    wmat[:, ix] = quat_matrices(w)


def _rest_level(sk: Skeleton, idx: list[int], quats: np.ndarray, world: np.ndarray,
                wmat: np.ndarray, prov: np.ndarray, pos: np.ndarray | None) -> None:
    """Fixed joints of one depth below their parents (in place), as `_solve_joint` makes
    each: at rest, carried by the parent's world rotation."""
    ix = np.array(idx)
    par = sk.parents[ix]
    if pos is not None:
        pos[:, ix] = pos[:, par] + (wmat[:, par] @ sk.offsets[ix][:, :, None])[..., 0]
    quats[:, ix] = IDENTITY
    prov[:, ix] = REST
    world[:, ix] = world[:, par]
    wmat[:, ix] = wmat[:, par]


def _solve_joint(sk: Skeleton, plan: SolvePlan, i: int, obs: Observations,
                 targets: np.ndarray, tvalid: np.ndarray, tip_mode: bool,
                 carry_start: np.ndarray | None, offs: dict, rest_root: np.ndarray,
                 quats: np.ndarray, world: np.ndarray, wmat: np.ndarray, prov: np.ndarray,
                 pos: np.ndarray | None) -> None:
    """One joint of any kind (in place): link, rigid, fixed, root, fitted, overridden.
    The parent's rotation as its matrix (`wmat`), as `_solve_level` uses it."""
    K = len(obs.frames)
    jp = plan.joints[i]
    p = sk.parents[i]
    parent = wmat[:, p] if p >= 0 else None  # (K, 3, 3); None: the world frame
    if tip_mode and p >= 0:
        pos[:, i] = pos[:, p] + parent @ sk.offsets[i]
    elif tip_mode and jp.kind == LINK:  # a root link aims from the traced root
        pos[:, i] = root_positions(plan, obs, None, rest_root)
    if jp.kind == LINK:
        c = jp.link
        d = targets[:, c] - pos[:, i] if tip_mode else targets[:, c]
        q, ok = _solve_link(sk, i, parent, d, tvalid[:, c], obs.twist[:, c])
        if tip_mode and jp.extra and p < 0:
            q, pos[:, 0] = _fit_root(sk, jp, obs, targets[:, c], q, ok, pos[:, 0])
        elif tip_mode and jp.extra:
            q = _fit_attached(sk, i, jp, parent, d, obs, pos[:, i], q, ok)
        if obs.heading is not None:
            q = _apply_heading(sk, i, world[:, p] if p >= 0 else None, q, ok,
                               obs.heading[:, c])
    elif jp.kind == RIGID:
        cols = list(jp.attached)
        # the parent's inverse on each start (x @ M is M^T x); the root's is the identity
        starts = obs.starts[:, cols]
        pts = starts @ parent if parent is not None else starts
        q, ok = kabsch(jp.local, pts, obs.valid[:, cols].astype(float))
    else:
        q, ok = np.tile(IDENTITY, (K, 1)), np.zeros(K, bool)
    q, prov[:, i] = _carry(q, ok, FIXED if jp.kind == FIXED else jp.kind, carry_start)
    if i in offs:
        has, rot = offs[i]
        q[has] = (rot[has] * Rotation.from_quat(q[has])).as_quat()
        prov[has, i] = HAND_SET
    quats[:, i] = q
    world[:, i] = q if p < 0 else quat_multiply(world[:, p], q)
    wmat[:, i] = quat_matrices(world[:, i] / np.linalg.norm(world[:, i], axis=1,
                                                             keepdims=True))
    if tip_mode and i == 0 and jp.kind != LINK:
        pos[:, 0] = root_positions(plan, obs, world[:, 0], rest_root, wmat[:, 0])


def _apply_heading(sk: Skeleton, i: int, parent: np.ndarray | None, q: np.ndarray,
                   ok: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Turn link i about its own axis where a world heading was entered, so its front
    faces that way (`nodes.anim.heading`); the link's direction is unchanged. `parent`:
    its parent's world rotations (K, 4), None for the root."""
    rows = np.flatnonzero(ok & ~np.isnan(heading))
    if not len(rows):
        return q
    from nodes.anim.heading import twist_for_heading

    r = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
    par = Rotation.from_quat(parent[rows]) if parent is not None else \
        Rotation.identity(len(rows))
    delta, _ = twist_for_heading(par, q[rows], r, heading[rows])
    q = q.copy()
    q[rows] = (Rotation.from_quat(q[rows]) * Rotation.from_rotvec(
        np.deg2rad(delta)[:, None] * r)).as_quat()
    return q


def _fit_attached(sk: Skeleton, i: int, jp: JointPlan, parent: np.ndarray, d: np.ndarray,
                  obs: Observations, here: np.ndarray, q: np.ndarray, ok: np.ndarray
                  ) -> np.ndarray:
    """Aim mode "tip" on a joint with traced off-axis points (a chest with its shoulders,
    a pelvis with its hips): the rotation that best fits the tip and those points from the
    solved joint (Wahba). A hand-entered twist still wins: the fit's twist about the link
    axis is replaced by it, so the value is honoured exactly. `parent`: (K, 3, 3)."""
    cols = list(jp.extra)
    local = np.vstack([sk.tip_offsets[i][None], jp.extra_local])
    world = np.concatenate([d[:, None], obs.starts[:, cols] - here[:, None]], axis=1)
    world = world @ parent  # in the parent's frame (x @ M is M^T x)
    weight = np.concatenate([ok[:, None], obs.valid[:, cols]], axis=1).astype(float)
    fit, good = wahba(local, world, weight)
    good &= ok
    if not good.any():
        return q
    fit = _hand_twist(sk, i, fit, obs.twist[:, jp.link], good)
    out = q.copy()
    out[good] = fit[good]
    return out


def _fit_root(sk: Skeleton, jp: JointPlan, obs: Observations, target: np.ndarray,
              q: np.ndarray, ok: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Aim mode "tip" on a root link with off-axis points: position and rotation together,
    fitted (Kabsch) to the root mark, the link's start, its tip target and those points;
    a hand-entered twist replaces the fit's twist as in `_fit_attached`."""
    cols = list(jp.extra)
    zero = np.zeros((2, 3))
    local = np.vstack([zero, sk.tip_offsets[0][None], jp.extra_local])
    world = np.concatenate([np.nan_to_num(obs.root)[:, None], obs.starts[:, jp.link, None],
                            target[:, None], obs.starts[:, cols]], axis=1)
    weight = np.concatenate([~np.isnan(obs.root).any(axis=1, keepdims=True),
                             obs.valid[:, [jp.link, jp.link]], obs.valid[:, cols]],
                            axis=1).astype(float)
    fit, good = kabsch(local, world, weight)
    good &= ok
    if not good.any():
        return q, pos
    fit = _hand_twist(sk, 0, fit, obs.twist[:, jp.link], good)
    # the fitted keys only: a key with nothing traced has no weight to divide by
    w = weight[good]
    wsum = w.sum(axis=1, keepdims=True)
    cw = (w[..., None] * world[good]).sum(axis=1) / wsum
    cl = (w[..., None] * local[None]).sum(axis=1) / wsum
    q, pos = q.copy(), pos.copy()
    q[good], pos[good] = fit[good], cw - Rotation.from_quat(fit[good]).apply(cl)
    return q, pos


def _hand_twist(sk: Skeleton, i: int, fit: np.ndarray, twist: np.ndarray, good: np.ndarray
                ) -> np.ndarray:
    """Replace the twist about link i's rest axis by the hand-entered one where given."""
    r = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
    fix = good & ~np.isnan(twist)
    if fix.any():
        have = np.deg2rad(twist_angles(fit[fix], r) - twist[fix])
        fit = fit.copy()
        undo = Rotation.from_rotvec(-have[:, None] * r)
        fit[fix] = (Rotation.from_quat(fit[fix]) * undo).as_quat()
    return fit


def _tip_targets(plan: SolvePlan, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """(K, L, 3) each link's traced tip averaged with its peers' traced starts; (K, L) ok."""
    tot = obs.ends * obs.valid[..., None]
    n = obs.valid.astype(float)
    for c, peers in enumerate(plan.tip_peers):
        for pc in peers:
            tot[:, c] += obs.starts[:, pc] * obs.valid[:, pc, None]
            n[:, c] += obs.valid[:, pc]
    return tot / np.maximum(n, 1)[..., None], obs.valid


def _solve_link(sk: Skeleton, i: int, parent: np.ndarray | None, d: np.ndarray,
                valid: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swing + twist of link i onto directions d (K, 3), seen from its parent's world
    rotations (K, 3, 3; None: the world frame)."""
    r = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
    local = (d[:, None, :] @ parent)[:, 0] if parent is not None and len(d) else d
    local = local.reshape(-1, 3)
    n = np.linalg.norm(local, axis=1)
    ok = valid & (n > 1e-12)
    local = np.where(ok[:, None], local / np.where(n > 1e-12, n, 1.0)[:, None], r)
    swing = shortest_arc(np.broadcast_to(r, local.shape), local)
    theta = np.deg2rad(np.where(np.isnan(twist), sk.joints[i].default_twist, twist))
    if not theta.any():
        return swing, ok
    t = Rotation.from_rotvec(theta[:, None] * r).as_quat()
    return quat_multiply(swing, t), ok


def _carry(q: np.ndarray, ok: np.ndarray, kind: str, start: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Fill keyframes where the joint could not be solved from the last one where it was
    (not before row `start[k]`, when given)."""
    K = len(q)
    prov = np.where(ok, _SOLVED, _REST)
    if kind == FIXED or ok.all():
        return q, prov
    last = np.maximum.accumulate(np.where(ok, np.arange(K), -1)) if K else np.zeros(0, int)
    if start is not None:
        last = np.where(last >= start, last, -1)
    carried = ~ok & (last >= 0)
    q = q.copy()
    q[carried] = q[last[carried]]
    q[~ok & (last < 0)] = IDENTITY
    prov[carried] = CARRIED
    return q, prov


def _override_rotations(sk: Skeleton, frames: np.ndarray, overrides: Overrides
                        ) -> dict[int, tuple[np.ndarray, Rotation]]:
    """joint -> (keyframes that have an override, their offset rotations (K,)). A frame
    may appear in several rows (windows solved in one batch): each row gets it."""
    out: dict[int, tuple[np.ndarray, Rotation]] = {}
    rows: dict[int, list[int]] = {}
    for k, f in enumerate(frames.tolist()):
        rows.setdefault(int(f), []).append(k)
    for frame, per_link in overrides.items():
        k = rows.get(int(frame))
        if k is None:
            continue
        for name, xyz in per_link.items():
            i = sk.index(name)
            has, eul = out.get(i, (np.zeros(len(frames), bool), np.zeros((len(frames), 3))))
            order = sk.joints[i].order
            xyz = np.asarray(xyz, float).reshape(3)
            has[k], eul[k] = True, [xyz["XYZ".index(a.upper())] for a in order]
            out[i] = (has, eul)
    return {i: (has, Rotation.from_euler(sk.joints[i].order, eul, degrees=True))
            for i, (has, eul) in out.items()}


def _roots(plan: SolvePlan, obs: Observations, root_world: np.ndarray) -> np.ndarray:
    """Metric data: the traced root position. Pixel data: the rest root (the node
    rotoscope.bounding_volume_scale places it)."""
    rest = np.tile(plan.skeleton.rest_positions[0], (len(obs.frames), 1))
    return root_positions(plan, obs, root_world, rest) if obs.metric else rest


def root_positions(plan: SolvePlan, obs: Observations, root_world: np.ndarray | None,
                   fallback: np.ndarray, root_matrix: np.ndarray | None = None) -> np.ndarray:
    """(K, 3) root in the units of the observations: the mean of the traced root mark and
    the start points of the links rigid in the root frame, mapped back by the solved root
    rotation (without `root_world`, only those starting at the root itself;
    `root_matrix`: the same rotations as matrices, when the caller has them)."""
    has = ~np.isnan(obs.root).any(axis=1)
    tot = np.where(has[:, None], obs.root, 0.0)
    n = has.astype(float)
    if plan.root_attached:
        cols = np.array(plan.root_attached)
        local = plan.root_local
        if root_world is None:
            keep = np.linalg.norm(local, axis=1) < 1e-12
            cols, local = cols[keep], local[keep]
        if len(cols):
            w = obs.valid[:, cols].astype(float)
            est = obs.starts[:, cols]
            if root_world is not None:
                m = root_matrix if root_matrix is not None else quat_matrices(
                    root_world / np.linalg.norm(root_world, axis=1, keepdims=True))
                est = est - local @ m.transpose(0, 2, 1)  # each row x @ M^T is M x
            tot = tot + (w[..., None] * est).sum(axis=1)
            n = n + w.sum(axis=1)
    return np.where((n > 0)[:, None], tot / np.maximum(n, 1)[:, None], fallback)


# --- the thesis's check ----------------------------------------------------

def check_angles(plan: SolvePlan, obs: Observations, world: np.ndarray) -> np.ndarray:
    """(K, L) degrees between each rest segment rotated by the solved world rotation and
    the traced segment; NaN where the link was not traced."""
    return _check(plan, obs.valid, obs.ends - obs.starts, world)


def _check(plan: SolvePlan, valid: np.ndarray, traced: np.ndarray, world: np.ndarray
           ) -> np.ndarray:
    """`check_angles` from the traced mask (K, L) and segments (K, L, 3)."""
    sk = plan.skeleton
    idx = sk.link_indices
    rest = sk.tip_offsets[idx]
    K, L = valid.shape
    solved = Rotation.from_quat(world[:, idx].reshape(-1, 4)).apply(np.tile(rest, (K, 1)))
    return np.where(valid, _angle(solved.reshape(K, L, 3), traced), np.nan)


# a solved key's check inputs: world rotations (J, 4), traced mask (L,), segments (L, 3)
CheckRows = tuple[np.ndarray, np.ndarray, np.ndarray]


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors, robust near 0 (atan2 of |a x b| and a . b)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.rad2deg(np.arctan2(cross, np.einsum("...i,...i->...", a, b)))


# --- Segments3D -> Pose ----------------------------------------------------

def solve_keys(skeleton: Skeleton, segs: Sequence[Segments3D],
               overrides: Overrides | None = None, aim: str = "segment") -> list[Pose]:
    """Solve many keyframes in one batch (sorted by frame; carrying runs in that order)."""
    plan = plan_for(skeleton)
    segs = sorted(segs, key=lambda s: s.frame)
    sol = solve_observations(plan, observations(plan, segs), overrides, aim)
    names = skeleton.names
    return [Pose(skeleton, int(s.frame), sol.root[k], sol.quats[k],
                 dict(zip(names, sol.provenance[k], strict=True))) for k, s in enumerate(segs)]


def check_report(skeleton: Skeleton, segs: Sequence[Segments3D], poses: Sequence[Pose],
                 made: Mapping[int, CheckRows] | None = None) -> dict[str, Any]:
    """Per keyframe and link, the thesis's check angle; plus provenance counts. `made`:
    by frame, the solve's own rows for these poses (`solve_windowed`'s `kept`: the same
    world rotations and traced segments, not made again); the keys it lacks (a split
    shot's keys solved by another worker) are made here. A key's angles are its own row's
    alone, so they do not depend on which other keys came with rows."""
    plan = plan_for(skeleton)
    by_frame = {p.frame: p for p in poses}
    segs = [s for s in sorted(segs, key=lambda s: s.frame) if s.frame in by_frame]
    made = made or {}
    rows = [made.get(s.frame) for s in segs]
    lack = [k for k, r in enumerate(rows) if r is None]
    if lack:
        valid, vec = traced_vectors(plan, [segs[k] for k in lack])
        from nodes.anim.motion import world_rotations

        quats = np.array([by_frame[segs[k].frame].quats for k in lack]
                         ).reshape(-1, len(skeleton), 4)
        world = world_rotations(skeleton, quats)
        for i, k in enumerate(lack):
            rows[k] = (world[i], valid[i], vec[i])
    if len(lack) == len(segs):  # none kept: the arrays as made, not split and stacked again
        ang = _check(plan, valid, vec, world) if segs else np.zeros((0, len(plan.links)))
    else:
        world, valid, vec = (np.stack([r[i] for r in rows]) for i in range(3))
        ang = _check(plan, valid, vec, world)
    per_key: dict[int, Any] = {}
    counts: dict[str, int] = {}
    ang_rows = ang.tolist()  # Python floats in one call, not one numpy scalar per link
    for k, s in enumerate(segs):
        mix, carried, hand_set = provenance_mix(by_frame[s.frame].provenance)
        for v, c in mix:
            counts[v] = counts.get(v, 0) + c
        per_key[s.frame] = {
            "check_deg": {n: x for n, x in zip(plan.links, ang_rows[k], strict=True)
                          if x == x},  # x == x: not NaN
            "carried": list(carried), "hand_set": list(hand_set)}
    fin = ang[np.isfinite(ang)]
    return {"keyframes": len(segs), "provenance": counts,
            "check_deg_mean": float(fin.mean()) if fin.size else None,
            "check_deg_max": float(fin.max()) if fin.size else None, "per_key": per_key}


def provenance_mix(prov: Mapping[str, str]) -> tuple[tuple[tuple[str, int], ...],
                                                     tuple[str, ...], tuple[str, ...]]:
    """A pose's provenance as (kind, joints) counts in first-seen order, its carried and
    its hand-set joints; kept per (joint, kind) items: a clip's keys share a few mixes,
    and counting ~30 joints per key was most of the check report's Python."""
    return _mix(tuple(prov.items()))


@lru_cache(maxsize=1024)  # edits make new mixes: never grow without bound
def _mix(items: tuple[tuple[str, str], ...]) -> tuple[tuple[tuple[str, int], ...],
                                                      tuple[str, ...], tuple[str, ...]]:
    counts: dict[str, int] = {}
    for _, v in items:
        counts[v] = counts.get(v, 0) + 1
    return (tuple(counts.items()), tuple(n for n, v in items if v == CARRIED),
            tuple(n for n, v in items if v == HAND_SET))


CARRY_WINDOW = 3  # keyframes back a missing link's rotation is carried from


def solve_windowed(skeleton: Skeleton, segs: Mapping[int, Segments3D | None],
                   order: Sequence[int], keys: Sequence[int], overrides: Overrides | None,
                   aim: str, back: int = CARRY_WINDOW,
                   kept: dict[int, CheckRows] | None = None) -> dict[int, Pose]:
    """Each of `keys` (sorted, all with segments) exactly as `solve_keys` solves it in its
    window: itself and the keys up to `back` places before it in `order` that have
    segments (a missing link is carried from there). Two vectorised passes: every key in
    one batch with no carrying, which is already each key's answer wherever every joint
    solved from its own data; then the windows of the other keys, all in one batch with
    each window's carrying kept inside it. `kept`: filled with each key's `CheckRows`
    (for `check_report` on these poses)."""
    plan = plan_for(skeleton)
    names = skeleton.names
    rows = [segs[k] for k in keys]
    obs = observations(plan, rows)
    sol = solve_observations(plan, obs, overrides, aim, carry_start=np.arange(len(rows)))
    moving = [i for i, jp in enumerate(plan.joints) if jp.kind != FIXED]
    clean = (sol.provenance[:, moving] == SOLVED).all(axis=1) if moving else \
        np.ones(len(rows), bool)
    out = {k: _pose(skeleton, names, sol, r, k) for r, k in enumerate(keys) if clean[r]}
    if kept is not None:
        vec = obs.ends - obs.starts
        kept.update({k: (sol.world[r], obs.valid[r], vec[r]) for r, k in enumerate(keys)
                     if clean[r]})
    redo = [k for r, k in enumerate(keys) if not clean[r]]
    if redo:
        pos = {k: i for i, k in enumerate(order)}
        win_segs, starts, last = [], [], []
        for k in redo:
            i = pos[k]
            win = [w for w in order[max(0, i - back): i + 1] if segs.get(w) is not None]
            starts += [len(win_segs)] * len(win)
            win_segs += [segs[w] for w in win]
            last.append(len(win_segs) - 1)
        wobs = observations(plan, win_segs)
        wsol = solve_observations(plan, wobs, overrides, aim, carry_start=np.array(starts))
        out.update({k: _pose(skeleton, names, wsol, r, k) for k, r in zip(redo, last,
                                                                           strict=True)})
        if kept is not None:
            vec = wobs.ends - wobs.starts
            kept.update({k: (wsol.world[r], wobs.valid[r], vec[r])
                         for k, r in zip(redo, last, strict=True)})
    return out


def _pose(skeleton: Skeleton, names: Sequence[str], sol: Solution, row: int, frame: int
          ) -> Pose:
    return Pose(skeleton, int(frame), sol.root[row], sol.quats[row],
                dict(zip(names, sol.provenance[row], strict=True)))
