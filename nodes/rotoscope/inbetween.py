"""Tracing aids the thesis's conclusion asks for: in-betweens, point tracking, provenance.

Any number of views: the footage comes from the front/side inputs, a sync node's named
`views`, or the `videos` param (file stems = view names) lined up by a linked sync.
In-betweens interpolate each segment endpoint over the traced keyframes (linear, or a cubic
spline through them); they use the keys alone, so nothing checks them. Tracking follows each
endpoint with pyramidal Lucas-Kanade (cv2.calcOpticalFlowPyrLK) from the traced keys on both
sides of a gap and offers a segment only when the two tracks, the forward-backward test and
the spline agree (`track_between`); the rest are flagged in the report with their guess.
"refine" puts the checked tracks in place of the in-betweens they confirm. Suggestions carry
provenance "interpolated" / "tracked" and never replace a traced key."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from nodegraph import Input, Keyed, NodeError, NodeType, Output, Param
from nodes.anim.trace import INTERPOLATED, TRACED, TRACKED, Trace, TraceKey

from .sync import open_views, videos_fingerprint, views_in_sync


def _traced_keys(trace: Trace) -> dict[int, TraceKey]:
    """Keyframes that have at least one hand-traced segment (the control points)."""
    return {f: k for f, k in trace.keyframes.items()
            if any(k.provenance_of(v, ln) == TRACED for v, ls in k.segments.items() for ln in ls)}


def _interp(xs: np.ndarray, ys: np.ndarray, at: np.ndarray, method: str) -> np.ndarray:
    if method not in ("linear", "spline"):
        raise ValueError(f"in-between method must be linear or spline, got {method!r}")
    if method == "linear" or len(xs) < 3:
        return make_interp_spline(xs, ys, k=1, axis=0)(at)
    # Natural end conditions: on the sample (keys 5 frames apart) they beat not-a-knot in the
    # end intervals (walk front: 11 % of in-between endpoints over 2 px off, against 16 %).
    return make_interp_spline(xs, ys, k=3, axis=0, bc_type="natural")(at)


def inbetween_keys(trace: Trace, frames: list[int], method: str = "linear") -> dict[int, TraceKey]:
    """Suggested keys at `frames` (inside the traced range, not already keyframes)."""
    ctrl = _traced_keys(trace)
    if len(ctrl) < 2:
        return {}
    lo, hi = min(ctrl), max(ctrl)
    want = np.array(sorted({int(f) for f in frames if lo < f < hi and f not in trace.keyframes}))
    if want.size == 0:
        return {}
    # per view: every wanted frame's segment of each of its links, NaN outside the link's
    # traced span, and which are inside (one array per view; a key's segments are rows of it)
    views: dict[str, tuple[list[str], np.ndarray, np.ndarray]] = {}
    traced = _traced_segments(ctrl)
    for view, link in sorted(traced):
        have = traced[(view, link)]
        if len(have) < 2:
            continue
        xs = np.array([f for f, _ in have], float)
        ys = np.array([s for _, s in have]).reshape(len(have), 4)
        inside = (want > xs[0]) & (want < xs[-1])
        if not inside.any():
            continue
        vals = _interp(xs, ys, want[inside].astype(float), method).reshape(-1, 2, 2)
        names, cols, there = views.setdefault(view, ([], [], []))
        col = np.full((want.size, 2, 2), np.nan)
        col[inside] = vals
        names.append(link)
        cols.append(col)
        there.append(inside)
    stacked = {}
    for v, (names, cols, there) in views.items():
        a, inside = np.stack(cols, axis=1), np.stack(there, axis=1)
        a.setflags(write=False)
        stacked[v] = (tuple(names), a, inside, inside.all(axis=1).tolist(),
                      inside.any(axis=1).tolist())
    # twists and root marks: one spline each over the control keys, evaluated at every
    # wanted frame at once (was one spline fit per in-between frame: quadratic in the clip)
    twists = _interp_at({g: k.twist for g, k in ctrl.items()}, want, method)
    roots = _interp_at({g: k.root for g, k in ctrl.items()}, want, method)
    connected = all(k.connected for k in ctrl.values())
    out = {}
    for i, f in enumerate(want.tolist()):
        stacks = {}
        for v, (names, a, there, full, some) in stacked.items():
            if full[i]:
                stacks[v] = (names, a[i])  # a read-only view: its rows are the segments
            elif some[i]:
                row = there[i]
                part = a[i][row]
                part.setflags(write=False)
                stacks[v] = (tuple(n for n, t in zip(names, row, strict=True) if t), part)
        if not stacks:
            continue
        prov = {v: dict.fromkeys(names, INTERPOLATED) for v, (names, _) in stacks.items()}
        out[f] = TraceKey.computed(f, stacks, twists[f], roots[f], prov, connected)
    return out


def _traced_segments(ctrl: Mapping[int, TraceKey]
                     ) -> dict[tuple[str, str], list[tuple[int, np.ndarray]]]:
    """(view, link) -> [(frame, segment)] of the keys where it is hand-traced, in the keys'
    order; a pair some key has only as a computed segment maps to []. One pass over the
    keys (a pass per link was a fifth of a long clip's in-betweening)."""
    out: dict[tuple[str, str], list[tuple[int, np.ndarray]]] = {}
    for f, k in ctrl.items():
        for v, ls in k.segments.items():
            prov = k.provenance.get(v, {})
            for ln, seg in ls.items():
                have = out.setdefault((v, ln), [])
                if prov.get(ln, TRACED) == TRACED:  # TraceKey.provenance_of
                    have.append((f, seg))
    return out


def _interp_at(per_key: dict[int, Mapping[str, Any]], want: np.ndarray, method: str
               ) -> dict[int, dict[str, Any]]:
    """{frame: {name: value}} for every wanted frame strictly inside the keys that have
    that name (twist degrees as floats, root marks as (2,) arrays)."""
    out: dict[int, dict[str, Any]] = {int(f): {} for f in want}
    for name in sorted({n for d in per_key.values() for n in d}):
        have = sorted(((g, d[name]) for g, d in per_key.items() if name in d),
                      key=lambda gv: gv[0])
        if len(have) < 2:
            continue
        xs = np.array([g for g, _ in have], float)
        inside = want[(want > xs[0]) & (want < xs[-1])]
        if inside.size == 0:
            continue
        ys = np.array([v for _, v in have], float)
        vals = _interp(xs, ys, inside.astype(float), method)
        for f, v in zip(inside.tolist(), vals, strict=True):
            out[int(f)][name] = float(v) if ys.ndim == 1 else v
    return out


def add_suggestions(trace: Trace, keys: Mapping[int, TraceKey]) -> Trace:
    """Add suggested keys; existing keyframes (traced or not) are never replaced."""
    new = {f: k for f, k in keys.items() if f not in trace.keyframes}
    return Trace(trace.skeleton, trace.views, {**trace.keyframes, **new})


# --- Lucas-Kanade tracking ------------------------------------------------------

LK_WINDOW, LK_LEVELS = 21, 3
LK_CRITERIA = (50, 0.001)  # iterations, epsilon (px): converge well below the 2 px target
FB_MAX_PX = 1.0  # forward-backward disagreement of one step beyond which a track is dropped
# Checks a bridged endpoint (tracked between two traced keys) must pass to be offered. The
# forward-backward test alone cannot see a track sliding along a smooth limb or onto the
# static background (it slides the same way both ways), so independent estimates must agree.
# Hand-traced keys are off by a pixel or two, so the two chains differ by the keys' offset
# o = (error of key a) - (error of key b); it is measured where each chain reaches the other
# key, and the checks look at what is left once it is taken out (the tracks' own drift).
# Limits set on the sample (tests/test_footage_aids.py): every offered endpoint < 2 px.
AGREE_PX = 1.0  # the chain from the key before vs the chain from the key after, less o
CLOSE_PX = 1.5  # drift there and back: the two chains' misses at the opposite keys, summed
KEY_OFFSET_PX = 3.0  # |o| beyond hand jitter means a chain stuck or slid (e.g. on background)
SPLINE_PX = 1.5  # the fused track and the spline in-between through the keys
UNVERIFIED_SCALE = 0.5  # confidence cap of a track with no key after it to check against


def _grey(img: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img


def track_points(prev_img: np.ndarray, next_img: np.ndarray, points: np.ndarray,
                 window: int = LK_WINDOW, levels: int = LK_LEVELS, fb_max: float = FB_MAX_PX
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) points in prev -> (N, 2) in next, confidence (N,) in [0, 1], ok (N,) bool.

    Confidence falls off with the forward-backward error: exp(-(fb / fb_max)^2)."""
    p1, fb, ok = _lk_step(prev_img, next_img, points, window, levels)
    ok &= fb <= fb_max
    conf = np.where(ok, np.exp(-(fb / fb_max) ** 2), 0.0)
    return p1, conf, ok


def _lk_step(prev_img: np.ndarray, next_img: np.ndarray, points: np.ndarray, window: int,
             levels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One LK step there and back: new points, forward-backward error (px), LK status."""
    import cv2

    a, b = _grey(prev_img), _grey(next_img)
    p0 = np.asarray(points, np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, *LK_CRITERIA)
    kw = dict(winSize=(window, window), maxLevel=levels, criteria=crit)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, **kw)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **kw)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & np.all(np.isfinite(p1.reshape(-1, 2)), axis=1)
    return p1.reshape(-1, 2).astype(np.float64), fb, ok


