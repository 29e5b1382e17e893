"""Node `editing.timing_curve`: a clip re-timed by a timing curve built from the animator's
presets and per-keyframe controls (the curve itself: nodes.anim.timing)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip
from nodes.anim.timing import (
    EASE_LIMIT,
    TimingControls,
    TimingCurve,
    build_timing_curve,
    keyframe_breakpoints,
    merge_controls,
    retime_clip,
)

# --- presets ---------------------------------------------------------------------------------

PRESETS = ("none", "slow_in_out", "heavy", "floating")


def weight_keys(curve_keys: np.ndarray, root_height: np.ndarray, phase: str) -> list[int]:
    """Keyframe indices of the recoil (lowest root: 'heavy') or transfer (highest:
    'floating') phase: interior local extrema of the root height sampled at the keys."""
    z = np.asarray(root_height, float) * (-1.0 if phase == "heavy" else 1.0)
    return [i for i in range(1, len(z) - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1]]


def preset_controls(preset: str, amount: float, n_keys: int,
                    accent: Sequence[int] = ()) -> TimingControls:
    """Controls for the animators' presets; `accent` are the keyframes the weight presets
    linger on (recoil for heavy, transfer for floating)."""
    amount = float(np.clip(amount, 0.0, EASE_LIMIT))
    n = n_keys - 1
    if preset == "none":
        return TimingControls(tuple([1.0] * n))
    if preset == "slow_in_out":
        return TimingControls(tuple([1.0] * n), eases=tuple([amount] * n_keys))
    if preset in ("heavy", "floating"):
        eases = [amount if i in set(accent) else 0.0 for i in range(n_keys)]
        return TimingControls(tuple([1.0] * n), eases=tuple(eases))
    raise ValueError(f"unknown timing preset {preset!r} (one of {', '.join(PRESETS)})")


def _number(v: object, where: str) -> float:
    """One control value; a list or text where a number belongs is named, not a TypeError."""
    try:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ValueError
        x = float(v)  # "1.5" typed as text is a number too
    except ValueError:
        raise ValueError(f"{where}: expected a number, got {v!r:.40}") from None
    if not math.isfinite(x):
        raise ValueError(f"{where}: {v!r:.40} is not a finite number")
    return x


def per_key_values(spec: object, labels: Sequence[int | None], neutral: float,
                   per_interval: bool = False, name: str = "") -> list[float]:
    """A JSON control as a list: a list is taken as is; a dict maps keyframe labels (source
    frames, as strings or ints) to values (for slopes: the interval starting at that key)."""
    n = len(labels) - (1 if per_interval else 0)
    if spec is None or spec == "" or spec == [] or spec == {}:
        return [neutral] * n
    if isinstance(spec, Mapping):
        out = [neutral] * n
        index = {str(lb): i for i, lb in enumerate(labels) if lb is not None}
        for k, v in spec.items():
            if str(k) not in index:
                named = ", ".join(str(lb) for lb in labels if lb is not None)
                raise ValueError(f"{name} names no keyframe {k} (keyframes: {named})" if named
                                 else f"{name} names keyframe {k}, but this clip's keyframes "
                                 "carry no source frames to name them by: give a list")
            i = index[str(k)]
            if i < n:
                out[i] = _number(v, f"{name} keyframe {k}".lstrip())
        return out
    if isinstance(spec, (list, tuple)):
        vals = [_number(v, f"{name} entry {i}".lstrip()) for i, v in enumerate(spec)]
        return vals[:n] + [neutral] * max(0, n - len(spec))
    raise ValueError(f"expected a list or a {{keyframe: value}} object, got {spec!r}")


def clip_keys(clip: Clip, upstream: TimingCurve | None, intervals: int
              ) -> tuple[np.ndarray, list, float, float, TimingCurve | None]:
    """Keyframes on the clip's clock: where the upstream curve put them, or `intervals`
    equal intervals for a clip that came without keyframes. Also the source mapping and
    the upstream curve to compose with (None when it is the identity)."""
    D = clip.duration
    if upstream is None:
        n = max(int(intervals), 1)
        return np.linspace(0.0, D, n + 1), [None] * (n + 1), clip.fps, 0.0, None
    if upstream.n_frames != clip.n_frames or abs(upstream.fps - clip.fps) > 1e-9:
        raise ValueError(f"the timing input ({upstream.n_frames} frames at {upstream.fps:g} "
                         f"fps) does not belong to this clip ({clip.n_frames} at "
                         f"{clip.fps:g})")
    inner = None if upstream.is_identity() else upstream
    return (upstream.key_times.copy(), list(upstream.labels), upstream.source_fps,
            upstream.source_start, inner)


def timing_for_clip(clip: Clip, controls: TimingControls, upstream: TimingCurve | None = None,
                    intervals: int = 4, n_frames: int = 0) -> TimingCurve:
    """The timing curve of a clip (output at the clip's frame rate, `n_frames` long or as
    long as the clip)."""
    keys, labels, src_fps, src_start, inner = clip_keys(clip, upstream, intervals)
    n_out = int(n_frames) if n_frames else clip.n_frames
    return build_timing_curve(keys, clip.duration, clip.fps, n_out, controls, labels,
                              src_fps, src_start, inner)


def _accent(clip: Clip, keys: np.ndarray, labels: list, spec: object, phase: str) -> list[int]:
    """Keyframe indices the weight presets linger on: given by label, or found from the
    root height (recoil = lowest, transfer = highest)."""
    pts, _ = keyframe_breakpoints(keys, clip.duration, labels)
    if spec:
        index = {str(lb): i for i, lb in enumerate(labels) if lb is not None}
        missing = [k for k in spec if str(k) not in index]
        if missing:
            raise ValueError(f"no keyframe {missing} to accent")
        return [index[str(k)] for k in spec]
    y = np.interp(pts * clip.fps, np.arange(clip.n_frames), clip.root[:, 1])
    return weight_keys(pts, y, phase)


def _controls_from_params(clip: Clip, upstream: TimingCurve | None, params: Mapping
                          ) -> TimingControls:
    intervals = max(int(params["intervals"]), len(params["slopes"] or [])
                    if isinstance(params["slopes"], list) else 0)
    keys, labels, *_ = clip_keys(clip, upstream, intervals)
    pts, lab = keyframe_breakpoints(keys, clip.duration, labels)
    accent = _accent(clip, keys, labels, params["accent"], params["preset"]) \
        if params["preset"] in ("heavy", "floating") else []
    base = preset_controls(params["preset"], params["amount"], len(pts), accent)
    return merge_controls(
        base,
        per_key_values(params["slopes"], lab, 1.0, per_interval=True, name="slopes"),
        per_key_values(params["knots"], lab, 0.0, name="knots"),
        per_key_values(params["eases"], lab, 0.0, name="eases"),
        [int(h) for h in per_key_values(params["holds"], lab, 0.0, name="holds")])


def _compute(ctx: Context, inputs: dict, params: dict) -> dict:
    clip, upstream = inputs["clip"], inputs.get("timing")
    try:
        controls = _controls_from_params(clip, upstream, params)
        intervals = max(int(params["intervals"]), len(controls.slopes))
        curve = timing_for_clip(clip, controls, upstream, intervals, params["frames"])
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    out = retime_clip(clip, curve)
    files: list[str] = []
    if params["plot"]:
        from .curve_plots import plot_timing_curve

        with ctx.outputs() as written:
            plot_timing_curve(curve, written.temp(written.path(f"{ctx.node_id}_timing", ".png")))
        files = written.files
    return {"clip": out, "timing": curve, "report": curve.describe(), "files": files}


TIMING_CURVE = NodeType(
    name="editing.timing_curve",
    category="editing",
    doc="Spacing chart: re-time a clip with a monotone cubic B-spline clock, one slope per "
        "keyframe interval (1 = identity), local renormalisation, knot placement, eases, "
        "holds and weight presets (thesis §5.1, Fig. 5.2).",
    inputs=(
        Input("clip", "clip", doc="motion to re-time"),
        Input("timing", "timing", optional=True,
              doc="where the keyframes are (interpolate's timing output); unlinked: "
                  "`intervals` equal intervals"),
    ),
    outputs=(
        Output("clip", "clip", doc="the re-timed clip"),
        Output("timing", "timing", doc="the timing curve (for plots, the editor, fine-tune)"),
        Output("report", "report", doc="key and knot times, controls"),
        Output("files", "files", doc="the PNG picture, when `plot` is on"),
    ),
    params=(
        Param("slopes", "json", [], widget="text",
              doc="per interval speed, 1 = as keyed: a list, or {keyframe: slope}"),
        Param("knots", "json", [], widget="text",
              doc="per keyframe knot offset in -0.95..0.95 of the half-interval: where "
                  "the speed changes (negative = before the key)"),
        Param("eases", "json", [], widget="text",
              doc="per keyframe slow-in/slow-out 0..0.95: a list, or {keyframe: ease}"),
        Param("holds", "json", {}, widget="text",
              doc="{keyframe: N}: show the key pose on N consecutive frames"),
        Param("preset", "choice", "none", choices=PRESETS,
              doc="slow_in_out: cushion every key; heavy: linger on the recoil (lowest root); "
                  "floating: linger on the transfer (highest root)"),
        Param("amount", "float", 0.5, min=0.0, max=0.95, widget="slider",
              doc="strength of the preset"),
        Param("accent", "json", [], widget="text",
              doc="keyframes heavy/floating linger on; empty = found from the root height"),
        Param("frames", "int", 0, min=0, max=100000, doc="output length; 0 = keep the clip's"),
        Param("intervals", "int", 4, min=1, max=1000,
              doc="equal intervals when no timing input gives the keyframes"),
        Param("plot", "bool", False, doc="write the Fig. 5.2-style PNG"),
    ),
    compute=_compute, writes_files=lambda p: p["plot"],
    bypass={"clip": "clip"},
)

NODE_TYPES = [TIMING_CURVE]
