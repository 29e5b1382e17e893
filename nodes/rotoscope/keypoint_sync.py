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

import math
import warnings
from collections.abc import Callable, Mapping

import numpy as np

from .detections import GROUPS, LIMB_INDEX, Detections, ViewDetections, mirror_group
from .epipolar import epipolar_px, fundamental, undistorted
from .lr_swaps import body_size, temporal_flips

SMOOTH = 2.0  # Gaussian sigma of the landmark tracks, frames (measured best of 0, 1, 2)
MIN_PEAK = 0.3  # a pair correlating less than this does not place its views
PEAK_APART = 3  # frames: a second peak this far from the first is another alignment
AMBIGUOUS = 0.8  # a second peak this close to the first (its fraction) is as likely


def motion_signal(v: ViewDetections, turns: int = 0) -> tuple[int, np.ndarray]:
    """(first source frame, (F, C) motion channels) over the view's detected frame range:
    per limb joint (and the nose) its speed and its vertical velocity, in body sizes per
    frame, after smoothing; NaN where a frame or its predecessor has no detection. The
    view's swaps over time are resolved first, so a relabelling is no motion. `turns`:
    the quarter turns its picture is turned from upright (`camera.picture_turns`), undone
    so "vertical" is the world's in every view (a camera hung upside down moves the other
    way in its picture, and correlated against its others' motion as unlike)."""
    first, last = int(v.frames[0]), int(v.frames[-1])
    pts, conf = v.dense(first, last)
    for _ in range(turns % 4):  # a quarter turn back: (x, y) -> (y, -x)
        pts = np.stack([pts[..., 1], -pts[..., 0]], axis=-1)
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


