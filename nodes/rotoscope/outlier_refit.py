"""Outliers on short links, told apart by time: the constrained solve's second hypothesis.

A short link's tip (a foot, a hand, a head: 10-15 cm, 30-50 px) that a detector missed
by 30 px in one view is not an outlier the fit can see in that keyframe alone. The link
turns until the two views agree again: a 2-view end link has four pixel coordinates for
two unknowns, and a miss in either view can be explained by turning it (the ray of the
missed view meets the sphere of the bone's length somewhere else). The robust fit then
finds a wrong pose with small residuals, or drops both views' tips and keeps a
compromise. Neighbouring keyframes tell the two apart: the link's local rotation
slerped from the nearest keyframes where it is clean predicts where it should be.

So after the redescending refit (`constrained_fit._reject_outliers`), every joint that
carries an endpoint found far off (a *weak* joint) and whose fit disagrees with that
prediction, or lost its endpoints in more than one view (so the fit could not tell
which view missed), gets one hypothesis per view: that view's endpoints of the joint are the
misses; the joint restarts at the prediction and the keyframe is refitted without them
(same redescending loss), so the view that agrees with its neighbours in time fits and
the missed one is left out. A hypothesis is scored on every endpoint (Geman-McClure in
units of the keyframe's own scale, the left-out ones included: each pays for what it
rejects) plus, for each questioned joint, its distance from the prediction (its link's
pixel length times the angle, redescending too, in units of how well slerp predicts the
clean joints of this clip, grown with the neighbours' distance in time). Data decide
first; time breaks what the data leave open. A keyframe takes its best hypothesis whole
when it beats its current fit; settled joints then predict the next pass, which asks
again only near the keyframes that changed. Clean traces
have no weak joint and are left untouched; a joint with fewer than two clean keyframes
to predict it keeps its own fit. A keyframe's result now depends on its neighbours
where, and only where, it has far-off endpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from .temporal import interior_rotation_targets

if TYPE_CHECKING:
    from .constrained_fit import FitState, Problem

REFIT_ITERATIONS = 4  # a hypothesis starts further from its optimum than the first refit
PREDICTION_SIGMAS = 3.0  # the prediction's term has its scale at this many of its errors
PASSES = 3  # of hypotheses: joints settled in one predict the next
NEAR_KEYS = 2  # a pass re-asks the joints within this many keyframes of a change
RIGID_LEVER_M = 0.2  # a joint without its own link (a pelvis): angle counted at this lever


def weak_joints(prob: Problem, far: np.ndarray) -> np.ndarray:
    """(K, V, O) far-off observations -> (K, nd) the dof joints that carry them (the deepest
    joint whose rotation moves the observed point: a tip's own link, a start's parent)."""
    return far_views(prob, far) > 0


def far_views(prob: Problem, far: np.ndarray) -> np.ndarray:
    """(K, V, O) far-off observations -> (K, nd) in how many views each dof joint carries
    one (`weak_joints`)."""
    owner = slot_owner(prob)
    K, V, _ = far.shape
    out = np.zeros((K, V, len(prob.model.dof)), bool)
    ks, vs, os_ = np.nonzero(far & (owner >= 0)[None, None])
    out[ks, vs, owner[os_]] = True
    return out.sum(axis=1)


def slot_owner(prob: Problem) -> np.ndarray:
    """(O,) for each observation slot the deepest dof joint carrying its point (-1: none);
    read only, made once per model (the swap and refit stages ask it several times)."""
    return slot_owner_of(prob.model)


@lru_cache(maxsize=32)
def slot_owner_of(model) -> np.ndarray:
    """`slot_owner` of a fit's model."""
    carries = model.carries[model.slot_point]  # (O, nd)
    size = model.carries.sum(axis=0)  # points each joint carries: the deepest carries fewest
    cost = np.where(carries, size[None], np.iinfo(np.int64).max)
    out = np.where(carries.any(axis=1), np.argmin(cost, axis=1), -1)
    out.flags.writeable = False
    return out


