"""Interpolate's B-spline windows, many keys at once, bit for bit the per-key numbers.

The node samples keyframe k's interval from the cubic B-spline of its own window, keys
k-3..k+3, its Euler channels unwrapped from the window's first key. When all six keys
around k exist, that interval's segment reads only real knots (keys k-2..k+3) and control
points (keys k-1..k+2), never the window's mirrored phantoms. So one B-spline basis over a
run of such keys gives each sample the same four basis values the window's own spline
would, and the sum is formed in scipy's order (0 + c0 b0 + c1 b1 + c2 b2 + c3 b3): the
same bits, without a spline object, an unwrap and a search per key (476 of each at 476
keys were the node's whole cost)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

from nodes.anim import unwrap_degrees

RADIUS = 3  # keys each side of a window: a cubic segment's reach
_EPS = 1e-9  # interpolate.grid's


def window_values(roots: np.ndarray, euler: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(n, 7, 3 + 3J): each window's root then Euler channels, unwrapped from its own
    first key as the per-key path does (np.unwrap along the window axis: same bits)."""
    win = rows[:, None] + np.arange(-RADIUS, RADIUS + 1)
    n, w = win.shape
    eul = unwrap_degrees(euler[win], axis=1).reshape(n, w, -1)
    return np.concatenate([roots[win], eul], axis=2)


def interval_instants(t_lo: np.ndarray, t_hi: np.ndarray, fps: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """interpolate.grid(t_lo, t_hi, fps, closed=False) of many intervals at once: the
    instants concatenated, and how many fall in each interval."""
    i0 = np.ceil(t_lo * fps - _EPS).astype(np.int64)
    i1 = np.ceil(t_hi * fps - _EPS).astype(np.int64) - 1
    counts = np.maximum(i1 - i0 + 1, 0)
    starts = np.cumsum(counts) - counts
    step = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(starts, counts)
    return (np.repeat(i0, counts) + step) / fps, counts


def _runs(rows: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of `rows` where each row is the one before plus one."""
    cut = np.flatnonzero(np.diff(rows) != 1) + 1
    edges = [0, *cut.tolist(), len(rows)]
    return list(zip(edges[:-1], edges[1:], strict=True))


def run_samples(times: np.ndarray, values: np.ndarray, rows: np.ndarray, fps: float
                ) -> list[np.ndarray]:
    """Interval samples of consecutive interior keys `rows` (into `times`), their windows'
    values (n, 7, C) from `window_values`."""
    first, last = int(rows[0]), int(rows[-1])
    span = times[first - RADIUS:last + RADIUS + 1]
    at, counts = interval_instants(times[rows], times[rows + 1], fps)
    # Mirrored end knots only widen the basis's domain: no sample's segment reaches them.
    knots = np.pad(span, RADIUS, mode="reflect", reflect_type="odd")
    basis = BSpline.design_matrix(at, knots, 3)
    b = basis.data.reshape(-1, 4)
    offset = basis.indices.reshape(-1, 4)[:, 0].astype(np.int64)
    key = np.repeat(np.arange(len(rows)), counts)
    # Basis column i (knots padded by three) is control point i: key first - RADIUS + i - 1,
    # as in a window's own spline, where that key is row i - 1 - (k - first) of key k's.
    row = offset - 1 - (rows[key] - first)
    out = np.zeros((len(at), values.shape[2]))
    for a in range(4):
        out = out + values[key, row + a] * b[:, a:a + 1]
    return np.split(out, np.cumsum(counts)[:-1])


def interior_samples(times: np.ndarray, roots: np.ndarray, euler: np.ndarray,
                     rows: np.ndarray, fps: float) -> dict[int, np.ndarray]:
    """{row: its interval's samples} for interior keys `rows` (sorted) whose windows are
    all finite; a window with NaN or inf is left out (the per-key spline spreads it over
    its whole window, which this path would not)."""
    rows = np.asarray(rows, np.int64)
    if len(rows) == 0:
        return {}
    values = window_values(roots, euler, rows)
    finite = np.isfinite(values).all(axis=(1, 2))
    rows, values = rows[finite], values[finite]
    out: dict[int, np.ndarray] = {}
    if len(rows) == 0:  # every window has a NaN (a short clip, or one block): all per key
        return out
    for lo, hi in _runs(rows):
        got = run_samples(times, values[lo:hi], rows[lo:hi], fps)
        out.update(zip(rows[lo:hi].tolist(), got, strict=True))
    return out
