"""Left/right swaps of detected landmarks, resolved across views and over time.

BlazePose sometimes labels the actor's left limbs as the right ones (on the Pose2Sim demo
in about a quarter of view-frames), the arms and the legs separately. Before triangulating:

- across views (with a calibrated rig): per sync frame and limb group, every relabelling of
  the views that see the person is triangulated; the one whose points reproject best wins
  (swapping every view at once reprojects the same, so that pair is told apart by the
  figure's handedness: its left lies on its up x forward side, forward being where the nose
  is, up from the hips to the shoulders over the clip);
- the handedness is smoothed over time by a two-state Viterbi (the 3-D joints move little
  from one frame to the next under the right labels);
- without a rig, or where one view alone sees the person, each view is labelled by the same
  Viterbi on its 2-D points, with a small prior for the detector's own labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from itertools import product

import numpy as np

from nodes.anim.rig import CameraRig

from .detections import GROUPS, Detections, apply_swaps, mirror_conf, mirror_group
from .pose_detector import INDEX
from .triangulate import triangulate_points

MIN_CONF = 0.3  # landmarks below this take no part in the vote
CLIP_PX = 60.0  # a point reprojecting worse than this counts as this (robust)
PRIOR = 0.15  # Viterbi cost of overruling the detector's label (in body-size units)


def _viterbi(unary: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """unary (T, 2), trans (T-1, 2, 2) -> (T,) best state path."""
    T = len(unary)
    cost, back = unary[0].copy(), np.zeros((T, 2), int)
    for t in range(1, T):
        c = cost[:, None] + trans[t - 1]
        back[t] = np.argmin(c, axis=0)
        cost = c[back[t], [0, 1]] + unary[t]
    path = np.zeros(T, int)
    path[-1] = int(np.argmin(cost))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def _jump(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted mean distance between point sets a, b (..., P, D); NaN-safe."""
    d = np.linalg.norm(a - b, axis=-1)
    ok = np.isfinite(d) & (w > 0)
    return np.where(ok, d * w, 0.0).sum(-1) / np.maximum(np.where(ok, w, 0).sum(-1), 1e-9)