def predict(Q: np.ndarray, times: np.ndarray, clean: np.ndarray, which: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """A fit's local rotations Q (K, N, 3, 3) at sorted times, `clean` (K, N) -> for each (k, n)
    in `which`, Q slerped (or extrapolated) from the two nearest other keyframes where
    the joint is clean, preferring one on each side; and (K, N) |(t - ta)(t - tb)| of
    those two keyframes' times (a linear interpolant's error grows with it: half the
    acceleration times it), NaN where no two exist."""
    K, N = clean.shape
    out = np.tile(np.eye(3), (K, N, 1, 1))
    spread = np.full((K, N), np.nan)
    ks, ns, As, Bs = [], [], [], []
    for n in np.flatnonzero(which.any(axis=0)):
        good = np.flatnonzero(clean[:, n])
        k = np.flatnonzero(which[:, n])
        if len(good) < 2 or not len(k):
            continue
        a, b = _neighbours(good, k)
        ok = a >= 0
        ks.append(k[ok])
        ns.append(np.full(int(ok.sum()), n))
        As.append(a[ok])
        Bs.append(b[ok])
    if not ks:
        return out, spread
    k, n, a, b = (np.concatenate(x) for x in (ks, ns, As, Bs))
    frac = (times[k] - times[a]) / (times[b] - times[a])
    # the fit's own rotations, orthonormal by construction: scipy's check would change
    # nothing (as in the fit's clip prior)
    ra = Rotation.from_matrix(Q[a, n], assume_valid=True)
    rb = Rotation.from_matrix(Q[b, n], assume_valid=True)
    out[k, n] = (ra * Rotation.from_rotvec((ra.inv() * rb).as_rotvec() * frac[:, None])
                 ).as_matrix()
    spread[k, n] = np.abs((times[k] - times[a]) * (times[k] - times[b]))
    return out, spread


def _neighbours(good: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For keyframes k, two of the sorted clean keyframes `good` other than k itself: the
    nearest one each side, else the two nearest on the one side there is; -1 where none."""
    i = np.searchsorted(good, k)  # good[i - 1] < k <= good[i]
    j = i + (good[np.minimum(i, len(good) - 1)] == k)  # first clean after k
    before, after = i - 1, j
    n = len(good)
    both = (before >= 0) & (after < n)
    # both sides; else the two before; else the two after; else none (-1)
    a = np.where(both, before, np.where(before >= 1, before - 1,
                                        np.where(after + 1 < n, after, -1)))
    b = np.where(both, after, np.where(before >= 1, before,
                                       np.where(after + 1 < n, after + 1, -1)))
    ok = a >= 0
    return np.where(ok, good[np.maximum(a, 0)], -1), np.where(ok, good[np.maximum(b, 0)], -1)


def levers(prob: Problem) -> np.ndarray:
    """(nd,) metres a unit turn of each dof joint moves its own link's tip."""
    model = prob.model
    tips = np.linalg.norm(model.skeleton.tip_offsets[model.dof], axis=1) * prob.scale
    return np.where(model.dof_rigid, RIGID_LEVER_M * prob.scale, tips)


def rotation_angles(model, Q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(K, nd) angle between local rotations Q and P (K, nd, 3, 3): the swing of the link's
    direction for a joint with its own link (its twist moves no tip), the whole turn else."""
    r = np.where(model.dof_rigid[:, None], 0.0, model.axis)
    a, b = np.einsum("knij,nj->kni", Q, r), np.einsum("knij,nj->kni", P, r)
    swing = np.arccos(np.clip(np.einsum("kni,kni->kn", a, b), -1.0, 1.0))
    rel = np.einsum("knji,knjl->knil", Q, P)
    whole = np.arccos(np.clip((np.einsum("knii->kn", rel) - 1) / 2, -1.0, 1.0))
    return np.where(model.dof_rigid[None], whole, swing)


def gm_cost(ev: dict[str, np.ndarray], scale: np.ndarray) -> np.ndarray:
    """(K,) Geman-McClure cost of every seen endpoint in units of its keyframe's scale."""
    q = ev["e2"] / scale ** 2
    return np.where(ev["seen"], q / (1 + q), 0.0).sum(axis=(1, 2))


def near_keys(moved: np.ndarray, reach: int) -> np.ndarray:
    """(K,) the keyframes within `reach` of a moved one. Not np.convolve(mode="same")
    alone: that is max(K, kernel) long, so a clip or window of fewer than 2 * reach + 1
    keyframes (a 3-key window at a clip's end) got a longer mask and the next pass failed
    ("operands could not be broadcast")."""
    hits = np.convolve(moved, np.ones(2 * reach + 1), mode="full")
    return hits[reach:reach + len(moved)] > 0


def second_hypothesis(gm: Problem, st: FitState, scale: np.ndarray, cut: np.ndarray,
                      times: np.ndarray, px_per_m: np.ndarray, iterations: int
                      ) -> tuple[FitState, np.ndarray]:
    """From the redescending fit `st` of problem `gm` (robust scale `scale`, (K, 1, 1)):
    for each weak joint (carrying an endpoint beyond `cut`) whose fit disagrees with its
    neighbours' prediction, one hypothesis per view: that view's endpoints of the joint
    are the misses, the joint restarts at the prediction and the keyframe is refitted
    without them. Each is scored on every endpoint (the dropped ones included, so every
    hypothesis pays for what it rejects) plus the joint's distance from the prediction;
    a keyframe takes its best hypothesis whole where it beats the fit as it was. PASSES
    times: joints settled in one pass predict the next. Returns the state and (K,) how
    many hypotheses each keyframe took."""
    model = gm.model
    K = st.root.shape[0]
    taken = np.zeros(K, np.int64)
    if K < 3:
        return st, taken
    ev = gm.evaluated(st)  # the fit just made it
    views = far_views(gm, ev["seen"] & (ev["e2"] > cut ** 2))
    weak = views > 0
    if not weak.any():
        return st, taken
    lever_px = levers(gm)[None] * px_per_m[:, None]  # (K, nd)
    per_time2 = prediction_error(model, st.Q[:, model.dof], times, ~weak, lever_px,
                                 gm.scratch)
    clean = ~weak
    near = np.ones(K, bool)  # keyframes whose neighbourhood changed in the last pass
    for _ in range(PASSES):
        Qd = st.Q[:, model.dof]
        pred, spread = predict(Qd, times, clean, weak)
        # (K, nd) px: the prediction's error grows with its keyframes' distance in time
        s_t = np.maximum(PREDICTION_SIGMAS * per_time2 * np.where(np.isfinite(spread), spread,
                                                                   0.0), scale[:, 0])
        t_a = (lever_px * rotation_angles(model, Qd, pred) / s_t) ** 2
        # a question where the fit disagrees with its neighbours, or where it rejected the
        # joint's endpoints in more than one view (it cannot tell which view missed)
        ask = weak & np.isfinite(spread) & ((t_a > 1.0) | (views > 1)) & near[:, None]
        ks, ds = np.nonzero(ask)
        if not len(ks):
            break
        st, won = _try_views(gm, st, scale, ask, pred, lever_px, s_t, iterations)
        np.add.at(taken, ks[won], 1)
        # what agrees with its neighbours, or was just settled, predicts the next pass
        clean = clean | (weak & ~ask)
        clean[ks[won], ds[won]] = True
        # asked again only where a keyframe within two took a hypothesis (its prediction
        # or its own state moved); the rest would be asked the same question
        moved = np.zeros(K, bool)
        moved[ks[won]] = True
        near = near_keys(moved, NEAR_KEYS)
    return st, taken


def _try_views(gm: Problem, st: FitState, scale: np.ndarray, ask: np.ndarray,
               pred: np.ndarray, lever_px: np.ndarray, s_t: np.ndarray, iterations: int
               ) -> tuple[FitState, np.ndarray]:
    """The per-view hypotheses of `second_hypothesis` for the joints `ask` (K, nd); returns
    the state with the winners taken and which of nonzero(ask) gave its keyframe's."""
    model = gm.model
    ks, ds = np.nonzero(ask)
    V = gm.obs.seen.shape[1]
    owner = slot_owner(gm)
    # rows: (key, joint, dropped view)
    rk, rd, rv = np.repeat(ks, V), np.repeat(ds, V), np.tile(np.arange(V), len(ks))
    sub = subset_problem(gm, rk, scale)
    seen = sub.obs.seen.copy()
    drop = owner[None, :] == rd[:, None]  # (R, O) the joint's own slots
    seen[np.arange(len(rk)), rv] &= ~drop
    hyp = with_observations(sub, replace(sub.obs, seen=seen))
    start = slice_state(st, rk)
    Qs = start.Q[:, model.dof]
    Qs[np.arange(len(rk)), rd] = pred[rk, rd]
    start.Q[:, model.dof] = Qs

    def score(s: FitState, rows: np.ndarray) -> np.ndarray:
        # every endpoint, and every questioned joint of the keyframe against its prediction
        t = (lever_px[rows] * rotation_angles(model, s.Q[:, model.dof], pred[rows])
             / s_t[rows]) ** 2
        return gm_cost(subset_problem(gm, rows, scale).evaluate(s), scale[rows]) \
            + np.where(ask[rows], t / (1 + t), 0.0).sum(axis=1)

    got, s_got = refit(hyp, start, iterations, lambda s: score(s, rk))

    s_hyp = s_got.reshape(len(ks), V)
    s_now = score(slice_state(st, ks), ks)
    best = np.argmin(s_hyp, axis=1)
    win = s_hyp[np.arange(len(ks)), best] < s_now
    # per keyframe the one hypothesis that gains most, whole (root and every joint: a
    # joint's rotation means something only with its parents as that fit left them);
    # another of its joints gets its turn in the next pass, from there
    gain = np.where(win, s_now - s_hyp[np.arange(len(ks)), best], -np.inf)
    out = st.copy()
    chosen = np.zeros(len(ks), bool)
    for k in np.unique(ks[win]):
        i = np.flatnonzero(ks == k)[np.argmax(gain[ks == k])]
        r = i * V + best[i]
        out.Q[k], out.root[k] = got.Q[r], got.root[r]
        chosen[i] = True
    return out, chosen


def refit(prob: Problem, start: FitState, iterations: int,
          score: Callable[[FitState], np.ndarray]) -> tuple[FitState, np.ndarray]:
    """A hypothesis's fit from its restart, two ways, the lower `score` per keyframe: with
    `prob`'s redescending loss alone, and first with Huber at the user's scale (convex
    enough to come in from a start some pixels off, where the redescending loss at a
    clean trace's 1 px scale hardly sees the way, but pulled by the other misses).
    Returns the fit and its score (a row's score reads only its own row: the score of
    the way it took, not scored again)."""
    first = iterations // 2
    rest = iterations - first
    huber = type(prob)(prob.model, prob.views, prob.obs, replace(prob.params, loss="huber"),
                     prob.scale)
    eased = huber.solve(start.copy(), first)
    # the direct fit's first `rest` steps and the eased one's last, in one batch (each
    # key's fit reads only its own row: the same steps as two calls, half the calls on
    # the few keys a hypothesis has); then the direct fit goes on from where it was
    R = len(start.root)
    both = stacked(prob)
    two = both.solve(type(start)(np.concatenate([start.Q, eased.Q]),
                                 np.concatenate([start.root, eased.root])), rest)
    mine = np.arange(R)
    ev = both.evaluated(two)  # the batch's own last evaluation
    direct = prob.solve(slice_state(two, mine), iterations - rest,
                        resume=(both.last_damping[:R], {n: a[:R] for n, a in ev.items()}))
    eased = slice_state(two, mine + R)
    s_eased, s_direct = score(eased), score(direct)
    take = s_eased < s_direct
    direct.take(take, eased)
    return direct, np.where(take, s_eased, s_direct)


def prediction_error(model, Qd: np.ndarray, times: np.ndarray, clean: np.ndarray,
                      lever_px: np.ndarray, memo: dict | None = None) -> float:
    """How far, in pixels per unit of |(t - ta)(t - tb)|, the slerp of a joint's clean
    neighbours misses its clean fit on this clip: the median over interior keys and
    joints (0 when there are none). `memo`: one fit's scratch (its problems' `scratch`),
    where the last answer is kept: the swap stage and the second hypothesis ask it of
    the same fit (compared by value)."""
    args = (Qd, times, clean, lever_px)
    last = memo.get("prediction_error") if memo is not None else None
    if last is not None and last[0] is model and all(
            a.shape == b.shape and np.array_equal(a, b)
            for a, b in zip(last[1], args, strict=True)):
        return last[2]
    out = _prediction_error(model, Qd, times, clean, lever_px)
    if memo is not None:
        memo["prediction_error"] = (model, tuple(np.array(a, copy=True) for a in args), out)
    return out


def _prediction_error(model, Qd: np.ndarray, times: np.ndarray, clean: np.ndarray,
                      lever_px: np.ndarray) -> float:
    target = interior_rotation_targets(Qd, times, orthonormal=True)[1:-1]
    both = clean[1:-1] & clean[:-2] & clean[2:] & (lever_px[1:-1] > 0)
    gap = ((times[1:-1] - times[:-2]) * (times[2:] - times[1:-1]))[:, None]
    err = lever_px[1:-1] * rotation_angles(model, Qd[1:-1], target) / np.maximum(gap, 1e-12)
    err = err[both]
    return float(np.median(err)) if err.size else 0.0


def subset_problem(prob: Problem, rows: np.ndarray, scale: np.ndarray) -> Problem:
    """The problem restricted to keyframes `rows`."""
    o = prob.obs
    obs = replace(o, px=o.px[rows], seen=o.seen[rows], twist=o.twist[rows],
                  frozen=o.frozen[rows], conf=None if o.conf is None else o.conf[rows])
    return type(prob)(prob.model, prob.views, obs, prob.params, prob.scale, scale[rows])


def stacked(prob: Problem) -> Problem:
    """The problem twice over: its keyframes, then the same again (two starts each)."""
    o = prob.obs
    two = (lambda a: None if a is None else np.concatenate([a, a]))  # noqa: E731
    obs = replace(o, px=two(o.px), seen=two(o.seen), twist=two(o.twist), frozen=two(o.frozen),
                  conf=two(o.conf))
    loss = prob.loss_px if np.ndim(prob.loss_px) == 0 else two(prob.loss_px)
    return type(prob)(prob.model, prob.views, obs, prob.params, prob.scale, loss)


def with_observations(prob: Problem, obs) -> Problem:
    return type(prob)(prob.model, prob.views, obs, prob.params, prob.scale, prob.loss_px)


def slice_state(st: FitState, rows: np.ndarray) -> FitState:
    return type(st)(st.Q[rows].copy(), st.root[rows].copy())
