"""Synchronise views without a flash: cross-correlate the detected keypoints' speeds.

Each view's motion signal is the summed 2-D speed of its limb landmarks per frame, in body
sizes per frame (so near and far cameras weigh alike) and measured so that a left/right
swap between two frames is no motion (the smaller of the speeds under the two labellings).
Speeds are smoothed a little, each view's signal is cross-correlated with every other's
over a window of lags (normalised, on the overlap only), and the peak is refined to a
fraction of a frame by a parabola through its neighbours. The offsets of all views are then
the least-squares fit of every pair's lag, weighted by its peak correlation, so a view that
correlates poorly with one view is still placed by the others.
"""

from __future__ import annotations

import numpy as np

from .detections import GROUPS, LIMB_INDEX, Detections, ViewDetections, mirror_group
from .lr_swaps import body_size, temporal_flips

SMOOTH = 2.0  # Gaussian sigma of the landmark tracks, frames (measured best of 0, 1, 2)
MIN_PEAK = 0.3  # a pair correlating less than this does not place its views


def motion_signal(v: ViewDetections) -> tuple[int, np.ndarray]:
    """(first source frame, (F, C) motion channels) over the view's detected frame range:
    per limb joint (and the nose) its speed and its vertical velocity, in body sizes per
    frame, after smoothing; NaN where a frame or its predecessor has no detection. The
    view's swaps over time are resolved first, so a relabelling is no motion."""
    first, last = int(v.frames[0]), int(v.frames[-1])
    pts, conf = v.dense(first, last)
    flips = temporal_flips(pts, conf)
    for g, group in enumerate(GROUPS):
        pts[flips[:, g]] = mirror_group(pts[flips[:, g]], group)
    found = np.isfinite(pts[:, 0, 0])
    scale = body_size(pts[found]) if found.any() else 1.0
    p = pts[:, list(LIMB_INDEX) + [0]] / max(scale, 1e-9)  # (F, 13, 2)
    p = _smooth(p.reshape(len(p), -1), SMOOTH).reshape(p.shape)
    vel = np.diff(p, axis=0)
    sig = np.concatenate([np.linalg.norm(vel, axis=-1), vel[..., 1]], axis=1)
    return first, np.concatenate([np.full((1, sig.shape[1]), np.nan), sig])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 of (F, C), NaN rows left out (and kept NaN)."""
    if sigma <= 0:
        return x
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    ok = np.isfinite(x)
    out = np.empty_like(x)
    for c in range(x.shape[1]):
        num = np.convolve(np.where(ok[:, c], x[:, c], 0.0), k, mode="same")
        den = np.convolve(ok[:, c].astype(float), k, mode="same")
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, c] = np.where(ok[:, c], num / den, np.nan)
    return out


def correlate(a: np.ndarray, a0: int, b: np.ndarray, b0: int, max_lag: int,
              min_overlap: int = 20) -> tuple[float, float, np.ndarray]:
    """Lag d (b's source frame = a's + d at the same instant, sub-frame) maximising the
    normalised correlation of (F, C) signals a (starting at frame a0) and b (at b0); its peak
    value and the curve over lags -max_lag..max_lag."""
    lags = np.arange(-max_lag, max_lag + 1)
    curve = np.full(len(lags), np.nan)
    for k, d in enumerate(lags):
        # a at source frame t pairs with b at t + d
        lo = max(a0, b0 - d)
        hi = min(a0 + len(a), b0 + len(b) - d)
        if hi - lo < min_overlap:
            continue
        x, y = a[lo - a0:hi - a0], b[lo + d - b0:hi + d - b0]
        ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        if ok.sum() < min_overlap:
            continue
        x, y = x[ok] - x[ok].mean(axis=0), y[ok] - y[ok].mean(axis=0)
        den = np.sqrt((x * x).sum() * (y * y).sum())
        curve[k] = (x * y).sum() / den if den > 0 else np.nan
    if not np.isfinite(curve).any():
        return np.nan, np.nan, curve
    k = int(np.nanargmax(curve))
    peak = float(curve[k])
    inner = np.isfinite(curve[max(k - 1, 0)]) and np.isfinite(curve[min(k + 1, len(curve) - 1)])
    if k in (0, len(lags) - 1) or not inner:  # a peak at the search's edge is no peak
        return np.nan, peak, curve
    frac = 0.0
    if 0 < k < len(lags) - 1 and np.isfinite(curve[k - 1]) and np.isfinite(curve[k + 1]):
        c0, c1, c2 = curve[k - 1], curve[k], curve[k + 1]
        den = c0 - 2 * c1 + c2
        frac = float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5)) if den < 0 else 0.0
    return float(lags[k] + frac), peak, curve


def keypoint_offsets(dets: Detections, reference: str | None = None, max_lag: int = 60
                     ) -> tuple[dict[str, float], dict]:
    """Sub-frame offsets (view's source frame of the reference's frame 0) of every view,
    and a report with each pair's lag and peak correlation."""
    names = dets.names
    if len(names) < 2:
        raise ValueError("keypoint sync needs at least two views")
    ref = reference or names[0]
    if ref not in names:
        raise ValueError(f"reference view {ref!r} is not one of {names}")
    sigs = {}
    for n in names:
        v = dets.views[n]
        if v.found.sum() < 10:
            raise ValueError(f"view {n!r}: the person is detected in only {int(v.found.sum())}"
                             " frames; keypoint sync needs more (or sync by hand)")
        if len(v.frames) > 1 and np.any(np.diff(v.frames) != 1):
            raise ValueError(f"view {n!r}: keypoint sync needs every frame detected over its "
                             "window (detect with stride 1 there)")
        sigs[n] = motion_signal(v)
    # lags are searched only while most of the shorter clip still overlaps: at the far
    # ends a few frames correlate by chance
    shortest = min(len(sg[1]) for sg in sigs.values())
    overlap = max(20, int(0.6 * shortest))
    max_lag = max(1, min(max_lag, shortest - overlap))
    pairs = {}
    rows, rhs, wts, row_keys = [], [], [], []
    idx = {n: i for i, n in enumerate(names)}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            lag, peak, _ = correlate(sigs[a][1], sigs[a][0], sigs[b][1], sigs[b][0], max_lag,
                                     overlap)
            pairs[f"{a}-{b}"] = {"lag": None if np.isnan(lag) else round(lag, 3),
                                 "peak": None if np.isnan(peak) else round(peak, 3)}
            if np.isfinite(lag) and peak >= MIN_PEAK:
                r = np.zeros(len(names))
                r[idx[b]], r[idx[a]] = 1.0, -1.0
                rows.append(r)
                rhs.append(lag)
                wts.append(peak ** 2)
                row_keys.append(f"{a}-{b}")
    r = np.zeros(len(names))
    r[idx[ref]] = 1.0
    rows.append(r)
    rhs.append(0.0)
    wts.append(10.0)
    A, y, w = np.array(rows), np.array(rhs), np.sqrt(np.array(wts))
    placed = set()
    for row in A[:-1]:
        placed.update(np.flatnonzero(row).tolist())
    # a view no pair places keeps offset 0 and is reported (never a silent guess)
    lost = [n for n in names if idx[n] not in placed and n != ref]
    for n in lost:
        r = np.zeros(len(names))
        r[idx[n]] = 1.0
        A, y, w = np.vstack([A, r]), np.append(y, 0.0), np.append(w, 1.0)
    off = np.linalg.lstsq(A * w[:, None], y * w, rcond=None)[0]
    offsets = {n: float(off[idx[n]] - off[idx[ref]]) for n in names}
    resid = {k: round(float(A[j] @ off - y[j]), 3) for j, k in enumerate(row_keys)}
    return offsets, {"reference": ref, "pairs": pairs, "pair_residual": resid,
                     "unsynced": {n: "no clear motion-correlation peak with any view (below "
                                     f"{MIN_PEAK}, or at the search's edge); offset left "
                                     "at 0: set it by hand"
                                  for n in lost}}
