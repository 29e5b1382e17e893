"""A detector's left/right swap of one limb in one view, found and undone in the solve.

A pose detector sometimes labels the actor's left leg (or arm) as the right one in one
view. `lr_swaps` resolves that on detections, before triangulating, by which labelling
of the views triangulates consistently. With the design's front and side cameras that
test is blind: the side camera sits on the figure's left-right axis, so the swapped
front view moves the limb along its epipolar lines and still triangulates. What the
constrained solve has and triangulation has not are the bone lengths and time: the
swapped labelling asks a thigh to reach from the left hip to the right knee, so the fit
bends it into a compromise with residuals along the whole limb, and the limb jumps
against its neighbouring keyframes.

So after the redescending refit (`constrained_fit._reject_outliers`), every keyframe
where a limb carries far-off endpoints is screened per view: at the pose its clean
neighbours predict (outlier_refit.predict), do that view's left/right segments of the
limb, exchanged, fit better than as traced? (An ordinary miss: no.) Where they do, the
exchange is a hypothesis, refitted from three restarts at the prediction (the limb's
links, with the joint its roots hang on, every joint: a turning trunk carries the rest). Scored as
`outlier_refit` scores its hypotheses (every endpoint's Geman-McClure cost plus the
limb's distance from the prediction), a keyframe takes the best hypothesis where it beats
its labels as traced; the exchanged observations then stand for the rest of the solve
and the report lists the swap (key, view, limb).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from nodes.anim.skeleton import Skeleton

from .fit_figure import mirror_name
from .outlier_refit import (
    PREDICTION_SIGMAS,
    gm_cost,
    levers,
    predict,
    prediction_error,
    refit,
    rotation_angles,
    slice_state,
    slot_owner_of,
    subset_problem,
    weak_joints,
    with_observations,
)

if TYPE_CHECKING:
    from .constrained_fit import FitState, Problem


@lru_cache(maxsize=32)
def limbs(skeleton: Skeleton) -> tuple[tuple[str, tuple[tuple[int, int], ...]], ...]:
    """The skeleton's left/right limbs: per limb its name (the left limb root's) and its
    (left, right) pairs of traced links, as indices into `skeleton.links`. A limb starts at
    a traced link whose mirror-named partner is traced and sits on the other side at rest
    and whose parent is not such a link; it holds every paired link below it."""
    links = list(skeleton.links)
    col = {n: i for i, n in enumerate(links)}
    x = (skeleton.rest_positions[:, 0] + skeleton.rest_tips[:, 0]) / 2
    partner: dict[str, str] = {}
    for n in links:
        for m in _partner_names(n):
            if m in col and x[skeleton.index(n)] * x[skeleton.index(m)] < 0:
                partner[n] = m
                break
    out = []
    for n in links:
        i = skeleton.index(n)
        parent = skeleton.names[skeleton.parents[i]] if skeleton.parents[i] >= 0 else None
        if n not in partner or x[i] <= 0 or parent in partner:
            continue  # one entry per pair, from the left side's limb root (+x at rest)
        pairs, stack = [], [i]
        while stack:
            j = stack.pop()
            name = skeleton.names[j]
            if name in partner:
                pairs.append((col[name], col[partner[name]]))
            stack.extend(skeleton.child_lists[j])
        out.append((n, tuple(sorted(pairs))))
    return tuple(out)


def _partner_names(name: str) -> list[str]:
    """Names the other side's link may have: LeftArm / lShldr (fit_figure.mirror_name), and
    a bare leading l / r as ASF names have it (lfemur, rhumerus). Only a name that exists
    and sits on the other side at rest counts, so `lowerback` finds no partner."""
    out = [m for m in (mirror_name(name),) if m is not None and m != name]
    if name[:1] in "lrLR":
        out.append({"l": "r", "r": "l", "L": "R", "R": "L"}[name[0]] + name[1:])
    return out


def swap_permutation(n_slots: int, pairs: tuple[tuple[int, int], ...]) -> np.ndarray:
    """(O,) observation slot order with each pair's links exchanged (start and tip)."""
    perm = np.arange(n_slots)
    for a, b in pairs:
        for e in (0, 1):
            perm[2 * a + e], perm[2 * b + e] = 2 * b + e, 2 * a + e
    return perm


