"""Whether the footage is what the rig says filmed it, checked on the detections before
anything is solved: each video the camera it is named for (`camera_naming`: two files
swapped, a take numbered in another order), and each view of another size than its
calibration fitted as it was made (`image_fit_check`: ffmpeg's crop is centred, the
rig's default fit is a crop at the right/bottom). Either wrong, the person selection
drops the views' every frame as "another person" and the solve is garbage; the checks
compare the views' detected centre points with each other's epipolar lines, at the same
source frames (no sync needed: a few frames' offset moves the actor little against a
camera in the wrong place), and say only what halves that distance."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

import numpy as np

from nodes.anim.camera import fit_camera

from .epipolar import epipolar_px, fundamental, undistorted
from .person_select import centre_points

MATCH_GAIN = 0.5  # another naming must halve the views' epipolar distance to be said
MATCH_MIN_FRAMES = 5  # frames a pair of views must both show the person in


def _centres(v: Any) -> tuple[np.ndarray, np.ndarray]:
    """(F, P, 2) swap-free centre points of a view's detections per detected frame (NaN
    where unsure) and the (F,) source frames."""
    pts = np.full((len(v.frames), 7, 2), np.nan)
    for i in range(len(v.frames)):
        if np.isfinite(v.points[i, 0, 0]):
            pts[i] = centre_points(v.points[i], v.conf[i])[0]
    return pts, np.asarray(v.frames)


def _pair_costs(dets: Any, rig: Any, views: list[str]) -> np.ndarray:
    """(V, V, C, C) median symmetric epipolar distance, px, of views a and b's centre
    points at the same source frames if a were camera ca and b camera cb (NaN on the
    diagonals and where they share too few frames). No sync is needed: a few frames'
    offset moves the actor little against a camera in the wrong place."""
    cams = list(rig.names)
    C, V = len(cams), len(views)
    cen = {n: _centres(dets.views[n]) for n in views}
    und = {(a, c): undistorted(rig.camera(cams[c]), cen[a][0]) for a in views
           for c in range(C)}
    Fs = {(i, j): fundamental(rig.camera(cams[i]), rig.camera(cams[j]))
          for i in range(C) for j in range(C) if i != j}
    out = np.full((V, V, C, C), np.nan)
    for a, b in combinations(range(V), 2):
        fa, fb = cen[views[a]][1], cen[views[b]][1]
        common, ia, ib = np.intersect1d(fa, fb, return_indices=True)
        if len(common) < MATCH_MIN_FRAMES:
            continue
        for (i, j), F in Fs.items():
            e = epipolar_px(F, und[(views[a], i)][ia], und[(views[b], j)][ib])
            if np.isfinite(e).sum() >= MATCH_MIN_FRAMES:
                out[a, b, i, j] = out[b, a, j, i] = float(np.nanmedian(e))
    return out


def _view_px(dets: Any, view: str, cam: Any, others: Mapping[str, Any]) -> float:
    """Median over the other views (name -> their camera) of the median epipolar
    distance, px, of their centre points and `view`'s, `view` filmed by `cam`."""
    pa, fa = _centres(dets.views[view])
    ua = undistorted(cam, pa)
    per = []
    for w, cw in others.items():
        pb, fb = _centres(dets.views[w])
        _, ia, ib = np.intersect1d(fa, fb, return_indices=True)
        e = epipolar_px(fundamental(cam, cw), ua[ia], undistorted(cw, pb[ib]))
        if np.isfinite(e).sum() >= MATCH_MIN_FRAMES:
            per.append(float(np.nanmedian(e)))
    return float(np.median(per)) if per else math.nan


def image_fit_check(dets: Any, calibrated: Any, fitted: Any) -> dict[str, Any] | None:
    """Whether the rig's `image_fit` is how the footage of another size than its
    calibration was made: for each such view, its epipolar distance to the other views
    (`_view_px`) with the camera fitted each way `fit_camera` allows (`calibrated`: the
    rig before `fit_rig`, `fitted` after). None if each view's own fit (`fit_of`) is
    within half of the best everywhere; else per view the distances, its fit and the fit
    that halves them."""
    views = [n for n in dets.names if n in fitted.names]
    out = {}
    ok = {}  # per view of another size: the fits that do (within MATCH_GAIN of its best)
    for v in views:
        how = fitted.fit_of(v)
        cam, size = calibrated.camera(v), tuple(dets.views[v].size)
        if tuple(cam.size) == size:
            continue
        ok[v] = [how]  # not measured: its own fit stands
        if len(views) < 2:
            continue
        others = {w: fitted.camera(w) for w in views if w != v}
        px = {}
        for fit in ("origin", "centre", "scale"):
            try:
                px[fit] = _view_px(dets, v, fit_camera(cam, size, fit)[0], others)
            except ValueError:  # a fit that cannot be (a resampled copy kept as a crop)
                continue
        px = {f: d for f, d in px.items() if np.isfinite(d)}
        if not px:
            continue
        best = min(px, key=px.__getitem__)
        mine = px.get(how, math.inf)
        ok[v] = sorted((f for f in px if not px[best] < MATCH_GAIN * px[f]),
                       key=lambda f: f != how) or [how]  # its own first
        if best != how and px[best] < MATCH_GAIN * mine:
            out[v] = {"best": best, "epipolar_px": {f: round(d, 1) for f, d in px.items()},
                      "size": list(size), "calibrated": list(cam.size), "fit": how}
            ok[v] = [best]  # refused: what is said to set is what halved the distance
    return ({"image_fit": fitted.image_fit, "view_fits": dict(fitted.view_fits),
             "ok": ok, "views": out} if out else None)


