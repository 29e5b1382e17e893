"""Tracing aids the thesis's conclusion asks for: in-betweens, point tracking, provenance.

In-betweens interpolate each segment endpoint over the traced keyframes (linear, or a cubic
spline through them). Tracking follows each endpoint from a traced frame into the next
frames with pyramidal Lucas-Kanade (cv2.calcOpticalFlowPyrLK), checked forward-backward.
Suggestions carry provenance "interpolated" / "tracked" and never replace a traced key.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline

from nodegraph import Input, Keyed, NodeError, NodeType, Output, Param
from nodes.anim.trace import INTERPOLATED, TRACED, TRACKED, Trace, TraceKey


def _traced_keys(trace: Trace) -> dict[int, TraceKey]:
    """Keyframes that have at least one hand-traced segment (the control points)."""
    return {f: k for f, k in trace.keyframes.items()
            if any(k.provenance_of(v, ln) == TRACED for v, ls in k.segments.items() for ln in ls)}


def _interp(xs: np.ndarray, ys: np.ndarray, at: np.ndarray, method: str) -> np.ndarray:
    if method not in ("linear", "spline"):
        raise ValueError(f"in-between method must be linear or spline, got {method!r}")
    k = 1 if method == "linear" or len(xs) < 3 else 3
    return make_interp_spline(xs, ys, k=k, axis=0)(at)


def inbetween_keys(trace: Trace, frames: list[int], method: str = "linear") -> dict[int, TraceKey]:
    """Suggested keys at `frames` (inside the traced range, not already keyframes)."""
    ctrl = _traced_keys(trace)
    if len(ctrl) < 2:
        return {}
    lo, hi = min(ctrl), max(ctrl)
    want = np.array(sorted({int(f) for f in frames if lo < f < hi and f not in trace.keyframes}))
    if want.size == 0:
        return {}
    segs: dict[int, dict[str, dict[str, np.ndarray]]] = {int(f): {} for f in want}
    pairs = {(v, ln) for k in ctrl.values() for v, ls in k.segments.items() for ln in ls}
    for view, link in sorted(pairs):
        have = [(f, k.segments[view][link]) for f, k in ctrl.items()
                if link in k.segments.get(view, {}) and k.provenance_of(view, link) == TRACED]
        if len(have) < 2:
            continue
        xs = np.array([f for f, _ in have], float)
        ys = np.array([s for _, s in have]).reshape(len(have), 4)
        inside = want[(want > xs[0]) & (want < xs[-1])]
        if inside.size == 0:
            continue
        vals = _interp(xs, ys, inside.astype(float), method).reshape(-1, 2, 2)
        for f, s in zip(inside, vals, strict=True):
            segs[int(f)].setdefault(view, {})[link] = s
    out = {}
    for f in want:
        f = int(f)
        if not segs[f]:
            continue
        twist = _interp_scalars({g: k.twist for g, k in ctrl.items()}, f, method)
        roots = _interp_points({g: k.root for g, k in ctrl.items()}, f, method)
        prov = {v: {ln: INTERPOLATED for ln in ls} for v, ls in segs[f].items()}
        connected = all(k.connected for k in ctrl.values())
        out[f] = TraceKey(f, segs[f], twist, roots, prov, connected)
    return out


def _interp_scalars(per_key: dict[int, Mapping[str, float]], f: int, method: str) -> dict:
    out = {}
    for name in sorted({n for d in per_key.values() for n in d}):
        have = sorted((g, d[name]) for g, d in per_key.items() if name in d)
        if len(have) >= 2 and have[0][0] < f < have[-1][0]:
            xs, ys = np.array(have, float).T
            out[name] = float(_interp(xs, ys, np.array([f], float), method)[0])
    return out


def _interp_points(per_key: dict[int, Mapping[str, np.ndarray]], f: int, method: str) -> dict:
    out = {}
    for view in sorted({v for d in per_key.values() for v in d}):
        have = sorted((g, d[view]) for g, d in per_key.items() if view in d)
        if len(have) >= 2 and have[0][0] < f < have[-1][0]:
            xs = np.array([g for g, _ in have], float)
            out[view] = _interp(xs, np.array([p for _, p in have]), np.array([f], float),
                                method)[0]
    return out


def add_suggestions(trace: Trace, keys: Mapping[int, TraceKey]) -> Trace:
    """Add suggested keys; existing keyframes (traced or not) are never replaced."""
    new = {f: k for f, k in keys.items() if f not in trace.keyframes}
    return Trace(trace.skeleton, trace.views, {**trace.keyframes, **new})


# --- Lucas-Kanade tracking ------------------------------------------------------

LK_WINDOW, LK_LEVELS = 21, 3
FB_MAX_PX = 1.0  # forward-backward disagreement beyond which a track is dropped


def _grey(img: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img


def track_points(prev_img: np.ndarray, next_img: np.ndarray, points: np.ndarray,
                 window: int = LK_WINDOW, levels: int = LK_LEVELS, fb_max: float = FB_MAX_PX
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) points in prev -> (N, 2) in next, confidence (N,) in [0, 1], ok (N,) bool.

    Confidence falls off with the forward-backward error: exp(-(fb / fb_max)^2)."""
    import cv2

    a, b = _grey(prev_img), _grey(next_img)
    p0 = np.asarray(points, np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    kw = dict(winSize=(window, window), maxLevel=levels, criteria=crit)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, **kw)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **kw)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb <= fb_max)
    conf = np.where(ok, np.exp(-(fb / fb_max) ** 2), 0.0)
    return p1.reshape(-1, 2).astype(np.float64), conf, ok