def _limb_joints(prob: Problem, pairs: tuple[tuple[int, int], ...]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(nd,) the dof joints of a limb's links, both sides; and (nd,) those and the joint
    carrying the limb's roots (a chest, a pelvis: a swap twists it towards the other
    side's shoulder or hip). Read only, made once per model and limb."""
    return _limb_joints_of(prob.model, pairs)


@lru_cache(maxsize=64)
def _limb_joints_of(model, pairs: tuple[tuple[int, int], ...]
                    ) -> tuple[np.ndarray, np.ndarray]:
    owner = slot_owner_of(model)
    names = {model.skeleton.links[i] for p in pairs for i in p}
    own = np.array([model.skeleton.names[j] in names for j in model.dof])
    slots = np.array([2 * i + e for p in pairs for i in p for e in (0, 1)])
    carried = own.copy()
    carried[owner[slots][owner[slots] >= 0]] = True
    own.flags.writeable = carried.flags.writeable = False
    return own, carried


def fix_swaps(gm: Problem, st: FitState, scale: np.ndarray, cut: np.ndarray,
              times: np.ndarray, px_per_m: np.ndarray, iterations: int
              ) -> tuple[FitState, np.ndarray, list[tuple[int, int, str]]]:
    """From the redescending fit `st` of problem `gm` (robust scale `scale` (K, 1, 1),
    endpoints beyond `cut` far off): the state, the observations (K, V, O, 2) / seen /
    confidences with the swaps undone (as one (K, V, O) slot permutation array, identity
    where nothing changed) and the swaps as (key, view, limb name)."""
    model = gm.model
    K, V, O = gm.obs.seen.shape
    perm = np.broadcast_to(np.arange(O), (K, V, O)).copy()
    found: list[tuple[int, int, str]] = []
    if K < 3:
        return st, perm, found
    ev = gm.evaluated(st)  # the fit just made it
    weak = weak_joints(gm, ev["seen"] & (ev["e2"] > cut ** 2))
    if not weak.any():
        return st, perm, found
    Qd = st.Q[:, model.dof]
    lever_px = levers(gm)[None] * px_per_m[:, None]
    per_time2 = prediction_error(model, Qd, times, ~weak, lever_px, gm.scratch)
    limb_list = limbs(model.skeleton)
    joints = [_limb_joints(gm, pairs) for _, pairs in limb_list]
    # rows: (key, view, limb, restart) for every limb with far-off endpoints; three
    # restarts at the neighbours' prediction, the best counts: the limb's links alone,
    # with the joint its roots hang on, or every joint (a turning trunk carries the rest)
    cand = [(k, v, li) for li, (_, mask) in enumerate(joints)
            for k in np.flatnonzero((weak & mask[None]).any(axis=1)) for v in range(V)]
    if not cand:
        return st, perm, found
    ck, cv, cl = (np.array(c) for c in zip(*cand, strict=True))
    # every joint of the keyframes in question predicted from its neighbours where its
    # own fit is not in doubt
    which = np.zeros_like(weak)
    which[ck] = True
    pred, spread = predict(Qd, times, ~weak, which)
    ok = np.isfinite(spread)
    s_t = np.maximum(PREDICTION_SIGMAS * per_time2 * np.where(ok, spread, 0.0), scale[:, 0])
    # a cheap screen first: at the neighbours' prediction, do the exchanged labels of
    # that view fit the limb better than the labels as traced? (an ordinary miss: no)
    cand_perm = np.broadcast_to(np.arange(O), (len(ck), V, O)).copy()
    for r in range(len(ck)):
        cand_perm[r, cv[r]] = swap_permutation(O, limb_list[cl[r]][1])
    at_pred = slice_state(st, ck)
    Qs = at_pred.Q[:, model.dof]
    Qs[ok[ck]] = pred[ck][ok[ck]]
    at_pred.Q[:, model.dof] = Qs
    traced = subset_problem(gm, ck, scale)
    limb_slots = np.zeros((len(ck), V, O), bool)
    for r in range(len(ck)):
        pairs = limb_list[cl[r]][1]
        limb_slots[r, cv[r], [2 * i + e for p in pairs for i in p for e in (0, 1)]] = True
    e_traced = traced.evaluate(at_pred)
    e_swapped = with_observations(traced, _permuted(traced.obs, cand_perm)).evaluate(at_pred)
    keep = _slot_cost(e_swapped, scale[ck], limb_slots) < _slot_cost(e_traced, scale[ck],
                                                                      limb_slots)
    if not keep.any():
        return st, perm, found
    # rows: (candidate, restart): three restarts at the neighbours' prediction, the best
    # counts: the limb's links alone, with the joint its roots hang on, or every joint (a
    # turning trunk carries the rest)
    kept = np.flatnonzero(keep)
    rc, rr = np.repeat(kept, 3), np.tile(np.arange(3), len(kept))
    rk, rv, rl = ck[rc], cv[rc], cl[rc]
    limb_joint = np.array([m for _, m in joints])[rl]  # (R, nd)
    restart = np.where(rr[:, None] == 1, limb_joint, np.array([o for o, _ in joints])[rl])
    restart[rr == 2] = True
    sub = subset_problem(gm, rk, scale)
    hyp_perm = cand_perm[rc]
    hyp = with_observations(sub, _permuted(sub.obs, hyp_perm))
    start = slice_state(st, rk)
    Qs = start.Q[:, model.dof]
    use = restart & ok[rk]
    Qs[use] = pred[rk][use]
    start.Q[:, model.dof] = Qs

    def score(p: Problem, s: FitState) -> np.ndarray:
        t = (lever_px[rk] * rotation_angles(model, s.Q[:, model.dof], pred[rk]) / s_t[rk]) ** 2
        return gm_cost(p.evaluate(s), scale[rk]) \
            + np.where(limb_joint & ok[rk], t / (1 + t), 0.0).sum(axis=1)

    got, s_hyp = refit(hyp, start, iterations, lambda s: score(hyp, s))

    s_now = score(sub, slice_state(st, rk))
    gain = s_now - s_hyp
    out = st.copy()
    for k in np.unique(rk):
        i = np.flatnonzero(rk == k)
        best = i[np.argmax(gain[i])]
        if gain[best] <= 0:
            continue
        out.Q[k], out.root[k] = got.Q[best], got.root[best]
        perm[k] = hyp_perm[best]
        found.append((int(k), int(rv[best]), limb_list[rl[best]][0]))
    return out, perm, found


def _slot_cost(ev: dict[str, np.ndarray], scale: np.ndarray, slots: np.ndarray
               ) -> np.ndarray:
    """(R,) Geman-McClure cost of the seen endpoints in `slots` (R, V, O)."""
    q = ev["e2"] / scale ** 2
    return np.where(ev["seen"] & slots, q / (1 + q), 0.0).sum(axis=(1, 2))


def _permuted(obs, perm: np.ndarray):
    """Observations (an `_Obs`) with each key's and view's slots reordered by `perm`."""
    take = np.take_along_axis
    return replace(obs, px=take(obs.px, perm[..., None], axis=2),
                   seen=take(obs.seen, perm, axis=2),
                   conf=None if obs.conf is None else take(obs.conf, perm, axis=2))


def relabel(obs, perm: np.ndarray):
    """`obs` with the swaps `fix_swaps` found undone."""
    return _permuted(obs, perm)