FIT_WORDS = {"origin": "cropped at the right/bottom", "centre": "cropped equally each side",
             "scale": "resampled"}


def image_fit_message(found: Mapping[str, Any]) -> str:
    """The error for `image_fit_check`'s finding, with the image_fit (or, where the views
    were made differently, the view_fits) to set."""
    parts = []
    for v, r in found["views"].items():
        how = r["fit"]
        px = r["epipolar_px"]
        mine = f"{px[how]:g} px" if how in px else "impossible"
        w, h = r["size"]
        W, H = r["calibrated"]
        parts.append(f"view {v!r} ({w}x{h} px, calibrated at {W}x{H}): taken as "
                     f"{FIT_WORDS.get(how, how)} (image_fit = {how}) its detected joints lie "
                     f"{mine} from the other views' epipolar lines, {px[r['best']]:g} px "
                     f"{FIT_WORDS[r['best']]} (image_fit = {r['best']})")
    return ("the footage is not the calibrated picture as image_fit takes it: "
            + "; ".join(parts) + f". {fit_fix(found)} (or use a calibration made at the "
            "footage's size)")


def fit_fix(found: Mapping[str, Any]) -> str:
    """The camera_rig params that fit every view of `image_fit_check`'s finding: as
    image_fit the fit that does for the most views (the rig's own on a tie), in view_fits
    each view it does not do for, with its best (a rig of one anamorphic camera, its
    footage resampled, beside cropped ones)."""
    ok = found["ok"]
    fits = [found["image_fit"]] + [f for f in FIT_WORDS if f != found["image_fit"]]
    top = max(fits, key=lambda f: sum(f in o for o in ok.values()))  # first of a tie
    rest = {v: o[0] for v, o in ok.items() if top not in o}
    if not rest:
        return f"set camera_rig's image_fit to {top}" + (
            " and view_fits to {}" if found["view_fits"] else "")
    return ("the views were made differently: set camera_rig's "
            + (f"image_fit to {top} and " if top != found["image_fit"] else "")
            + f"view_fits to {json.dumps(rest)}")


def _naming_cost(costs: np.ndarray, match: Sequence[int]) -> float:
    """Geometric mean over the view pairs of their distance (+1 px) under a naming."""
    V = len(match)
    vals = [costs[a, b, match[a], match[b]] for a, b in combinations(range(V), 2)]
    vals = [v for v in vals if np.isfinite(v)]
    return float(np.exp(np.mean(np.log1p(vals)))) - 1.0 if vals else math.nan


def camera_naming(dets: Any, rig: Any) -> dict[str, Any] | None:
    """Whether the videos are the rig's cameras of their names: the naming of views to
    cameras (each view one camera, the rig's unfilmed cameras too) under which the views'
    detected centre points lie closest to each other's epipolar lines, found by swapping
    two views' cameras (or moving one view onto an unfilmed camera) while that lowers the
    cost. None if the names as given are best, or no other naming halves their distance
    (`MATCH_GAIN`: a symmetric rig's turned naming fits as well and is not said); else the
    views that would change, their distances and the `rename` that gives that naming."""
    views = [n for n in dets.names if n in rig.names]
    cams = list(rig.names)
    if len(views) < 2:
        return None
    costs = _pair_costs(dets, rig, views)
    named = [cams.index(n) for n in views]
    here = _naming_cost(costs, named)
    if not np.isfinite(here):
        return None
    best, best_cost = list(named), here
    for _ in range(2 * len(cams)):  # each step lowers the cost: a few steps at most
        tries = []
        for a, b in combinations(range(len(views)), 2):
            m = list(best)
            m[a], m[b] = m[b], m[a]
            tries.append(m)
        for a in range(len(views)):
            for c in set(range(len(cams))) - set(best):
                m = list(best)
                m[a] = c
                tries.append(m)
        scored = [(_naming_cost(costs, m), m) for m in tries]
        scored = [(c, m) for c, m in scored if np.isfinite(c)]
        if not scored:
            break
        c, m = min(scored, key=lambda cm: cm[0])
        if c >= best_cost:
            break
        best, best_cost = m, c
    if best == named or not best_cost < MATCH_GAIN * here:
        return None
    moved = {views[a]: cams[best[a]] for a in range(len(views)) if best[a] != named[a]}
    # the cameras' new names: each filmed one its view's; the rest the names left over
    new = {cams[best[a]]: views[a] for a in range(len(views))}
    spare = iter(n for n in cams if n not in new.values())
    new.update({c: next(spare) for c in cams if c not in new})
    return {"views": moved, "epipolar_px_named": round(here, 1),
            "epipolar_px_best": round(best_cost, 1),
            "rename": {c: n for c, n in new.items() if c != n}}


def camera_naming_message(found: Mapping[str, Any]) -> str:
    """The error for `camera_naming`'s finding: which video looks like which camera and
    the `rename` to paste."""
    looks = ", ".join(f"{v!r} like camera {c!r}" for v, c in found["views"].items())
    return (f"the videos do not look like the rig's cameras of their names: {looks} "
            f"(named so, the views' detected joints lie a median {found['epipolar_px_best']:g}"
            f" px from each other's epipolar lines; as named, {found['epipolar_px_named']:g}"
            " px). "
            "Rename the videos, or give camera_rig the `rename` "
            f"{json.dumps(found['rename'])} (names as the rig has them now: compose it with "
            "any rename already set); if the names are right, the calibration is of another "
            "setup of these cameras")
