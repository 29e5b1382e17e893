"""The `timing` port value: the computer's spacing chart (thesis §5.1, Fig. 5.2).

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
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from .motion import Clip

RATE_TOLERANCE = 0.02  # 59.94 and 60 are one rate; 30 and 60 are not


def footage_rate(video: object | None) -> float:
    """Footage's frame rate (its `fps`), 0 when there is none or it does not say."""
    fps = float(getattr(video, "fps", 0.0) or 0.0) if video is not None else 0.0
    return fps if np.isfinite(fps) and fps > 0 else 0.0


def same_rate(a: float, b: float) -> bool:
    """Two positive frame rates one clock: a / b within RATE_TOLERANCE of 1."""
    return abs(a / b - 1.0) <= RATE_TOLERANCE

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


def pad_values(values: Sequence[float], n: int, fill: float) -> np.ndarray:
    """`values` cut or padded with `fill` to length n."""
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

    present = set(merged)

    def snap(x: float) -> float:  # a point kept is its own nearest (and first) one
        return x if x in present else min(merged, key=lambda m: abs(m - x))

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
    # Python floats, not numpy scalars: the same IEEE sums, a tenth of the time per cell
    s, off, ease, holds = ctl.slopes, ctl.offsets, ctl.eases, ctl.holds
    mids = (0.5 * (keys[:-1] + keys[1:])).tolist()
    keys = keys.tolist()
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


def _polylines(cells: Sequence[_Cell], fps: float
               ) -> list[tuple[list[float], list[float], tuple | None]]:
    """`_cell_polyline` of every cell; the cells without a hold in one numpy pass per
    number of pieces (row sums and cumulative sums are each row's own, bit for bit)."""
    out: list = [None] * len(cells)
    groups: dict[int, list[int]] = {}
    for i, c in enumerate(cells):
        if c.hold_frames > 0:
            out[i] = _cell_polyline(c, fps)
        else:
            groups.setdefault(len(c.raw), []).append(i)
    for idx in groups.values():
        raw = np.array([cells[i].raw for i in idx])
        t0 = np.array([cells[i].t0 for i in idx])
        t1 = np.array([cells[i].t1 for i in idx])
        width = np.array([cells[i].t1 - cells[i].t0 for i in idx])
        t = t0[:, None] + np.cumsum(raw * (width / raw.sum(axis=1))[:, None], axis=1)
        t[:, -1] = t1
        for i, row in zip(idx, t.tolist(), strict=True):
            out[i] = (row, list(cells[i].motion[1:]), None)
    return out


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
    keys, lab = keyframe_breakpoints(motion_keys, motion_duration, labels)
    n = len(keys) - 1
    ctl = TimingControls(tuple(np.clip(pad_values(controls.slopes, n, 1.0), *SLOPE_RANGE).tolist()),
                         tuple(pad_values(controls.offsets, n + 1, 0.0).tolist()),
                         tuple(pad_values(controls.eases, n + 1, 0.0).tolist()),
                         tuple(int(h) for h in pad_values(controls.holds, n + 1, 0.0)))
    T = (n_frames - 1) / fps
    scale = T / motion_duration
    cells = _build_cells(keys, scale, ctl, lab)
    tb, ub, holds = [0.0], [float(keys[0])], []
    knot_times, knot_motion = keys * scale, keys.copy()  # end keys stay at their place
    for c, (t, m, hold) in zip(cells, _polylines(cells, fps), strict=True):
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


def keyframe_breakpoints(motion_keys: Sequence[float], duration: float,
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
    keys = np.asarray(keys, float)
    j = np.clip(np.searchsorted(ub, keys, side="left"), 1, len(ub) - 1)
    u0, u1, t0, t1 = ub[j - 1], ub[j], tb[j - 1], tb[j]
    flat = (u0 == keys) | (u1 == u0)  # on a breakpoint, or a hold: its start
    du = np.where(flat, 1.0, u1 - u0)
    return np.where(flat, t0, t0 + (keys - u0) * (t1 - t0) / du)


def identity_timing(motion_keys: Sequence[float], n_frames: int, fps: float,
                    labels: Sequence[int | None] | None = None, source_fps: float = 30.0,
                    source_start: float = 0.0) -> TimingCurve:
    """The identity clock with knots at the keyframes (what interpolate hands on)."""
    return build_timing_curve(motion_keys, (n_frames - 1) / fps, fps, n_frames,
                              TimingControls(()), labels, source_fps, source_start)


def merge_controls(base: TimingControls, slopes: Sequence[float] | None = None,
                   offsets: Sequence[float] | None = None, eases: Sequence[float] | None = None,
                   holds: Sequence[int] | None = None) -> TimingControls:
    """Explicit per-key values override a preset's (non-default entries win)."""
    def over(a: Sequence, b: Sequence | None, neutral: float) -> tuple:
        if not b:
            return tuple(a)
        n = max(len(a), len(b))
        aa, bb = pad_values(a, n, neutral), pad_values(b, n, neutral)
        return tuple(np.where(bb != neutral, bb, aa).tolist())
    return TimingControls(over(base.slopes, slopes, 1.0), over(base.offsets, offsets, 0.0),
                          over(base.eases, eases, 0.0),
                          tuple(int(h) for h in over(base.holds, holds, 0.0)))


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