def _chain(frame: Callable[[int], np.ndarray], start: int, points: np.ndarray,
           frames: list[int], window: int, levels: int) -> dict[int, tuple[np.ndarray, ...]]:
    """Follow points from frame `start` through `frames` in order: per frame the points,
    the worst one-step forward-backward error so far and whether LK kept them all along."""
    out = {}
    p, worst, ok, prev = np.asarray(points, float), np.zeros(len(points)), \
        np.ones(len(points), bool), start
    for f in frames:
        p, fb, st = _lk_step(frame(prev), frame(f), p, window, levels)
        worst, ok = np.maximum(worst, fb), ok & st
        out[f] = (p, worst.copy(), ok.copy())
        prev = f
    return out


@dataclass(frozen=True)
class TrackResult:
    keys: dict[int, TraceKey]  # suggested keys, provenance "tracked" (confident segments only)
    confidence: dict[int, dict[str, dict[str, tuple[float, float]]]]  # per offered endpoint
    lost: dict[int, list[str]]  # "view/link" dropped by the forward-backward check
    # Low-confidence suggestions, not put in the trace: frame -> "view/link" ->
    # {"segment": [[u, v], [u, v]], "confidence": [c0, c1], "why": "..."}
    flagged: dict[int, dict[str, dict]] = field(default_factory=dict)