def keypoint_offsets(dets: Detections, reference: str | None = None, max_lag: int = 60,
                     turns: Mapping[str, int] | None = None) -> tuple[dict[str, float], dict]:
    """Sub-frame offsets (view's source frame of the reference's frame 0) of every view,
    and a report with each pair's lag and peak correlation. `turns`: per view, the quarter
    turns its camera's picture is turned (`motion_signal`; none given: upright)."""
    turns = {n: k % 4 for n, k in (turns or {}).items() if k % 4}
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
                             " frames; keypoint sync needs more: sync by hand (sync = manual "
                             "with `offsets` {view: frame}, or none)")
        if len(v.frames) > 1 and np.any(np.diff(v.frames) != 1):
            raise ValueError(f"view {n!r}: keypoint sync needs every frame detected over its "
                             "window (detect with stride 1 there)")
        sigs[n] = motion_signal(v, turns.get(n, 0))
    # lags are searched only while most of the shorter clip still overlaps: at the far
    # ends a few frames correlate by chance
    shortest = min(len(sg[1]) for sg in sigs.values())
    overlap = max(20, int(0.6 * shortest))
    max_lag = max(1, min(max_lag, shortest - overlap))
    pairs, lags, curves = {}, [], {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            lag, peak, curve = correlate(sigs[a][1], sigs[a][0], sigs[b][1], sigs[b][0],
                                         max_lag, overlap)
            curves[(a, b)] = curve
            pairs[f"{a}-{b}"] = {"lag": None if np.isnan(lag) else round(lag, 3),
                                 "peak": None if np.isnan(peak) else round(peak, 3),
                                 **second_peak(curve, max_lag)}
            if np.isfinite(lag) and peak >= MIN_PEAK:
                lags.append((a, b, lag, peak ** 2))
    # a view no pair places keeps offset 0 and is reported (never a silent guess); so do
    # views placed only among themselves, by pairs that never reach the reference (least
    # squares would put such a group anywhere)
    apart = _apart_from(names, ref, lags)
    kept = [t for t in lags if t[0] not in apart and t[1] not in apart]
    offsets, resid, lost = _offsets_from_lags(names, ref, kept, 10.0, lambda n: 0.0)
    resid = {f"{a}-{b}": round(r, 3) for (a, b, _, _), r in zip(kept, resid, strict=True)}
    unsynced = {n: ("placed only against " + ", ".join(
        sorted({x for a, b, _, _ in lags if n in (a, b) for x in (a, b)} - {n}))
        + ", whose motions match no view lined up with the reference")
        if n in apart else
        (f"no clear motion-correlation peak with any view (below {MIN_PEAK}, or at "
         "the search's edge)") for n in lost}
    unsynced = {n: f"{why}; offset left at 0: set it by hand" for n, why in unsynced.items()}
    doubt = placement_doubts(names, offsets, lost, lags, curves, max_lag)
    turned = {"turned": {n: TURN_WORDS[k] for n, k in turns.items()}} if turns else {}
    return offsets, {"reference": ref, "max_lag": max_lag, "pairs": pairs,
                     "pair_residual": resid, "unsynced": unsynced, "doubtful": doubt,
                     **turned}


TURN_WORDS = {1: "a quarter turn clockwise", 2: "upside down", 3: "a quarter turn "
              "counter-clockwise"}  # a camera's picture from upright, as the report says


def second_peak(curve: np.ndarray, max_lag: int) -> dict:
    """The correlation's next-best alignment: the highest local maximum at least
    PEAK_APART frames from the best lag, and the best's margin over it (a periodic motion,
    a walk, correlates again a step or a stride away)."""
    ok = np.isfinite(curve)
    if not ok.any():
        return {"second_lag": None, "second_peak": None, "margin": None}
    c = np.where(ok, curve, -np.inf)
    k = int(np.argmax(c))
    left = np.concatenate([[-np.inf], c[:-1]])
    right = np.concatenate([c[1:], [-np.inf]])
    local = ok & (c >= left) & (c >= right)
    local[max(0, k - PEAK_APART + 1):k + PEAK_APART] = False
    if not local.any():
        return {"second_lag": None, "second_peak": None, "margin": None}
    j = int(np.argmax(np.where(local, c, -np.inf)))
    return {"second_lag": int(j - max_lag), "second_peak": round(float(c[j]), 3),
            "margin": round(float(c[k] - c[j]), 3)}


def _apart_from(names: list[str], reference: str, lags: list[tuple]) -> set[str]:
    """Views that some pair places but no chain of pairs joins to the reference."""
    linked = {n: set() for n in names}
    for a, b, _, _ in lags:
        linked[a].add(b)
        linked[b].add(a)
    seen, todo = {reference}, [reference]
    while todo:
        for m in linked[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    return {n for n in names if linked[n] and n not in seen}


def _curve_at(curve: np.ndarray, max_lag: int, lag: float) -> float:
    """The correlation at a (sub-frame) lag, linearly between its frames; NaN outside."""
    x = lag + max_lag
    if not 0 <= x <= len(curve) - 1:
        return math.nan
    i = min(int(np.floor(x)), len(curve) - 2)
    f = x - i
    return float((1 - f) * curve[i] + f * curve[i + 1])


def placement_doubts(names: list[str], offsets: dict[str, float], lost: list[str],
                     lags: list[tuple], curves: dict, max_lag: int) -> dict[str, dict]:
    """Placed views whose placement the motion does not bear out, per view: `unconfirmed`,
    placed through one pair while its pairs with two or more other placed views do not
    correlate (>= MIN_PEAK) at the offsets placed (a wrong peak of one pair, carried over
    unchecked); `ambiguous`, every pair that places it has a second peak within
    AMBIGUOUS of its best (the best could be either). Both are silent wrong offsets
    where no rig checks them (docs/detection.md)."""
    placed = [n for n in names if n not in lost]
    out: dict[str, dict] = {}
    for n in placed:
        mine = [(a, b) for a, b, _, _ in lags if n in (a, b)]
        if not mine:
            continue  # the reference with no pair: nothing placed it
        confirm, checked = [], 0
        for m in placed:
            if m == n:
                continue
            a, b = (n, m) if (n, m) in curves else (m, n)
            value = _curve_at(curves[(a, b)], max_lag, offsets[b] - offsets[a])
            checked += 1
            if np.isfinite(value) and value >= MIN_PEAK:
                confirm.append(m)
        why = {}
        if checked >= 2 and len(confirm) <= 1:
            why["unconfirmed"] = {"by": [x for p in mine for x in p if x != n],
                                  "confirmed_by": confirm, "views_checked": checked}
        seconds = [second_peak(curves[p], max_lag) for p in mine]
        peaks = [float(np.nanmax(curves[p])) for p in mine]
        if all(s["second_peak"] is not None and s["second_peak"] >= AMBIGUOUS * pk
               for s, pk in zip(seconds, peaks, strict=True)):
            why["ambiguous"] = {f"{a}-{b}": s for (a, b), s in zip(mine, seconds,
                                                                    strict=True)}
        if why:
            out[n] = {"offset": round(offsets[n], 2), **why}
    return out


def _offsets_from_lags(names: list[str], reference: str,
                       lags: list[tuple[str, str, float, float]], reference_weight: float,
                       unplaced: Callable[[str], float]
                       ) -> tuple[dict[str, float], list[float], list[str]]:
    """Per-view offsets (the reference's 0) by weighted least squares over pairwise lags
    (a, b, offset_b - offset_a, weight); a view no pair places is held at `unplaced(view)`.
    Returns the offsets, each lag's residual and the views no pair placed."""
    idx = {n: i for i, n in enumerate(names)}
    rows, rhs, wts = [], [], []
    for a, b, lag, weight in lags:
        r = np.zeros(len(names))
        r[idx[b]], r[idx[a]] = 1.0, -1.0
        rows.append(r)
        rhs.append(lag)
        wts.append(weight)
    r = np.zeros(len(names))
    r[idx[reference]] = 1.0
    rows.append(r)
    rhs.append(0.0)
    wts.append(reference_weight)
    A, y, w = np.array(rows), np.array(rhs), np.sqrt(np.array(wts))
    placed = {int(j) for row in A[:-1] for j in np.flatnonzero(row)}
    lost = [n for n in names if idx[n] not in placed and n != reference]
    for n in lost:
        r = np.zeros(len(names))
        r[idx[n]] = 1.0
        A, y, w = np.vstack([A, r]), np.append(y, unplaced(n)), np.append(w, 1.0)
    off = np.linalg.lstsq(A * w[:, None], y * w, rcond=None)[0]
    resid = [float(A[j] @ off - y[j]) for j in range(len(lags))]
    return {n: float(off[idx[n]] - off[idx[reference]]) for n in names}, resid, lost


# --- refinement with a calibrated rig: epipolar consistency -------------------------

def epipolar_curve(dets: Detections, rig, a: str, b: str, lags: np.ndarray,
                   min_frames: int = 10) -> np.ndarray:
    """Per lag (b's source frame = a's + lag) the median epipolar distance, px, of the two
    views' limb joints (each frame under the better left/right labelling of b); NaN where
    fewer than `min_frames` frames pair up or fewer than 20 joints are seen by both."""
    from .detections import LIMB_INDEX as LIMBS
    from .pose_detector import MIRROR

    ca, cb = rig.camera(a), rig.camera(b)
    F = fundamental(ca, cb)
    va, vb = dets.views[a], dets.views[b]
    ua = undistorted(ca, va.points[:, LIMBS])
    ub = undistorted(cb, vb.points[:, LIMBS])
    ubm = undistorted(cb, vb.points[:, MIRROR[LIMBS]])
    oka, okb = va.conf[:, LIMBS] >= 0.5, vb.conf[:, LIMBS] >= 0.5
    okbm = vb.conf[:, MIRROR[LIMBS]] >= 0.5
    curve = np.full(len(lags), np.nan)
    for k, d in enumerate(lags):
        ib = np.searchsorted(vb.frames, va.frames + d)
        ib = np.minimum(ib, len(vb.frames) - 1)
        hit = vb.frames[ib] == va.frames + d
        if hit.sum() < max(10, min_frames):
            continue
        ia, ib = np.flatnonzero(hit), ib[hit]
        e = epipolar_px(F, ua[ia], ub[ib])
        em = epipolar_px(F, ua[ia], ubm[ib])
        m1 = oka[ia] & okb[ib]
        m2 = oka[ia] & okbm[ib]
        s1 = np.where(m1, e, np.nan)
        s2 = np.where(m2, em, np.nan)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            # a frame where neither labelling has a joint both views see: no vote (numpy
            # warns "mean of empty slice", which would reach the user's console)
            warnings.simplefilter("ignore", RuntimeWarning)
            better = np.where(np.nanmean(s2, axis=1) < np.nanmean(s1, axis=1), 1, 0)
        per = np.where(better[:, None] == 1, s2, s1)
        if np.isfinite(per).sum() >= 20:
            curve[k] = float(np.nanmedian(per))
    return curve


def epipolar_lag(dets: Detections, rig, a: str, b: str, centre: float, search: int
                 ) -> tuple[float, float, np.ndarray]:
    """Lag of view b against a (as `correlate`) minimising the median epipolar distance of
    their limb joints (`epipolar_curve`), searched within `search` frames of `centre`; the
    minimum (px) and the curve."""
    lags = np.arange(int(np.floor(centre)) - search, int(np.ceil(centre)) + search + 1)
    curve = epipolar_curve(dets, rig, a, b, lags)
    if not np.isfinite(curve).any():
        return np.nan, np.nan, curve
    k = int(np.nanargmin(curve))
    frac = 0.0
    if 0 < k < len(lags) - 1 and np.isfinite(curve[k - 1]) and np.isfinite(curve[k + 1]):
        c0, c1, c2 = curve[k - 1], curve[k], curve[k + 1]
        den = c0 - 2 * c1 + c2
        frac = float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5)) if den > 0 else 0.0
    return float(lags[k] + frac), float(curve[k]), curve