@dataclass(frozen=True)
class TrackResult:
    keys: dict[int, TraceKey]  # suggested keys, provenance "tracked"
    confidence: dict[int, dict[str, dict[str, tuple[float, float]]]]  # per endpoint
    lost: dict[int, list[str]]  # "view/link" dropped by the forward-backward check


def track_key(key: TraceKey, frames: Mapping[str, Callable[[int], np.ndarray]], n_frames: int,
              step: int = 1, **lk) -> TrackResult:
    """Follow every segment endpoint of `key` into the next `n_frames` frames (x step).

    `frames[view](f)` returns that view's image at (synchronised) frame f. A segment whose
    either endpoint fails the check is dropped from that frame on, never guessed."""
    keys: dict[int, TraceKey] = {}
    conf_out: dict[int, dict] = {}
    lost: dict[int, list[str]] = {}
    state = {v: {ln: (s.copy(), (1.0, 1.0)) for ln, s in ls.items()}
             for v, ls in key.segments.items() if v in frames}
    prev = key.frame
    for i in range(1, n_frames + 1):
        f = key.frame + i * step
        segs, confs, prov = {}, {}, {}
        for view, links in state.items():
            names = list(links)
            if not names:
                continue
            pts = np.array([links[n][0] for n in names]).reshape(-1, 2)
            new, c, ok = track_points(frames[view](prev), frames[view](f), pts, **lk)
            new, c, ok = new.reshape(-1, 2, 2), c.reshape(-1, 2), ok.reshape(-1, 2).all(axis=1)
            kept = {}
            for j, n in enumerate(names):
                if ok[j]:
                    conf = (links[n][1][0] * c[j, 0], links[n][1][1] * c[j, 1])
                    kept[n] = (new[j], conf)
                else:
                    lost.setdefault(f, []).append(f"{view}/{n}")
            state[view] = kept
            segs[view] = {n: s for n, (s, _) in kept.items()}
            confs[view] = {n: cf for n, (_, cf) in kept.items()}
            prov[view] = {n: TRACKED for n in kept}
        keys[f] = TraceKey(f, segs, dict(key.twist), {}, prov, key.connected)
        conf_out[f] = confs
        prev = f
    return TrackResult(keys, conf_out, lost)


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
    else:
        videos = {v: inputs.get(v) for v in ("front", "side") if inputs.get(v) is not None}
        if not videos:
            raise NodeError("tracking needs the footage: link the front and/or side video")
        sugg = {}
        ctrl = _traced_keys(trace)
        for n, (f, key) in enumerate(ctrl.items()):
            ctx.report(n, len(ctrl), f"tracking from keyframe {f}")
            nxt = [g for g in ctrl if g > f]
            count = int(params["track_frames"])
            if nxt:
                count = min(count, (nxt[0] - f - 1) // step)
            getters = {v: vid.frame for v, vid in videos.items()}
            res = track_key(key, getters, count, step)
            sugg.update({g: k for g, k in res.keys.items() if g not in sugg})
            report.update({str(g): lst for g, lst in res.lost.items()})
    out = add_suggestions(trace, sugg)
    added = sorted(set(out.frames) - set(trace.frames))
    return {"trace": Keyed(dict(out.keyframes), meta=meta),
            "report": {"added": added, "lost": report}}


INBETWEEN = NodeType(
    name="rotoscope.inbetween",
    category="rotoscope",
    doc="Suggest keys between traced keyframes: interpolated (linear/spline) or tracked with "
        "Lucas-Kanade; suggestions are marked and never replace traced keys.",
    inputs=(Input("trace", "trace"), Input("front", "video", optional=True),
            Input("side", "video", optional=True)),
    outputs=(Output("trace", "trace"), Output("report", "report")),
    params=(Param("mode", "choice", "interpolate", choices=("interpolate", "track")),
            Param("method", "choice", "spline", choices=("linear", "spline")),
            Param("step", "int", 1, min=1, max=100, doc="suggest every n-th frame"),
            Param("track_frames", "int", 4, min=1, max=100,
                  doc="frames to follow from each traced keyframe")),
    compute=_compute,
)

NODE_TYPES = [INBETWEEN]
