"""Timing curve: the computer's spacing chart (thesis §5.1, Fig. 5.2).

A timing curve maps the *output* clock t (seconds of the re-timed clip) onto the *motion*
clock u (seconds of the clip it reads). It is built from simple, well-behaved controls:

- one slope per keyframe interval, 1 = identity. The slope scales the interval's speed;
  each keyframe's *cell* (from the middle of the interval before it to the middle of the
  interval after it) keeps its output duration, so the speed-up of one interval is paid
  for by its two neighbours only: an edit is local and no interval dominates the clock;
- a knot offset per keyframe (the thesis's boxes moved along the curve): where, around
  the keyframe, the speed changes from the incoming to the outgoing interval's;
- an ease per keyframe (slow-in/slow-out: the motion cushions into and out of the key);
- a hold per keyframe (freeze the key pose for exactly N output frames).

Those give a strictly increasing piecewise-linear clock (flat only inside holds), whose
speed changes at the keyframe knots and, where two neighbouring cells renormalise by
different amounts, at the cell boundaries (the middles of the intervals). It is
turned into a clamped cubic B-spline by Schoenberg's variation-diminishing form: control
points sampled at the Greville abscissae. That form reproduces straight lines exactly
(identity stays identity), keeps a monotone polygon monotone, is local, and lands its
curvature on the knots, so acceleration happens at the knot the animator placed.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip

SLOPE_RANGE = (0.05, 20.0)  # beyond these the clock stalls or skips whole intervals
OFFSET_LIMIT = 0.95  # a knot may move at most this fraction of the half-interval
EASE_LIMIT = 0.95
EASE_REACH = 0.4  # the ease cushion covers this fraction of each half-interval; a key
# keeps at least this fraction of its speed (the cell's time is fixed)
SPANS_PER_PIECE = 8  # B-spline knot spans per linear piece; keeps smoothing < 3/8 piece


@dataclass(frozen=True)
class TimingControls:
    """The animator's controls, one value per interval (slopes) or per keyframe."""

    slopes: tuple[float, ...]  # per interval, len n
    offsets: tuple[float, ...] = ()  # per keyframe, len n + 1, in (-1, 1)
    eases: tuple[float, ...] = ()  # per keyframe, 0 = none
    holds: tuple[int, ...] = ()  # per keyframe, frames to freeze, 0 = none


@dataclass(frozen=True, eq=False)
class TimingCurve:
    """Output clock -> motion clock, a clamped cubic B-spline (the `timing` port's value).

    `motion_keys` are the keyframes on the motion clock (seconds of the input clip) and
    `labels` their source frame numbers; `knot_times` are the output times of the keyframe
    knots (the boxes of Fig. 5.2, where the speed changes), `key_times` the output times at
    which each keyframe's pose is reached. `source_fps`/`source_start` relate the motion
    clock to source frames: frame = source_start + u * source_fps. `inner` is a timing curve
    applied after this one (a clip that was already re-timed)."""

    fps: float  # output frame rate
    n_frames: int  # output frames
    knots: np.ndarray
    coeffs: np.ndarray
    motion_keys: np.ndarray  # (n + 1,)
    labels: tuple[int | None, ...]
    controls: TimingControls
    key_times: np.ndarray  # (n + 1,) output time where u reaches each key
    knot_times: np.ndarray  # (n + 1,) output time of each keyframe knot
    knot_motion: np.ndarray  # (n + 1,) motion time of each keyframe knot
    holds_out: tuple[tuple[float, float], ...] = ()  # output [start, end] of each hold
    source_fps: float = 30.0
    source_start: float = 0.0
    inner: TimingCurve | None = None
    _spline: BSpline = field(default=None, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_spline", BSpline(self.knots, self.coeffs, 3,
                                                    extrapolate=False))

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) / self.fps

    @property
    def motion_duration(self) -> float:
        return float(self.coeffs[-1])

    @property
    def slopes(self) -> tuple[float, ...]:
        return self.controls.slopes

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    def evaluate_own(self, t_out: np.ndarray | float) -> np.ndarray:
        """This curve alone, t clamped to [0, duration]."""
        t = np.clip(np.asarray(t_out, float), self.knots[0], self.knots[-1])
        return self._spline(t)

    def evaluate(self, t_out: np.ndarray | float) -> np.ndarray:
        """Motion clock (seconds of the clip this curve's node read) at output times."""
        u = self.evaluate_own(t_out)
        return self.inner.evaluate(u) if self.inner is not None else u

    def velocity(self, t_out: np.ndarray | float) -> np.ndarray:
        t = np.clip(np.asarray(t_out, float), self.knots[0], self.knots[-1])
        return self._spline.derivative(1)(t)

    def acceleration(self, t_out: np.ndarray | float) -> np.ndarray:
        t = np.clip(np.asarray(t_out, float), self.knots[0], self.knots[-1])
        return self._spline.derivative(2)(t)

    def source_frames(self, t_out: np.ndarray | float) -> np.ndarray:
        """Source frame numbers (fractional) shown at output times, through `inner` too."""
        return self.source_start + self.evaluate(t_out) * self.source_fps

    def frame_positions(self) -> np.ndarray:
        """Motion-clock position of every output frame: the spacing chart's ticks."""
        return self.evaluate_own(self.times)

    def is_identity(self, tol: float = 1e-12) -> bool:
        t = self.times
        return self.inner is None and bool(np.allclose(self.evaluate_own(t), t, atol=tol,
                                                       rtol=0.0))

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        for a in (self.knots, self.coeffs, self.motion_keys, self.knot_times):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr((self.fps, self.n_frames, self.labels, self.controls, self.source_fps,
                       self.source_start)).encode())
        if self.inner is not None:
            h.update(self.inner.content_key())
        return h.digest()

    def describe(self) -> dict:
        """Plain data for reports and the editor."""
        return {"fps": self.fps, "n_frames": self.n_frames, "labels": list(self.labels),
                "slopes": list(self.controls.slopes), "offsets": list(self.controls.offsets),
                "eases": list(self.controls.eases), "holds": list(self.controls.holds),
                "motion_keys": self.motion_keys.tolist(), "key_times": self.key_times.tolist(),
                "knot_times": self.knot_times.tolist(),
                "holds_out": [list(h) for h in self.holds_out]}