def epipolar_offsets(dets: Detections, rig, start: dict[str, float], reference: str,
                     search: int = 6) -> tuple[dict[str, float], dict]:
    """Offsets refined from `start` (the motion sync) by epipolar consistency between
    every pair of views the rig films; least squares over the pairs as in
    `keypoint_offsets` (weighted by 1 / the pair's median epipolar distance)."""
    names = [n for n in dets.names if n in rig.names]
    pairs, lags = {}, []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            lag, cost, _ = epipolar_lag(dets, rig, a, b, start[b] - start[a], search)
            pairs[f"{a}-{b}"] = {"lag": None if np.isnan(lag) else round(lag, 3),
                                 "epipolar_px": None if np.isnan(cost) else round(cost, 2)}
            if np.isfinite(lag):
                lags.append((a, b, lag, 1.0 / max(cost, 0.5)))
    # a view no pair places keeps the motion estimate
    refined, _, _ = _offsets_from_lags(names, reference, lags, 100.0,
                                       lambda n: start[n] - start[reference])
    out = dict(start)
    out.update(refined)
    return out, {"pairs": pairs, "search": search}


WIDE_GAIN = 0.5  # a view moves beyond the refinement's reach only to where its epipolar
# distance to the other views is under half what it is where it stands: a periodic motion's
# second basin or a still actor's flat curve never halves it