def _segment_points(key: TraceKey, views: set[str]) -> dict[str, tuple[list[str], np.ndarray]]:
    return {v: (list(ls), np.array([ls[n] for n in ls]).reshape(-1, 2))
            for v, ls in key.segments.items() if v in views and ls}


def track_key(key: TraceKey, frames: Mapping[str, Callable[[int], np.ndarray]], n_frames: int,
              step: int = 1, window: int = LK_WINDOW, levels: int = LK_LEVELS,
              fb_max: float = FB_MAX_PX) -> TrackResult:
    """Follow every segment endpoint of `key` into the next `n_frames` frames (x step).

    `frames[view](f)` returns that view's image at (synchronised) frame f. A segment whose
    either endpoint fails the forward-backward check is dropped from that frame on, never
    guessed. Nothing checks these tracks against a later key, so their confidence is capped
    at UNVERIFIED_SCALE; `track_between` gives checked suggestions between two keys."""
    keys: dict[int, TraceKey] = {}
    conf_out: dict[int, dict] = {}
    lost: dict[int, list[str]] = {}
    todo = [key.frame + i * step for i in range(1, n_frames + 1)]
    alive: dict[str, set[str]] = {}
    chains = {}
    for view, (names, pts) in _segment_points(key, set(frames)).items():
        chains[view] = (names, _chain(frames[view], key.frame, pts, todo, window, levels))
        alive[view] = set(names)
    for f in todo:
        segs, confs, prov = {}, {}, {}
        for view, (names, ch) in chains.items():
            p, worst, ok = ch[f]
            p, worst = p.reshape(-1, 2, 2), worst.reshape(-1, 2)
            good = ok.reshape(-1, 2).all(axis=1) & (worst <= fb_max).all(axis=1)
            segs[view], confs[view] = {}, {}
            for j, n in enumerate(names):
                if n not in alive[view]:
                    continue
                if not good[j]:
                    alive[view].discard(n)
                    lost.setdefault(f, []).append(f"{view}/{n}")
                    continue
                c = UNVERIFIED_SCALE * np.exp(-(worst[j] / fb_max) ** 2)
                segs[view][n] = p[j]
                confs[view][n] = (float(c[0]), float(c[1]))
            prov[view] = {n: TRACKED for n in segs[view]}
        keys[f] = TraceKey(f, segs, dict(key.twist), {}, prov, key.connected)
        conf_out[f] = confs
    return TrackResult(keys, conf_out, lost)