# --- building the piecewise-linear clock ---------------------------------------------------

def _pad(values: Sequence[float], n: int, fill: float) -> np.ndarray:
    out = np.full(n, float(fill))
    vals = np.asarray(list(values)[:n], float)
    out[:len(vals)] = vals
    return out


@dataclass
class _Cell:
    """One keyframe's share of the clock: a fixed output span and the pieces inside it."""

    t0: float
    t1: float
    motion: list[float]  # piece boundaries on the motion clock
    raw: list[float]  # raw output duration of each piece (its length / its speed)
    key_index: int  # which keyframe sits in this cell
    knot_piece: int  # boundary index (into motion) of the keyframe knot
    key_piece: int  # boundary index of the keyframe itself
    hold_frames: int = 0  # frames to show the key pose for, 0 = no hold
    label: object = None  # the keyframe's source frame, for messages


def _cell_pieces(lo: float, hi: float, key: float, knot: float, s_in: float, s_out: float,
                 cushions: list[tuple[float, float, float]]
                 ) -> tuple[list[float], list[float], int, int]:
    """Motion boundaries and raw durations inside one cell; `cushions` are (from, to, ease)
    spans where the motion slows into and out of a key."""
    # A knot a rounding error away from its key (or a cushion edge) would make a zero-length
    # piece and repeated B-spline knots: snap points that close onto one another.
    tol = 1e-9 * max(1.0, hi - lo)
    pts = sorted({lo, hi, key, knot} | {p for a, b, _ in cushions for p in (a, b)})
    merged: list[float] = []
    for p in pts:
        if not merged or p - merged[-1] > tol:
            merged.append(p)

    def snap(x: float) -> float:
        return min(merged, key=lambda m: abs(m - x))

    knot, key = snap(knot), snap(key)
    cushions = [(snap(a), snap(b), e) for a, b, e in cushions]
    bounds = [p for p in merged if lo <= p <= hi]
    raw = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        mid = 0.5 * (a + b)
        speed = s_in if mid < knot else s_out
        for c0, c1, ease in cushions:
            if c0 <= mid <= c1:
                speed *= 1.0 - ease
        raw.append((b - a) / speed)
    return bounds, raw, bounds.index(knot), bounds.index(key)