def body_size(points: np.ndarray) -> float:
    """Median hips-to-shoulders distance: the unit the 2-D jumps are measured in."""
    hips = points[:, [INDEX["left_hip"], INDEX["right_hip"]]].mean(1)
    sh = points[:, [INDEX["left_shoulder"], INDEX["right_shoulder"]]].mean(1)
    d = np.linalg.norm(sh - hips, axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else 1.0


def temporal_flips(points: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """(F, 33, 2|3) points in time order (NaN rows: no person) -> (F, 2) flips per group
    that make each frame's labels continue the previous frame's."""
    F = len(points)
    out = np.zeros((F, len(GROUPS)), bool)
    rows = np.flatnonzero(np.isfinite(points[:, 0, 0]))
    if len(rows) < 2:
        return out
    scale = body_size(points[rows])
    for g, group in enumerate(GROUPS):
        p, c = points[rows][:, group], conf[rows][:, group]
        m = mirror_group(points[rows], group)[:, group]
        mc = mirror_conf(conf[rows], group)[:, group]
        w = np.minimum(c[1:], c[:-1])
        trans = np.empty((len(rows) - 1, 2, 2))
        trans[:, 0, 0] = _jump(p[:-1], p[1:], w)
        trans[:, 1, 1] = _jump(m[:-1], m[1:], np.minimum(mc[1:], mc[:-1]))
        trans[:, 0, 1] = _jump(p[:-1], m[1:], w)
        trans[:, 1, 0] = _jump(m[:-1], p[1:], w)
        unary = np.column_stack([np.zeros(len(rows)), np.full(len(rows), PRIOR)])
        out[rows, g] = _viterbi(unary, trans / scale).astype(bool)
    return out


def _pair_points(group: np.ndarray) -> np.ndarray:
    """The group's sided landmarks (the nose-like unsided ones cannot swap)."""
    from .pose_detector import MIRROR

    return group[MIRROR[group] != group]


def filmed(rig: CameraRig, dets: Detections) -> tuple[CameraRig, list[str]]:
    """The rig's cameras that have a view, in the rig's order, and their names. The
    triangulation takes one pixel row per rig camera: a rig that lists more cameras than
    there are videos (2 of a 4-phone rig filmed) keeps only the filmed ones."""
    views = [v for v in rig.names if v in dets.views]
    return replace(rig, cameras=tuple(rig.camera(v) for v in views)), views


def actor_up(dets: Detections, rig: CameraRig) -> np.ndarray | None:
    """The actor's hips -> shoulders direction in the rig's world (unit), None if no frame
    shows them in two views. A calibration read with the wrong up axis shows here first:
    the actor stands along its world's Z (or lies along -Z) instead of +Y."""
    rig, views = filmed(rig, dets)
    frames = dets.sync_frames()
    got = {f: {v: x for v in views if (x := dets.at(v, f)) is not None} for f in frames}
    frames = [f for f in frames if len(got[f]) >= 2]
    return _up_vector(rig, views, got, frames) if frames else None


def cross_view_flips(dets: Detections, rig: CameraRig, frames: Sequence[int]
                     ) -> dict[str, dict[int, np.ndarray]]:
    """Per view, sync frame -> (2,) flips per group, for the frames at least two views of
    the rig see; the labelling that triangulates consistently, handedness from the nose."""
    rig, views = filmed(rig, dets)
    out: dict[str, dict[int, np.ndarray]] = {v: {} for v in views}
    got = {f: {v: dets.at(v, f) for v in views} for f in frames}
    got = {f: {v: x for v, x in g.items() if x is not None} for f, g in got.items()}
    frames = [f for f in frames if len(got[f]) >= 2]
    if not frames:
        return out
    chosen: dict[int, list[np.ndarray]] = {}
    sides3d: dict[int, list] = {}
    for g, group in enumerate(GROUPS):
        pts_idx = _pair_points(group)
        combos_by_frame, pts3_by_frame = _best_labels(rig, views, got, frames, group, pts_idx)
        chosen[g] = combos_by_frame
        sides3d[g] = pts3_by_frame
    up = _up_vector(rig, views, got, frames)
    for g in range(len(GROUPS)):
        labels = np.array(chosen[g])  # (T, V) the best relative labelling per frame
        pts3, mir3, hand = zip(*sides3d[g], strict=True)
        handed = np.array([h(up) for h in hand])  # (T,) > 0: left on the left side
        unary = np.column_stack([np.maximum(-handed, 0), np.maximum(handed, 0)])
        pts3, mir3 = np.array(pts3), np.array(mir3)
        w = np.isfinite(pts3[..., 0]).astype(float)
        trans = np.empty((len(frames) - 1, 2, 2)) if len(frames) > 1 else np.zeros((0, 2, 2))
        if len(frames) > 1:
            trans[:, 0, 0] = _jump(pts3[:-1], pts3[1:], w[1:] * w[:-1])
            trans[:, 1, 1] = _jump(mir3[:-1], mir3[1:], w[1:] * w[:-1])
            trans[:, 0, 1] = _jump(pts3[:-1], mir3[1:], w[1:] * w[:-1])
            trans[:, 1, 0] = _jump(mir3[:-1], pts3[1:], w[1:] * w[:-1])
            # continuity in body-size units, handedness in (normalised) units of one
            size = np.nanmedian(np.linalg.norm(pts3[:, 0] - pts3[:, 1], axis=-1)) or 1.0
            trans /= max(float(size), 1e-6)
        state = _viterbi(unary, trans) if len(frames) > 1 else np.argmin(unary, axis=1)
        for t, f in enumerate(frames):
            flips = labels[t] ^ bool(state[t])
            for vi, v in enumerate(views):
                if v in got[f]:
                    out[v].setdefault(f, np.zeros(len(GROUPS), bool))[g] = flips[vi]
    return out


def _best_labels(rig: CameraRig, views: list[str], got: dict, frames: list[int],
                 group: np.ndarray, idx: np.ndarray) -> tuple[list[np.ndarray], list]:
    """Per frame the relative labelling (which views to flip; the view seeing the most
    keeps its labels) whose triangulation reprojects best, and the 3-D points."""
    V = len(views)
    combos = np.array(list(product([False, True], repeat=V)))
    out_labels, out_pts = [], []
    for f in frames:
        seen_v = np.array([v in got[f] for v in views])
        base = np.full((V, 33, 2), np.nan)
        conf = np.zeros((V, 33))
        for vi, v in enumerate(views):
            if seen_v[vi]:
                base[vi], conf[vi] = got[f][v]
        mirrored = mirror_group(base, group)
        mconf = mirror_conf(conf, group)
        # combos that differ only on unseen views are the same; keep the first view seeing
        # the person unflipped (flipping every view is the same triangulation)
        first = int(np.flatnonzero(seen_v)[0])
        cand = [c for c in combos if not c[first] and not np.any(c & ~seen_v)]
        px = np.stack([np.where(c[:, None, None], mirrored, base)[:, idx] for c in cand], 1)
        cf = np.stack([np.where(c[:, None], mconf, conf)[:, idx] for c in cand], 1)
        C, P = len(cand), len(idx)
        seen = (cf >= MIN_CONF) & seen_v[:, None, None]
        pts, err, _, ok = triangulate_points(rig, px.reshape(V, -1, 2), seen.reshape(V, -1))
        err = np.where(ok, np.minimum(err, CLIP_PX), CLIP_PX).reshape(C, P)
        # per-view residuals would be better, but RMS per point already separates labellings
        cost = err.mean(axis=1) + 0.5 * np.array([c.sum() for c in cand])  # ties: fewer flips
        best = int(np.argmin(cost))
        label = cand[best]
        p3 = np.where(ok.reshape(C, P)[best][:, None], pts.reshape(C, P, 3)[best], np.nan)
        out_labels.append(label)
        out_pts.append(_handedness_pack(p3, idx, rig, views, got[f], label, group))
    return out_labels, out_pts


def _handedness_pack(p3: np.ndarray, idx: np.ndarray, rig, views, got_f, label, group):
    """(3-D points, mirrored 3-D points, handedness fn(up) -> score) of one frame."""
    from .pose_detector import MIRROR

    pos = {int(i): k for k, i in enumerate(idx)}
    mir = p3[[pos[int(MIRROR[i])] for i in idx]]
    # left-minus-right of the group's main pair (shoulders or hips), over all its pairs
    lefts = [k for k, i in enumerate(idx) if "left" in _name(i)]
    rights = [pos[int(MIRROR[idx[k]])] for k in lefts]
    lr = np.nanmean(p3[lefts] - p3[rights], axis=0)
    nose = _triangulate_one(rig, views, got_f, INDEX["nose"])
    mid = np.nanmean(p3, axis=0)

    def handed(up: np.ndarray) -> float:
        if nose is None or not np.all(np.isfinite(lr)):
            return 0.0
        fwd = nose - mid
        fwd = fwd - up * (fwd @ up)
        side = np.cross(up, fwd)
        n = np.linalg.norm(side) * np.linalg.norm(lr)
        return float(lr @ side / n) if n > 1e-12 else 0.0

    return p3, mir, handed


def _name(i: int) -> str:
    from .pose_detector import LANDMARKS

    return LANDMARKS[int(i)]


def _triangulate_one(rig, views, got_f, lm: int) -> np.ndarray | None:
    px = np.full((len(views), 1, 2), np.nan)
    seen = np.zeros((len(views), 1), bool)
    for vi, v in enumerate(views):
        if v in got_f and got_f[v][1][lm] >= MIN_CONF:
            px[vi, 0], seen[vi, 0] = got_f[v][0][lm], True
    if seen.sum() < 2:
        return None
    pts, _, _, ok = triangulate_points(rig, px, seen)
    return pts[0] if ok[0] else None


def _up_vector(rig, views, got, frames) -> np.ndarray:
    """Hips -> shoulders over the clip (swap-free: midpoints), unit; world +Y if unseen."""
    ups = []
    for f in frames[:: max(1, len(frames) // 30)]:
        sh = [_triangulate_one(rig, views, got[f], INDEX[n]) for n in
              ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]
        if all(s is not None for s in sh):
            ups.append((sh[0] + sh[1]) / 2 - (sh[2] + sh[3]) / 2)
    if not ups:
        return np.array([0.0, 1.0, 0.0])
    u = np.median(np.array(ups), axis=0)
    return u / (np.linalg.norm(u) or 1.0)


def resolve_swaps(dets: Detections, rig: CameraRig | None = None
                  ) -> tuple[Detections, dict]:
    """Detections with left/right relabelled where needed, and a report: swaps fixed per
    view and group, and the (view, sync frame, group) list."""
    flips = {v: np.zeros((len(d.frames), len(GROUPS)), bool) for v, d in dets.views.items()}
    decided = {v: np.zeros(len(d.frames), bool) for v, d in dets.views.items()}
    if rig is not None:
        cross = cross_view_flips(dets, rig, dets.sync_frames())
        for v, per in cross.items():
            d = dets.views[v]
            for f, fl in per.items():
                i = d.index_of(f + dets.offset(v))
                flips[v][i], decided[v][i] = fl, True
    for v, d in dets.views.items():  # the rest (no rig, or one view alone): over time
        if decided[v].all():
            continue
        tf = temporal_flips(d.points, d.conf)
        flips[v][~decided[v]] = tf[~decided[v]]
    views = {v: apply_swaps(d, flips[v]) for v, d in dets.views.items()}
    names = ("arms", "legs")
    fixed = [{"view": v, "frame": int(dets.views[v].frames[i]) - dets.offset(v),
              "group": names[g]} for v in flips for i, g in zip(*np.nonzero(flips[v]),
                                                               strict=True)]
    report = {"swaps_fixed": len(fixed),
              "per_view": {v: {names[g]: int(flips[v][:, g].sum()) for g in range(2)}
                           for v in flips},
              "method": "views and time" if rig is not None else "time only",
              "fixed": fixed[:500]}
    return dets.with_views(views), report