def _check_confidence(*ratios: np.ndarray) -> np.ndarray:
    """1 when every measured disagreement is zero, 0 once any reaches its limit."""
    return np.clip(1.0 - np.max(np.stack(ratios), axis=0), 0.0, 1.0)


def track_between(a: TraceKey, b: TraceKey, frames: Mapping[str, Callable[[int], np.ndarray]],
                  spline: Mapping[int, TraceKey] | None = None, step: int = 1,
                  window: int = LK_WINDOW, levels: int = LK_LEVELS) -> TrackResult:
    """Suggest the frames between traced keys `a` and `b` from the footage, checked.

    Each endpoint is tracked forward from `a` and backward from `b` and the two are blended
    by time (each is trusted most near its own key). It is offered only when the two agree
    once the keys' own offset is taken out (AGREE_PX), the chains run on to the opposite keys
    miss them consistently (CLOSE_PX, KEY_OFFSET_PX), every LK step passes its forward-
    backward check (FB_MAX_PX) and, where `spline`
    in-betweens are given, the blend agrees with them (SPLINE_PX). A segment with an
    endpoint failing any check is flagged with its guess instead of entering the trace."""
    inner = list(range(a.frame + step, b.frame, step))
    keys: dict[int, TraceKey] = {}
    conf_out: dict[int, dict] = {}
    flagged: dict[int, dict[str, dict]] = {}
    if not inner:
        return TrackResult(keys, conf_out, {}, flagged)
    pa, pb = _segment_points(a, set(frames)), _segment_points(b, set(frames))
    segs: dict[int, dict] = {f: {} for f in inner}
    confs: dict[int, dict] = {f: {} for f in inner}
    for view in sorted(set(pa) & set(pb)):
        names = [n for n in pa[view][0] if n in b.segments[view]]
        if not names:
            continue
        A = np.array([a.segments[view][n] for n in names]).reshape(-1, 2)
        B = np.array([b.segments[view][n] for n in names]).reshape(-1, 2)
        fw = _chain(frames[view], a.frame, A, inner + [b.frame], window, levels)
        bw = _chain(frames[view], b.frame, B, inner[::-1] + [a.frame], window, levels)
        miss_f, miss_b = fw[b.frame][0] - B, bw[a.frame][0] - A
        offset = (miss_f - miss_b) / 2  # key a's error less key b's, as the tracks see it
        drift = np.linalg.norm(miss_f + miss_b, axis=1)  # zero for perfect tracks
        ok_end = fw[b.frame][2] & bw[a.frame][2]
        for f in inner:
            (pf, wf, okf), (pbk, wb, okb) = fw[f], bw[f]
            t = (f - a.frame) / (b.frame - a.frame)
            fused = (1 - t) * pf + t * pbk
            ratios = [np.linalg.norm(pf - pbk - offset, axis=1) / AGREE_PX, drift / CLOSE_PX,
                      np.maximum(wf, wb) / FB_MAX_PX,
                      np.linalg.norm(offset, axis=1) / KEY_OFFSET_PX]
            sk = (spline or {}).get(f)
            if sk is not None and all(n in sk.segments.get(view, {}) for n in names):
                S = np.array([sk.segments[view][n] for n in names]).reshape(-1, 2)
                ratios.append(np.linalg.norm(fused - S, axis=1) / SPLINE_PX)
            conf = np.where(okf & okb & ok_end, _check_confidence(*ratios), 0.0).reshape(-1, 2)
            fused = fused.reshape(-1, 2, 2)
            for j, n in enumerate(names):
                c = (float(conf[j, 0]), float(conf[j, 1]))
                if min(c) > 0.0:
                    segs[f].setdefault(view, {})[n] = fused[j]
                    confs[f].setdefault(view, {})[n] = c
                else:
                    flagged.setdefault(f, {})[f"{view}/{n}"] = {
                        "segment": np.round(fused[j], 3).tolist(), "confidence": list(c),
                        "why": _why(ratios, 2 * j)}
    for f in inner:
        prov = {v: {n: TRACKED for n in ls} for v, ls in segs[f].items()}
        keys[f] = TraceKey(f, segs[f], dict(a.twist), {}, prov, a.connected and b.connected)
        conf_out[f] = confs[f]
    return TrackResult(keys, conf_out, {}, flagged)