def _build_cells(keys: np.ndarray, scale: float, ctl: TimingControls,
                 labels: Sequence[object]) -> list[_Cell]:
    n = len(keys) - 1
    s, off = np.asarray(ctl.slopes), np.asarray(ctl.offsets)
    ease, holds = np.asarray(ctl.eases), np.asarray(ctl.holds)
    if holds[0] or holds[n]:
        raise ValueError("a hold needs a keyframe with motion on both sides; "
                         "the first and last keyframes cannot be held")
    # The end keys' cushions reach half of their half-interval, like every other key's.
    first = (keys[0], keys[0] + EASE_REACH * 0.5 * (keys[1] - keys[0]), ease[0])
    last = (keys[n] - EASE_REACH * 0.5 * (keys[n] - keys[n - 1]), keys[n], ease[n])
    if n == 1:  # one interval: a single cell, nothing to trade time with
        cush = [c for c in (first, last) if c[2] > 0]
        bounds, raw, _, _ = _cell_pieces(keys[0], keys[1], keys[0], keys[0], s[0], s[0], cush)
        return [_Cell(keys[0] * scale, keys[1] * scale, bounds, raw, 0, 0, 0)]
    mids = 0.5 * (keys[:-1] + keys[1:])
    cells = []
    for j in range(1, n):  # the end half-intervals join their neighbour's cell
        lo = keys[0] if j == 1 else mids[j - 1]
        hi = keys[-1] if j == n - 1 else mids[j]
        key = keys[j]
        half = 0.5 * ((keys[j + 1] - key) if off[j] > 0 else (key - keys[j - 1]))
        knot = min(max(key + off[j] * half, lo), hi)
        cush = [(key - EASE_REACH * (key - mids[j - 1]), key + EASE_REACH * (mids[j] - key),
                 ease[j])] + ([first] if j == 1 else []) + ([last] if j == n - 1 else [])
        bounds, raw, kp, keyp = _cell_pieces(lo, hi, key, knot, s[j - 1], s[j],
                                             [c for c in cush if c[2] > 0])
        cells.append(_Cell(lo * scale, hi * scale, bounds, raw, j, kp, keyp, int(holds[j]),
                           labels[j]))
    return cells


def _cell_polyline(c: _Cell, fps: float) -> tuple[list[float], list[float], tuple | None]:
    """Output/motion breakpoints of a cell (its start excluded), and its hold span."""
    width = c.t1 - c.t0
    raw = np.asarray(c.raw)
    if c.hold_frames <= 0:
        t = c.t0 + np.cumsum(raw * (width / raw.sum()))
        t[-1] = c.t1
        return list(t), list(c.motion[1:]), None
    # The key pose shows on hold_frames consecutive output frames: the flat part of the
    # clock lasts (N - 1) frames and starts on a frame; the rest of the cell shares the rest.
    hold = (c.hold_frames - 1) / fps
    left, right = raw[:c.key_piece], raw[c.key_piece:]
    first = int(np.floor(c.t0 * fps + 1e-9)) + 1
    last = int(np.ceil((c.t1 - hold) * fps - 1e-9)) - 1
    if last < first:
        name = c.label if c.label is not None else f"#{c.key_index}"
        raise ValueError(f"a hold of {c.hold_frames} frames does not fit keyframe "
                         f"{name}'s {width * fps:.1f}-frame share of the clock")
    start = c.t0 + (width - hold) * left.sum() / raw.sum()
    start = int(np.clip(round(start * fps), first, last)) / fps
    end = start + hold
    tl = c.t0 + np.cumsum(left) * ((start - c.t0) / left.sum())
    tr = end + np.cumsum(right) * ((c.t1 - end) / right.sum())
    tl[-1], tr[-1] = start, c.t1
    flat = [end] if hold > 0 else []
    key = c.motion[c.key_piece]
    m = c.motion[1:c.key_piece + 1] + ([key] if hold > 0 else []) + c.motion[c.key_piece + 1:]
    return [*tl.tolist(), *flat, *tr.tolist()], m, (start, end)


def _schoenberg(tb: np.ndarray, ub: np.ndarray, holds: list[tuple[float, float]]
                ) -> tuple[np.ndarray, np.ndarray]:
    """Clamped cubic B-spline whose control points sit on the polyline (tb, ub).

    Why by hand: scipy fits or interpolates splines, but this variation-diminishing form is
    what keeps the clock monotone, local and exactly linear where the polyline is."""
    frac = np.arange(1, SPANS_PER_PIECE + 1) / SPANS_PER_PIECE
    a, b = tb[:-1], tb[1:]
    regular = a[:, None] + (b - a)[:, None] * frac[None, :]
    if not holds:
        inner = regular.ravel()[:-1]  # the last breakpoint is the clamped end
    else:
        starts = np.array([h[0] for h in holds])
        ends = np.array([h[1] for h in holds])
        parts: list[np.ndarray] = []
        for i in range(len(a)):
            is_start = np.isclose(starts, a[i], rtol=0, atol=1e-12)
            if np.any(is_start & np.isclose(ends, b[i], rtol=0, atol=1e-12)):
                parts.append(np.full(3, b[i]))  # a flat hold: one span, triple knots
                continue
            parts.append(regular[i])
            if np.any(np.isclose(starts, b[i], rtol=0, atol=1e-12)):
                parts.append(np.full(2, b[i]))
        inner = np.concatenate(parts)[:-1]
    knots = np.concatenate([[tb[0]] * 4, inner, [tb[-1]] * 4])
    greville = (knots[1:-3] + knots[2:-2] + knots[3:-1]) / 3.0
    coeffs = np.interp(greville, tb, ub)
    return knots, coeffs