def _pair_curves(dets: Detections, rig, names: list[str]) -> dict[tuple[str, str], tuple]:
    """Per pair (a, b) of views, (first lag, `epipolar_curve`) over every lag at which at
    least half the shorter view's frames (and 20) pair up: the whole search a clip allows."""
    curves = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            fa, fb = dets.views[a].frames, dets.views[b].frames
            if not len(fa) or not len(fb):
                continue
            need = max(20, min(len(fa), len(fb)) // 2)
            lo, hi = int(fb[0] - fa[-1]) + need - 1, int(fb[-1] - fa[0]) - need + 1
            if hi >= lo:
                lags = np.arange(lo, hi + 1)
                curves[(a, b)] = (lo, epipolar_curve(dets, rig, a, b, lags, need))
    return curves


def _view_costs(n: str, off: dict[str, float], names: list[str], curves: dict
                ) -> tuple[np.ndarray, np.ndarray]:
    """View n's candidate offsets (whole frames) and, at each, the median over the other
    views (at their offsets `off`) of the pair's epipolar distance; NaN where fewer than
    half of the pairs overlap."""
    parts = []
    for w in names:
        if w == n:
            continue
        if (w, n) in curves:
            lo, c = curves[(w, n)]
            parts.append((off[w] + lo, c))  # lag = off_n - off_w
        elif (n, w) in curves:
            lo, c = curves[(n, w)]
            parts.append((off[w] - lo - len(c) + 1, c[::-1]))  # lag = off_w - off_n
    if not parts:
        return np.zeros(0), np.zeros(0)
    base = [int(round(s)) for s, _ in parts]
    first = min(base)
    grid = np.arange(first, max(b + len(c) for b, (_, c) in zip(base, parts, strict=True)))
    table = np.full((len(parts), len(grid)), np.nan)
    for row, (b, (_, c)) in enumerate(zip(base, parts, strict=True)):
        table[row, b - first:b - first + len(c)] = c
    enough = np.isfinite(table).sum(axis=0) >= (len(parts) + 1) // 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column: no cost
        cost = np.nanmedian(table, axis=0)
    return grid, np.where(enough, cost, np.nan)


def wide_epipolar_offsets(dets: Detections, rig, start: dict[str, float], reference: str,
                          search: int = 6) -> tuple[dict[str, float], dict]:
    """Offsets from `start` with every view checked against every lag the clips allow
    (`_pair_curves`), not only the refinement's ±`search` frames: a view whose epipolar
    distance to the others (the median over its pairs) is under `WIDE_GAIN` of its present
    one at an offset further than `search` away is moved there, the most improved view
    first, each view at most once (the reference too: the others are then shifted so it
    stays 0). The motion sync can place a late view at a wrong peak within its `max_lag`,
    or find none: the geometry of a calibrated rig tells either apart. Returns the offsets
    (whole frames for a moved view: refine them with `epipolar_offsets`) and a report."""
    names = [n for n in dets.names if n in rig.names]
    curves = _pair_curves(dets, rig, names)
    off = {n: float(start[n]) for n in names}
    moved: dict[str, dict] = {}
    for _ in range(len(names)):
        best = None
        for n in names:
            if n in moved:
                continue
            grid, cost = _view_costs(n, off, names, curves)
            if not np.isfinite(cost).any():
                continue
            at = np.flatnonzero(grid == int(round(off[n])))
            here = float(cost[at[0]]) if len(at) and np.isfinite(cost[at[0]]) else np.inf
            far = np.abs(grid - off[n]) > search if np.isfinite(here) else np.ones(len(grid),
                                                                                   bool)
            if not np.isfinite(cost[far]).any():
                continue
            k = int(np.flatnonzero(far)[np.nanargmin(cost[far])])
            gain = cost[k] / here
            if gain < WIDE_GAIN and (best is None or gain < best[0]):
                best = (gain, n, int(grid[k]), here, float(cost[k]))
        if best is None:
            break
        _, n, to, here, px = best
        moved[n] = {"from": round(off[n], 2), "to": to,
                    "epipolar_px_from": None if not np.isfinite(here) else round(here, 2),
                    "epipolar_px_to": round(px, 2)}
        off[n] = float(to)
    shift = off[reference] if reference in off else 0.0
    out = dict(start)
    out.update({n: o - shift for n, o in off.items()})
    return out, {"moved": moved, "lags": {f"{a}-{b}": [lo, lo + len(c) - 1]
                                          for (a, b), (lo, c) in curves.items()}}


def unsynced_notes(motion: dict, epipolar: dict | None, offsets: dict[str, int],
                   asked_lag: int, fps: float, wide: dict | None = None
                   ) -> tuple[list[str], list[str]]:
    """Per view the motion sync could not place (no clear peak within max_lag), or placed
    where the wide epipolar search (`wide_epipolar_offsets`'s report) found it far off, what
    placed it instead: (warnings, notes). Phones started by hand differ by more than a
    short search: such a view is otherwise lined up wrong without a word (a late view
    then looks like another person to the person selection). A view whose every pair the
    epipolar check fits within the distances of the pairs the motion synced is placed as
    well as they are: a note for the report, not a warning on every run of the demo."""
    unsynced = motion.get("unsynced") or {}
    moved = (wide or {}).get("moved") or {}
    lag = int(motion.get("max_lag", asked_lag))
    pairs = (epipolar or {}).get("pairs", {})
    odd = set(unsynced) | set(moved)
    warnings, notes = [], []
    for n in [*unsynced, *(m for m in moved if m not in unsynced)]:
        mine = [v["epipolar_px"] for k, v in pairs.items()
                if n in k.split("-") and v.get("epipolar_px") is not None]
        others = [v["epipolar_px"] for k, v in pairs.items() if not odd &
                  set(k.split("-")) and v.get("epipolar_px") is not None]
        if n in unsynced:
            search = f"matches no other view's motion within ±{lag} frames"
        else:
            search = (f"was placed at offset {round(moved[n]['from'])} by its motion, where "
                      f"its median epipolar distance to the other views is "
                      f"{moved[n]['epipolar_px_from']} px")
        where = f"at offset {offsets.get(n, 0)}"
        if n in moved and n == motion.get("reference"):  # the others shifted to it
            where = (f"{moved[n]['to'] - round(moved[n]['from']):+d} frames from there (the "
                     "reference: the other views' offsets shifted to match)")
        who = ("the epipolar search over every lag the clips allow" if n in moved
               else "the epipolar check")
        if mine and others and max(mine) <= max(others):
            notes.append(f"keypoint sync: view {n!r} {search}; {who} placed it {where} "
                         f"(median {min(mine):.1f}–{max(mine):.1f} px against the other "
                         f"views, within the {min(others):.1f}–{max(others):.1f} px of the "
                         "views the motion synced)")
            continue
        if mine:
            span = (f"{min(others):.1f}–{max(others):.1f} px between the views the motion "
                    "synced" if others else "no synced pair to compare")
            alone = "the wide epipolar search" if n in moved else "the epipolar check"
            how = (f"its offset {offsets.get(n, 0)} is {alone}'s alone (median "
                   f"{min(mine):.1f}–{max(mine):.1f} px against the other views; {span})")
        else:
            how = f"its offset is left at {offsets.get(n, 0)}"
        limit = (" (all a clip this short allows: most of it must overlap)"
                 if lag < asked_lag else "")
        manual = f"give the offsets by hand (sync manual, offsets {{\"{n}\": frames}})"
        reach = [abs(e) for k, span_ in (wide or {}).get("lags", {}).items()
                 if n in k.split("-") for e in span_]
        if wide is None or not reach:
            tail = f"if the cameras started further apart than that, raise max_lag or {manual}"
        else:
            tail = (f"the epipolar search reached ±{max(reach)} frames (what the sync window "
                    "allows); if the cameras started further apart, detect a longer window "
                    f"(sync_frames) or {manual}")
        if n not in unsynced:
            warnings.append(f"keypoint sync: view {n!r} {search}: {how}; {tail}")
            continue
        warnings.append(f"keypoint sync: view {n!r} {search}{limit} ({lag / fps:.2f} s at "
                        f"{fps:g} fps): {how}; {tail}")
    for n, d in (motion.get("doubtful") or {}).items():
        what = doubt_text(n, d, motion.get("pairs", {}))
        if epipolar is None:  # nothing else checks it: a wrong peak would pass in silence
            warnings.append(f"keypoint sync: {what}; link the calibrated rig (its epipolar "
                            "check settles the offsets) or give the offsets by hand (sync "
                            f"manual, offsets {{\"{n}\": frames}})")
        else:
            notes.append(f"keypoint sync: {what}; the epipolar check placed it at offset "
                         f"{offsets.get(n, 0)}")
    return warnings, notes


def doubt_text(n: str, d: dict, pairs: dict) -> str:
    """What `placement_doubts` found for view n, in words."""
    parts = []
    if "unconfirmed" in d:
        u = d["unconfirmed"]
        by = ", ".join(sorted(set(u["by"])))
        ok = (f"only {', '.join(u['confirmed_by'])}" if u["confirmed_by"] else "none")
        parts.append(f"its motion matches {by} there, but of the {u['views_checked']} other "
                     f"placed views {ok} correlates at that offset")
    if "ambiguous" in d:
        said = "; ".join(f"{k} peaks {pairs.get(k, {}).get('peak')} at lag "
                         f"{pairs.get(k, {}).get('lag')} and {s['second_peak']} at lag "
                         f"{s['second_lag']}" for k, s in d["ambiguous"].items())
        parts.append(f"its correlation peaks are ambiguous ({said})")
    return (f"view {n!r} was placed at offset {d['offset']:g} by the motion alone, which is "
            "doubtful: " + "; ".join(parts) + " (report.sync.motion.doubtful)")


# --- applying a sub-frame offset ------------------------------------------------------

def subframe_views(dets: Detections, offsets: dict[str, float]) -> tuple[Detections, dict]:
    """Detections whose points at each sync frame s are the view's landmarks at the
    fractional source time s + offsets[v], linearly interpolated between the two detected
    source frames around it (a view lagging 0.4 frames is sampled 0.4 of the way to its
    next frame), so the views agree in time to the sub-frame estimate rather than to the
    nearest frame. The result keeps whole-frame offsets (round(offset)) and stores each
    sample under that source frame. Where the neighbour needed is not detected (or shows no
    person) the nearest frame is kept as it was; the report counts both. Run it after the
    left/right swaps are resolved: interpolating across a relabelling would mix sides."""
    views, report = {}, {}
    whole = {n: int(round(offsets.get(n, 0.0))) for n in dets.names}
    for name, v in dets.views.items():
        frac = float(offsets.get(name, 0.0)) - whole[name]
        if abs(frac) < 1e-3:
            views[name] = v
            report[name] = {"fraction": 0.0, "interpolated": 0, "kept": len(v.frames)}
            continue
        step = 1 if frac > 0 else -1
        a = abs(frac)
        pts, conf = v.points.copy(), v.conf.copy()
        nb = np.searchsorted(v.frames, v.frames + step)
        nb = np.clip(nb, 0, len(v.frames) - 1)
        ok = (v.frames[nb] == v.frames + step) & v.found & v.found[nb]
        pts[ok] = (1 - a) * v.points[ok] + a * v.points[nb[ok]]
        conf[ok] = np.minimum(v.conf[ok], v.conf[nb[ok]])
        views[name] = ViewDetections(v.name, v.source, v.size, v.fps, v.frames, pts, conf,
                                     v.swapped)
        report[name] = {"fraction": round(frac, 3), "interpolated": int(ok.sum()),
                        "kept": int((~ok).sum())}
    return Detections(views, whole), report