_CHECK_NAMES = ("the tracks from the two keys disagree", "the tracks drift (they miss the keys)",
                "the forward-backward check failed", "a track stuck or slid (keys' offset too big)",
                "the track leaves the spline in-between")


def _why(ratios: list[np.ndarray], i: int) -> str:
    bad = [name for name, r in zip(_CHECK_NAMES, ratios, strict=False)
           if max(r[i], r[i + 1]) >= 1.0]
    return "; ".join(bad) or "optical flow lost the point"


# --- node ---------------------------------------------------------------------

def _compute(ctx, inputs: dict, params: dict) -> dict:
    keyed = inputs["trace"]
    meta = keyed.meta or {}
    trace = Trace(meta.get("skeleton", ""), meta.get("views", {}), dict(keyed))
    step = int(params["step"])
    report: dict = {}
    if params["mode"] == "interpolate":
        if not trace.frames:
            raise NodeError("the trace has no keyframes to in-between")
        frames = list(range(trace.frames[0], trace.frames[-1] + 1, step))
        sugg = inbetween_keys(trace, frames, params["method"])
        report["checked"] = False  # interpolation alone is not compared with the footage
    else:
        videos = footage(inputs, params)
        if not videos:
            raise NodeError(f"{params['mode']} needs the footage: link the front and/or side "
                            "video, a sync node's views, or name the videos (with the sync "
                            "that lines them up)")
        unseen = sorted(set(trace.views) - set(videos))
        if unseen:  # reported, not an error: those views keep their in-betweens / gaps
            report["views_without_footage"] = unseen
        sugg, lost, flagged, conf = _track_all(ctx, trace, videos, step,
                                               int(params["track_frames"]),
                                               bool(params["unchecked"]))
        report.update({"lost": lost, "flagged": flagged, "confidence": conf, "checked": True})
        if params["mode"] == "refine" and trace.frames:
            frames = list(range(trace.frames[0], trace.frames[-1] + 1, step))
            sugg, report["unchecked"] = refine_inbetweens(
                inbetween_keys(trace, frames, params["method"]), sugg)
    out = add_suggestions(trace, sugg)
    added = sorted(set(out.frames) - set(trace.frames))
    report = {"added": added, **report}
    report.setdefault("lost", {})
    return {"trace": Keyed(dict(out.keyframes), meta=meta), "report": report}


def _reads(params: Mapping[str, Any]) -> tuple[str, ...]:
    """Interpolating reads the trace alone: the footage inputs (and the sync a template
    links to them for tracking) are not evaluated for it, so a batch can run that sync
    beside the shot's chunks (docs/farm.md)."""
    if params.get("mode", "interpolate") == "interpolate":
        return ("trace",)
    return ("trace", "front", "side", "views", "sync")


def footage(inputs: dict, params: dict) -> dict[str, Any]:
    """View name -> footage in the trace's (synchronised) clock: the front/side inputs,
    a sync node's `views`, and the `videos` param's files addressed by the linked sync."""
    out = {v: inputs[v] for v in ("front", "side") if inputs.get(v) is not None}
    for name, vid in (inputs.get("views") or {}).items():
        out.setdefault(name, vid)
    if params.get("videos"):
        for name, vid in views_in_sync(open_views(params["videos"]), inputs.get("sync")).items():
            out.setdefault(name, vid)
    return out


def refine_inbetweens(inbetweens: Mapping[int, TraceKey], tracked: Mapping[int, TraceKey]
                      ) -> tuple[dict[int, TraceKey], dict[str, list[str]]]:
    """In-betweens with every segment a checked track offers put in its place.

    Returns the keys and, per frame, the "view/link" segments left interpolated: those the
    footage did not confirm (they keep provenance "interpolated" and carry no check)."""
    out: dict[int, TraceKey] = {}
    unchecked: dict[str, list[str]] = {}
    for f in sorted(set(inbetweens) | set(tracked)):
        ib, tk = inbetweens.get(f), tracked.get(f)
        segs = {v: dict(ls) for v, ls in (ib.segments.items() if ib else ())}
        prov = {v: {n: INTERPOLATED for n in ls} for v, ls in segs.items()}
        for v, ls in (tk.segments.items() if tk else ()):
            segs.setdefault(v, {}).update(ls)
            prov.setdefault(v, {}).update({n: TRACKED for n in ls})
        left = sorted(f"{v}/{n}" for v, ls in prov.items() for n, p in ls.items()
                      if p == INTERPOLATED)
        if left:
            unchecked[str(f)] = left
        base = ib or tk
        out[f] = TraceKey(f, segs, dict(base.twist), dict(base.root), prov, base.connected)
    return out, unchecked