def build_timing_curve(motion_keys: Sequence[float], motion_duration: float, fps: float,
                       n_frames: int, controls: TimingControls,
                       labels: Sequence[int | None] | None = None, source_fps: float = 30.0,
                       source_start: float = 0.0, inner: TimingCurve | None = None
                       ) -> TimingCurve:
    """The timing curve for keyframes at `motion_keys` (seconds of the input clip).

    The output clip has `n_frames` at `fps`; the motion clip lasts `motion_duration`."""
    if n_frames < 2 or motion_duration <= 0:
        raise ValueError("a timing curve needs at least two frames of motion")
    keys, lab = _breakpoints(motion_keys, motion_duration, labels)
    n = len(keys) - 1
    ctl = TimingControls(tuple(np.clip(_pad(controls.slopes, n, 1.0), *SLOPE_RANGE).tolist()),
                         tuple(_pad(controls.offsets, n + 1, 0.0).tolist()),
                         tuple(_pad(controls.eases, n + 1, 0.0).tolist()),
                         tuple(int(h) for h in _pad(controls.holds, n + 1, 0.0)))
    T = (n_frames - 1) / fps
    scale = T / motion_duration
    cells = _build_cells(keys, scale, ctl, lab)
    tb, ub, holds = [0.0], [float(keys[0])], []
    knot_times, knot_motion = keys * scale, keys.copy()  # end keys stay at their place
    for c in cells:
        t, m, hold = _cell_polyline(c, fps)
        base = len(tb) - 1  # tb[base] is the cell's start
        tb.extend(t)
        ub.extend(m)
        if hold is not None:
            holds.append(hold)
        shift = 1 if hold is not None and hold[1] > hold[0] and c.knot_piece > c.key_piece else 0
        if 0 < c.key_index < n:
            knot_times[c.key_index] = tb[base + c.knot_piece + shift]
            knot_motion[c.key_index] = ub[base + c.knot_piece + shift]
    tb[-1], ub[-1] = T, float(keys[-1])  # exact ends, whatever the rounding of the cells
    tb_a, ub_a = np.asarray(tb), np.asarray(ub)
    knots, coeffs = _schoenberg(tb_a, ub_a, holds)
    key_times = _key_times(tb_a, ub_a, keys)
    return TimingCurve(fps=float(fps), n_frames=int(n_frames), knots=knots, coeffs=coeffs,
                       motion_keys=keys, labels=tuple(lab), controls=ctl, key_times=key_times,
                       knot_times=knot_times, knot_motion=knot_motion,
                       holds_out=tuple(holds), source_fps=float(source_fps),
                       source_start=float(source_start), inner=inner)


def _breakpoints(motion_keys: Sequence[float], duration: float,
                 labels: Sequence[int | None] | None) -> tuple[np.ndarray, list]:
    """Keyframes inside the clip, plus the clip's ends when no keyframe sits there."""
    keys = np.asarray(list(motion_keys), float)
    lab = list(labels) if labels is not None else [None] * len(keys)
    eps = 1e-9 * max(duration, 1.0)
    pairs = sorted((float(k), lb) for k, lb in zip(keys, lab, strict=True)
                   if -eps <= k <= duration + eps)
    pts: list[float] = []
    out_lab: list = []
    for k, lb in pairs:
        k = min(max(k, 0.0), duration)
        if pts and k - pts[-1] <= eps:
            continue
        pts.append(k)
        out_lab.append(lb)
    if not pts or pts[0] > eps:
        pts.insert(0, 0.0)
        out_lab.insert(0, None)
    else:
        pts[0] = 0.0
    if duration - pts[-1] > eps:
        pts.append(duration)
        out_lab.append(None)
    else:
        pts[-1] = duration
    return np.asarray(pts), out_lab


