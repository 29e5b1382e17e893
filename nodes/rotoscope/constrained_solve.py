"""Node `rotoscope.constrained_solve`, the one door to the constrained solver: the trace,
the rig, the skeleton and initial poses (the analytic solve) in, refined poses and a
report out (the fit itself: constrained_fit.py)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from nodegraph import (
    GLOBAL,
    LOCAL,
    Input,
    Keyed,
    Keying,
    KeyParts,
    NodeError,
    NodeType,
    Output,
    Param,
    window,
)
from nodes.anim.motion import Pose
from nodes.anim.skeleton import Skeleton
from nodes.anim.trace import TraceKey

from .constrained_fit import LOSSES, ConstrainedParams, constrained_solve, params_from
from .temporal import movement

TEMPORAL_WINDOW = 2  # keyframes each side the temporal pull sees with scope=window
SCOPES = ("clip", "window")


def _keying(params: Mapping[str, Any]) -> Keying:
    """Temporal off: each key alone (LOCAL). On: the whole clip in one solve (GLOBAL:
    what the library's whole-clip path and its clip prior need), or each key in its own
    window, so an edit re-fits only that window."""
    if float(params.get("temporal") or 0) <= 0:
        return LOCAL
    return window(TEMPORAL_WINDOW) if params.get("scope") == "window" else GLOBAL


def _key_inputs(inputs: dict) -> tuple[list[TraceKey], list[Pose]]:
    trace, poses = inputs["trace"], inputs["poses"]
    frames = sorted(f for f in trace if trace[f] is not None and poses.get(f) is not None)
    if not frames:
        raise NodeError("no keyframe has both a trace and an initial pose")
    return [trace[f] for f in frames], [poses[f] for f in frames]


def _solve_key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    from .triangulate import fitted_rig

    p = params_from(params)
    rig, _ = fitted_rig(ctx, inputs)  # checked against the trace's views, fitted to sizes
    if p.temporal <= 0:  # no neighbour matters: solve this keyframe alone (the node is
        # then LOCAL: the engine hands the key's own values, not a window of them)
        def own(v: Any) -> Any:
            return v.get(key) if isinstance(v, Mapping) else v

        inputs = dict(inputs, trace={key: own(inputs["trace"])},
                      poses={key: own(inputs["poses"])})
    keys, init = _key_inputs(inputs)
    if key not in {k.frame for k in keys}:
        raise NodeError(f"keyframe {key} needs both a trace and an initial pose")
    try:
        res = constrained_solve(inputs["skeleton"], rig, keys, init, p)
    except ValueError as exc:
        raise NodeError(str(exc)) from exc
    i = next(i for i, q in enumerate(res.poses) if q.frame == key)
    # the report's per-key flags, as the batched path keeps them (`_fit_flags`)
    ctx.memo.setdefault("fit_flags", {})[key] = _fit_flags(res)[key]
    return {"poses": res.poses[i]}


def _solve_keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: with the temporal pull on and scope=clip, the whole clip in one solve;
    with it off, and a scale that does not come from the keys solved together (given,
    or a metric rig), no keyframe's fit reads another's, so every dirty key is one row of
    one batch; otherwise each key is fitted in its window."""

    from .triangulate import fitted_rig

    p = params_from(params)
    rig, _ = fitted_rig(ctx, inputs)
    if p.temporal > 0 and params.get("scope") != "window":
        return _solve_clip(ctx, keys, inputs, params, rig)
    if p.temporal > 0 or (rig.method == "orthogonal" and p.scale <= 0):
        return {k: _solve_key(ctx, k, dict(inputs, trace={w: inputs["trace"][w] for w in
                                                          ctx.window(k) if w in inputs["trace"]},
                                           poses={w: inputs["poses"][w] for w in ctx.window(k)
                                                  if w in inputs["poses"]}), params)
                for k in keys}
    # each dirty key alone (an edit re-fits only its key): nothing may read a neighbour,
    # so no hypotheses judged by time (limb swaps, turned short links; docs/solve.md)
    return _solve_batch(ctx, keys, inputs, replace(p, neighbours=False), rig)


def _solve_clip(ctx: Any, keys: list[int], inputs: dict, params: dict, rig: Any) -> dict:
    """scope=clip: every key of the clip in one call of the library's whole-clip path
    (the engine asks for all of them: the node is GLOBAL-keyed), so each key is exactly
    what `constrained_solve` gives on the clip."""
    every = ctx.keys if ctx.keys else keys
    res = _solve_batch(ctx, list(every), inputs, params_from(params), rig)
    return {k: res[k] for k in keys}


def _solve_batch(ctx: Any, keys: list[int], inputs: dict, p: ConstrainedParams,
                 rig: Any) -> dict:
    """`keys` solved together in one call; the fit's residuals kept for the report."""
    trace, poses = inputs["trace"], inputs["poses"]
    bad = [k for k in keys if trace.get(k) is None or poses.get(k) is None]
    if bad:
        raise NodeError(f"keyframe {bad[0]} needs both a trace and an initial pose")
    try:
        res = constrained_solve(inputs["skeleton"], rig, [trace[k] for k in keys],
                                [poses[k] for k in keys], p)
    except ValueError as exc:
        raise NodeError(str(exc)) from exc
    # the fit's own residuals before and after are the report's: kept for `finish` (by
    # the pose object, so only this evaluation's poses match) instead of re-evaluated.
    # Not for orthogonal rigs, whose re-evaluation re-places the root first. With them the
    # fit's link joints and tips of the initial and solved poses (None: to be made)
    noise = res.noise_per_key_px if res.noise_per_key_px is not None else \
        np.full(len(res.poses), np.nan)
    ends0, ends = res.link_ends_start, res.link_ends
    ctx.memo["fit_residuals"] = {} if rig.method == "orthogonal" else {
        q.frame: (q, float(res.rms_px_start[i]), float(res.rms_px[i]), float(noise[i]),
                  None if ends0 is None else ends0[i], None if ends is None else ends[i])
        for i, q in enumerate(res.poses)}
    ctx.memo["fit_flags"] = _fit_flags(res)
    return {q.frame: {"poses": q} for q in res.poses}


def _fit_flags(res: Any) -> dict[int, tuple[Pose, int, list[dict[str, str]]]]:
    """What the outlier stage did per key (endpoints dropped, one view's L/R swaps
    undone), by frame, with the pose it made (only this evaluation's poses match)."""
    return {q.frame: (q, int(res.outliers[i]) if res.outliers is not None else 0,
                      [{"view": v, "limb": limb} for f, v, limb in res.swaps if f == q.frame])
            for i, q in enumerate(res.poses)}


def _finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    """Residuals before and after, movement and link uncertainty per key, from parts kept
    between evaluations (`KeyParts`): an edit re-fits only its keys' residuals."""
    from .triangulate import fitted_rig

    sk, (rig, _) = inputs["skeleton"], fitted_rig(ctx, inputs)
    solved, trace = keyed["poses"], inputs["trace"]
    p = params_from(params)
    changed = getattr(ctx, "changed", None)
    if rig.method == "orthogonal" and p.scale <= 0:
        changed = None  # the figure scale is estimated from every key: one edit moves all
    frames = solved.keys_sorted if isinstance(solved, Keyed) else sorted(solved)
    fitted = ctx.memo.pop("fit_residuals", {})
    flags = ctx.memo.pop("fit_flags", {})
    parts = KeyParts.kept(ctx, "report", 7).update(
        frames, changed,
        lambda fs: _report_parts(sk, rig, p, fs, trace, inputs["poses"], solved, fitted,
                                 flags))
    report: dict[str, Any] = {"method": "constrained", "loss": p.loss, "temporal": p.temporal,
                              "keyframes": len(parts)}
    if not len(parts):
        return {"report": report}
    n = len(parts)
    noise = parts.column(3)
    noise = noise[np.isfinite(noise)]
    entries = parts.entries()
    report.update(rms_px_start_mean=parts.total(0) / n, rms_px_mean=parts.total(1) / n,
                  noise_px=float(np.median(noise)) if len(noise) else 0.0,
                  moved_mm_max=parts.top(2))
    report["per_key"] = {f: e[0] for f, e in entries.items()}
    report["swaps_fixed"] = sum(len(e[0].get("swaps_fixed", ())) for e in entries.values())
    if rig.metric:
        n_deg = parts.total(5)
        report["uncertainty"] = {
            "uncertainty_deg_mean": parts.total(4) / n_deg if n_deg else None,
            "worst": _worst(parts, tuple(sk.links)),
            "per_key": {f: e[1] for f, e in entries.items()}}
    return {"report": report}


def _report_parts(sk: Skeleton, rig: Any, p: Any, frames: list[int], trace: Any, init: Any,
                  solved: Any, fitted: dict[int, Any], flags: dict[int, Any]) -> list[Any]:
    """Each keyframe's report part: (per_key entries, (rms start, rms, moved max, noise,
    uncertainty sum, count, max), no tally, the key's uncertainty row). Residuals come
    from this evaluation's fit (`fitted`) where it made the pose, else from evaluating
    the initial and solved poses in one batch (no iterations)."""
    from .uncertainty import link_uncertainty

    have = [f for f in frames if trace.get(f) is not None]
    out: dict[int, Any] = dict.fromkeys(frames)
    if not have:
        return [None] * len(frames)
    keys = [trace[f] for f in have]
    poses = [solved[f] for f in have]
    start_poses = [init[f] for f in have]
    res = {f: fitted[f][1:4] for f in have if f in fitted and fitted[f][0] is solved[f]}
    redo = [i for i, f in enumerate(have) if f not in res]
    if redo:
        ks, zero = [keys[i] for i in redo], ConstrainedParams(iterations=0, scale=p.scale)
        r0 = constrained_solve(sk, rig, ks, [start_poses[i] for i in redo], zero).rms_px
        fit = constrained_solve(sk, rig, ks, [poses[i] for i in redo], zero)
        nz = fit.noise_per_key_px if fit.noise_per_key_px is not None else \
            np.full(len(redo), np.nan)
        for j, i in enumerate(redo):
            res[have[i]] = (float(r0[j]), float(fit.rms_px[j]), float(nz[j]))
    start = np.array([res[f][0] for f in have])
    end = np.array([res[f][1] for f in have])
    noise = np.array([res[f][2] for f in have])
    # how far each keyframe's joints moved from the initial (analytic) pose, mm: the
    # fit's own link ends where it made every pose, else both pose sets through one
    # forward kinematics; the uncertainty reuses the solved half
    kept = [fitted[f][4:6] if f in res and f in fitted else (None, None) for f in have]
    if all(a is not None and b is not None for a, b in kept):
        ends = np.concatenate([np.stack([a for a, _ in kept]), np.stack([b for _, b in kept])])
    else:
        ends = _link_ends(sk, [*start_poses, *poses])
    moved = movement(ends[:len(have)].reshape(len(have), -1, 3),
                     ends[len(have):].reshape(len(have), -1, 3)) * 1000.0
    unc = link_uncertainty(rig, sk, keys, poses, ends=ends[len(have):]) if rig.metric else None
    unc_keys = unc.per_key() if unc is not None else {}
    # each key's uncertainty sum, count and max over its finite links, for every key at
    # once (a row's sum with zeros in the untraced links' places: the same to rounding)
    if unc is not None:
        deg = unc.deg
        finite = np.isfinite(deg)
        sums = np.where(finite, deg, 0.0).sum(axis=1).tolist()
        counts = finite.sum(axis=1).tolist()
        tops = np.where(finite, deg, -np.inf).max(axis=1, initial=-np.inf).tolist()
    else:
        sums, counts, tops = [0.0] * len(have), [0] * len(have), [-np.inf] * len(have)
    nums = np.column_stack([start, end, moved[:, 1], noise]).tolist()
    per = [(m[0], m[1]) for m in moved.tolist()]
    for i, f in enumerate(have):
        entry = {"rms_px_start": nums[i][0], "rms_px": nums[i][1],
                 "moved_mm_mean": per[i][0], "moved_mm_max": per[i][1]}
        if f in flags and flags[f][0] is solved[f]:  # this evaluation's fit made the pose
            entry.update(outliers=flags[f][1], swaps_fixed=flags[f][2])
        n = counts[i]
        out[f] = ((entry, unc_keys.get(f)),
                  (*nums[i], float(sums[i]), float(n), float(tops[i]) if n else np.nan),
                  None, unc.deg[i] if n else None)  # type: ignore[union-attr]
    return [out[f] for f in frames]


def _worst(parts: KeyParts, links: tuple[str, ...], n: int = 5) -> list[tuple[int, str, float]]:
    """The n (frame, link, degrees) most worth re-tracing: from the n keys with the worst
    link (the only ones the n worst can be in), not a pass over every key's links."""
    top = np.where(np.isfinite(col := parts.column(6)), col, -1.0)
    keys = parts.keys
    cand = sorted(keys[i] for i in np.argsort(top)[::-1][:n] if top[i] >= 0)
    if not cand:
        return []
    flat = np.concatenate([parts.part(f)[3] for f in cand])  # type: ignore[index]
    flat = np.where(np.isfinite(flat), flat, -1.0)
    L = len(links)
    return [(int(cand[i // L]), links[i % L], float(flat[i]))
            for i in np.argsort(flat)[::-1][:n] if flat[i] >= 0]


def _link_ends(sk: Skeleton, poses: Sequence[Pose]) -> np.ndarray:
    """(K, L, 2, 3) each traced link's joint and tip."""
    from nodes.anim.motion import forward_kinematics

    j, t = forward_kinematics(sk, np.array([p.root for p in poses]),
                              np.array([p.quats for p in poses]), with_tips=True)
    return np.stack([j[:, sk.link_indices], t[:, sk.link_indices]], axis=2)


CONSTRAINED_SOLVE = NodeType(
    name="rotoscope.constrained_solve", category="rotoscope",
    doc="Skeleton-aware solve: per keyframe, fit the root and every joint rotation to "
        "the traced endpoints in all views (robust reprojection error in pixels, bone "
        "lengths fixed, hand-entered twists and hand-set joints held), starting from the "
        "analytic solve; optional light temporal pull on joint acceleration. Reports "
        "residuals, how far each keyframe moved, each link's direction uncertainty, and "
        "per key the endpoints dropped as outliers and one view's left/right limb swaps "
        "undone (told apart by bone lengths and neighbouring keyframes).",
    inputs=(Input("trace", "trace", keyed=True, doc="stick trace keyframes (pixels)"),
            Input("rig", "camera_rig", doc="the cameras the trace was drawn in"),
            Input("skeleton", "skeleton"),
            Input("poses", "poseset", keyed=True,
                  doc="initial poses: the analytic solve (after bounding-volume scale "
                      "for orthogonal rigs)")),
    outputs=(Output("poses", "poseset"), Output("report", "report", keyed=False)),
    params=(
        Param("loss", "choice", "huber", choices=LOSSES,
              doc="robust loss on each endpoint's pixel error"),
        Param("loss_px", "float", 5.0, min=0.1, max=100.0,
              doc="robust scale: endpoints further off count less, px"),
        Param("iterations", "int", 2, min=0, max=50),
        Param("scale", "float", 0.0, min=0.0, max=10000.0,
              doc="figure scale. Metric rigs: actor size / skeleton size (0 = 1). "
                  "Orthogonal rigs: px per metre (0 = estimated from the traced link "
                  "lengths of the keyframes solved together)"),
        Param("temporal", "float", 0.0, min=0.0, max=10.0, widget="slider",
              doc="weight of the joint-acceleration pull (0 = off; 1 is light); how far "
                  "it sees: `scope`"),
        Param("scope", "choice", "clip", choices=SCOPES,
              doc=f"with the temporal pull: `clip` solves the whole clip as one problem "
                  f"(acceleration term over the clip, the joint prior on; the library's "
                  f"accuracy and speed), but an edit of one keyframe re-fits every key; "
                  f"`window` fits each keyframe in its own {2 * TEMPORAL_WINDOW + 1}-key "
                  f"window (an edit re-fits only that window; no joint prior, less "
                  f"accurate, one solve per key)"),
        Param("temporal_px", "float", 2.0, min=0.1, max=100.0,
              doc="robust scale of the pull: bigger accelerations count linearly, px"),
        Param("outlier_sigmas", "float", 6.0, min=0.0, max=100.0,
              doc="after the robust fit, refit with a redescending loss at this many times "
                  "the residuals' noise: outlying endpoints (a detector's misses and "
                  "left/right swaps) stop pulling the figure; where they leave a doubt, "
                  "hypotheses (this view missed, this view swapped the limb) are refitted "
                  "and judged with the neighbouring keyframes (0 = off)"),
        Param("joint_prior", "float", 1.0, min=0.0, max=10.0,
              doc="with the temporal pull: weight of the prior on each joint's rotation "
                  "relative to its parent, learned from the keyframes solved together "
                  "(short links follow their parent where their traces are weak; 0 = off). "
                  "Needs 8 keyframes solved together: acts with scope=clip, not in a "
                  "5-key window"),
    ),
    # with the temporal pull off each keyframe is fitted alone: an edit re-fits only it;
    # on, the whole clip (scope=clip) or the declared window (scope=window)
    keying=window(TEMPORAL_WINDOW),
    keying_for=_keying,
    compute_key=_solve_key, compute_keys=_solve_keys,
    finish=_finish,
    meta=lambda ctx, inputs, params: {"poses": inputs["skeleton"]},
)


NODE_TYPES = [CONSTRAINED_SOLVE]