def _track_all(ctx, trace: Trace, videos: dict, step: int, reach: int, unchecked: bool
               ) -> tuple[dict[int, TraceKey], dict, dict, dict]:
    """Bridge each gap between traced keys of at most `reach` frames with checked tracks;
    follow `reach` frames past the last key (offered only if `unchecked`, else flagged)."""
    getters = {v: vid.frame for v, vid in videos.items()}
    ctrl = dict(sorted(_traced_keys(trace).items()))
    order = list(ctrl)
    span = range(order[0], order[-1] + 1, step) if order else range(0)
    spline = inbetween_keys(trace, list(span), "spline")
    sugg: dict[int, TraceKey] = {}
    lost: dict[str, list[str]] = {}
    flagged: dict[str, dict] = {}
    conf: dict[str, dict] = {}
    for n, f in enumerate(order):
        ctx.report(n, len(order), f"tracking from keyframe {f}")
        nxt = order[n + 1] if n + 1 < len(order) else None
        if nxt is not None and nxt - f - 1 <= reach:
            res = track_between(ctrl[f], ctrl[nxt], getters, spline, step)
        elif nxt is None:
            res = track_key(ctrl[f], getters, reach, step)
            if not unchecked:  # no later key checks these: report them, do not offer them
                res = _flag_all(res, "no later key to check the track against")
        else:
            continue  # a gap too long to follow: in-between it instead
        sugg.update({g: k for g, k in res.keys.items() if g not in sugg and k.segments})
        lost.update({str(g): ls for g, ls in res.lost.items()})
        flagged.update({str(g): d for g, d in res.flagged.items()})
        conf.update({str(g): c for g, c in res.confidence.items() if g in res.keys})
    return sugg, lost, flagged, conf


def _flag_all(res: TrackResult, why: str) -> TrackResult:
    flagged = {f: {f"{v}/{n}": {"segment": np.round(s, 3).tolist(),
                                "confidence": list(res.confidence[f][v][n]), "why": why}
                   for v, ls in k.segments.items() for n, s in ls.items()}
               for f, k in res.keys.items()}
    return TrackResult({}, {}, res.lost, {f: d for f, d in flagged.items() if d})


INBETWEEN = NodeType(
    name="rotoscope.inbetween",
    category="rotoscope",
    doc="Suggest keys between traced keyframes: interpolated (linear/spline) or tracked with "
        "Lucas-Kanade from the keys on both sides and checked against each other and the "
        "spline; suggestions are marked and never replace traced keys, and tracked ones that "
        "fail a check are listed in the report (flagged) instead of entering the trace.",
    inputs=(Input("trace", "trace"), Input("front", "video", optional=True),
            Input("side", "video", optional=True),
            Input("views", "views", optional=True,
                  doc="any number of named views (a sync node's views), named like the "
                      "trace's"),
            Input("sync", "sync", optional=True,
                  doc="the offsets that line `videos` up with the trace (detect_pose's or "
                      "a sync node's)")),
    outputs=(Output("trace", "trace"), Output("report", "report")),
    params=(Param("mode", "choice", "interpolate", choices=("interpolate", "track", "refine"),
                  doc="interpolate: in-betweens from the keys alone (not checked); track: "
                      "checked tracks only; refine: in-betweens, each segment replaced by a "
                      "checked track where the footage confirms one"),
            Param("method", "choice", "spline", choices=("linear", "spline")),
            Param("step", "int", 1, min=1, max=100, doc="suggest every n-th frame"),
            Param("track_frames", "int", 4, min=1, max=100,
                  doc="track: gaps of up to this many frames between traced keys are "
                      "bridged; this many frames are followed past the last key"),
            Param("unchecked", "bool", False,
                  doc="track: also offer tracks past the last key, which no later key "
                      "checks (otherwise they are only listed in the report)"),
            Param("videos", "path", "", widget="file",
                  doc="track/refine: footage of any number of views, a glob (videos/*.mp4) "
                      "or folder; each view named by its file stem, put in the trace's "
                      "clock by the linked sync")),
    compute=_compute, fingerprint=videos_fingerprint, reads=_reads,
)

NODE_TYPES = [INBETWEEN]