def _key_times(tb: np.ndarray, ub: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Output time at which the polyline first reaches each keyframe."""
    out = np.empty(len(keys))
    for i, k in enumerate(keys):
        j = int(np.searchsorted(ub, k, side="left"))
        j = min(max(j, 1), len(ub) - 1)
        if ub[j - 1] == k:
            out[i] = tb[j - 1]
        elif ub[j] == ub[j - 1]:
            out[i] = tb[j - 1]
        else:
            out[i] = tb[j - 1] + (k - ub[j - 1]) * (tb[j] - tb[j - 1]) / (ub[j] - ub[j - 1])
    return out


def identity_timing(motion_keys: Sequence[float], n_frames: int, fps: float,
                    labels: Sequence[int | None] | None = None, source_fps: float = 30.0,
                    source_start: float = 0.0) -> TimingCurve:
    """The identity clock with knots at the keyframes (what interpolate hands on)."""
    return build_timing_curve(motion_keys, (n_frames - 1) / fps, fps, n_frames,
                              TimingControls(()), labels, source_fps, source_start)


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


def merge_controls(base: TimingControls, slopes: Sequence[float] | None = None,
                   offsets: Sequence[float] | None = None, eases: Sequence[float] | None = None,
                   holds: Sequence[int] | None = None) -> TimingControls:
    """Explicit per-key values override a preset's (non-default entries win)."""
    def over(a: Sequence, b: Sequence | None, neutral: float) -> tuple:
        if not b:
            return tuple(a)
        n = max(len(a), len(b))
        aa, bb = _pad(a, n, neutral), _pad(b, n, neutral)
        return tuple(np.where(bb != neutral, bb, aa).tolist())
    return TimingControls(over(base.slopes, slopes, 1.0), over(base.offsets, offsets, 0.0),
                          over(base.eases, eases, 0.0),
                          tuple(int(h) for h in over(base.holds, holds, 0.0)))


def per_key_values(spec: object, labels: Sequence[int | None], neutral: float,
                   per_interval: bool = False) -> list[float]:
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
                raise ValueError(f"no keyframe {k} (keyframes: "
                                 f"{', '.join(str(lb) for lb in labels if lb is not None)})")
            i = index[str(k)]
            if i < n:
                out[i] = float(v)
        return out
    if isinstance(spec, (list, tuple)):
        return [float(v) for v in spec][:n] + [neutral] * max(0, n - len(spec))
    raise ValueError(f"expected a list or a {{keyframe: value}} object, got {spec!r}")


# --- re-timing a clip ------------------------------------------------------------------------

def retime_clip(clip: Clip, curve: TimingCurve) -> Clip:
    """Sample `clip` at the motion clock of every output frame (own curve only: the clip is
    the one this curve's motion clock measures)."""
    u = curve.evaluate_own(curve.times)
    return resample_clip(clip, u * clip.fps, curve.fps)


def resample_clip(clip: Clip, frames: np.ndarray, fps: float) -> Clip:
    """Clip values at fractional frame positions (C² cubic through the samples; exact on
    whole frames, so an identity clock returns the clip unchanged)."""
    F = clip.n_frames
    data = np.concatenate([clip.root, clip.channels.reshape(F, -1)], axis=1)
    x = np.clip(np.asarray(frames, float), 0.0, F - 1)
    whole = np.abs(x - np.round(x)) < 1e-9
    out = np.empty((len(x), data.shape[1]))
    out[whole] = data[np.round(x[whole]).astype(int)]
    if (~whole).any():
        k = min(3, F - 1)
        spline = make_interp_spline(np.arange(F, dtype=float), data, k=k)
        out[~whole] = spline(x[~whole])
    J = len(clip.skeleton)
    return Clip(clip.skeleton, float(fps), out[:, :3].copy(), out[:, 3:].reshape(-1, J, 3))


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
    pts, _ = _breakpoints(keys, clip.duration, labels)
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
    pts, lab = _breakpoints(keys, clip.duration, labels)
    accent = _accent(clip, keys, labels, params["accent"], params["preset"]) \
        if params["preset"] in ("heavy", "floating") else []
    base = preset_controls(params["preset"], params["amount"], len(pts), accent)
    return merge_controls(
        base,
        per_key_values(params["slopes"], lab, 1.0, per_interval=True),
        per_key_values(params["knots"], lab, 0.0),
        per_key_values(params["eases"], lab, 0.0),
        [int(h) for h in per_key_values(params["holds"], lab, 0.0)])


def _compute(ctx: Context, inputs: dict, params: dict) -> dict:
    clip, upstream = inputs["clip"], inputs.get("timing")
    try:
        controls = _controls_from_params(clip, upstream, params)
        intervals = max(int(params["intervals"]), len(controls.slopes))
        curve = timing_for_clip(clip, controls, upstream, intervals, params["frames"])
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    out = retime_clip(clip, curve)
    files = []
    if params["plot"]:
        from .curve_plots import plot_timing_curve

        files.append(str(plot_timing_curve(curve, ctx.out_dir / f"{ctx.node_id}_timing.png")))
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
