"""One person in every view and every frame, when the footage shows more than one.

BlazePose (pose_detector) returns one person per picture: the most prominent, which with
two actors on a stage is one of them in some views and the other in others, and changes
from frame to frame. Triangulated, such a mix is a figure made of two people that still
solves: a silent wrong answer. Markerless-capture tools keep, in single-person mode, the
person who reprojects consistently across the views (Pose2Sim's personAssociation
triangulates a tracked keypoint for every combination of the views' people and keeps the
combination of least reprojection error, leaving views out until it falls under a
threshold). Here each view has one detection per frame, so the actor is looked for again
where a view's detection is someone else:

- the actor is the person the reference view detects at the first frame, or the one
  whose figure is nearest a pixel point given in that view (`choose_actor`);
- the reference view is kept on that person over time: a leap of its figure between
  neighbouring frames is another person, looked for again in a crop around the last
  place it was seen (`leapt`, `track_box`);
- with a rig, per frame, the views whose detection agrees with the reference's (the
  swap-free centre points triangulated from them reproject within `AGREE` body sizes in
  each) are kept (`agreeing_views`); in a view that disagrees the actor is looked for in a
  crop around where the agreeing views put it (`projected_box`), kept if that agrees, else
  the view is left without the actor at that frame;
- without a rig only the continuity over time can be checked, per view.

The functions here are pure: the detection inside a crop is the caller's `redetect`
(pixels and crop only, so it caches by video content, frame, model and box).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from itertools import combinations, product
from typing import Any

import numpy as np

from nodes.anim.rig import CameraRig, project_view

from .detections import Detections
from .pose_detector import INDEX, N_LANDMARKS, Box, FrameDetection, Polygon

# Points a left/right swap does not move: the midpoints of the sided pairs, and the nose.
CENTRE_PAIRS = tuple((INDEX[f"left_{n}"], INDEX[f"right_{n}"]) for n in (
    "ear", "shoulder", "elbow", "hip", "knee", "ankle"))
MIN_CONF = 0.3  # landmarks less sure than this take no part in the checks
MIN_POINTS = 3  # centre points two views must share for their agreement to be judged
AGREE = 0.2  # body sizes (shoulders to hips): a view further from the others' actor is
# someone else (two people side by side are a body size or more apart)
MOVE = 0.5  # body sizes the actor's centre points may move from one frame to the next
JUMP_BODY = 1.0  # a hips leap of this many body sizes between neighbouring frames
PAD = 0.35  # a crop's margin around the figure looked for, in its larger side
MAX_SUBSETS = 10  # views beyond this are added one at a time, not by every subset

Pose = tuple[np.ndarray, np.ndarray]  # (33, 2) pixels, (33,) confidence
Redetect = Callable[[str, int, Box, Polygon | None], FrameDetection]  # view, frame, box, mask


def centre_points(points: np.ndarray, conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, 2) swap-free centre points of one figure and (P,) their confidence (a pair's
    least sure end); NaN where unsure."""
    pairs = np.array(CENTRE_PAIRS)
    mid = points[pairs].mean(axis=1)
    c = np.minimum(conf[pairs[:, 0]], conf[pairs[:, 1]])
    pts = np.vstack([mid, points[INDEX["nose"]][None]])
    c = np.append(c, conf[INDEX["nose"]])
    pts[c < MIN_CONF] = np.nan
    return pts, c


def body_px(points: np.ndarray) -> float:
    """Shoulders-to-hips distance of one figure, pixels (NaN if either is missing)."""
    sh = points[[INDEX["left_shoulder"], INDEX["right_shoulder"]]].mean(axis=0)
    hips = points[[INDEX["left_hip"], INDEX["right_hip"]]].mean(axis=0)
    return float(np.linalg.norm(sh - hips))


def figure_box(points: np.ndarray, conf: np.ndarray) -> tuple[float, float, float, float]:
    """The box of a figure's sure landmarks (all of them if none is sure)."""
    sure = (conf >= MIN_CONF) & np.isfinite(points[:, 0])
    p = points[sure] if sure.sum() >= 2 else points[np.isfinite(points[:, 0])]
    return (float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()),
            float(p[:, 1].max()))


def pad_box(box: Sequence[float], size: tuple[int, int], pad: float = PAD) -> Box | None:
    """`box` grown by `pad` of its larger side on every side, made whole pixels and kept
    inside the picture; None when too little of it is inside to hold a person."""
    x0, y0, x1, y1 = (float(b) for b in box)
    m = pad * max(x1 - x0, y1 - y0)
    w, h = size
    out = (max(0, int(np.floor(x0 - m))), max(0, int(np.floor(y0 - m))),
           min(w, int(np.ceil(x1 + m))), min(h, int(np.ceil(y1 + m))))
    if out[2] - out[0] < 32 or out[3] - out[1] < 32:
        return None
    return out


def hips(points: np.ndarray) -> np.ndarray:
    return points[[INDEX["left_hip"], INDEX["right_hip"]]].mean(axis=0)


def leapt(before: np.ndarray, after: np.ndarray, gap: int = 1) -> bool:
    """Whether the hips moved more than JUMP_BODY body sizes between two detections
    `gap` frames apart (more allowed over longer gaps): another person, or a false find."""
    size = np.nanmean([body_px(before), body_px(after)])
    if not np.isfinite(size) or size <= 0:
        return False
    step = float(np.linalg.norm(hips(after) - hips(before))) / size
    return bool(step > JUMP_BODY * max(1.0, 0.2 * gap))


def mask_polygon(points: np.ndarray, conf: np.ndarray, grow: float = 0.15) -> Polygon:
    """A figure's outline to paint over (the hull of its sure landmarks, grown by `grow`
    from its centre), whole pixels: the person to look past in a crop."""
    import cv2

    sure = (conf >= MIN_CONF) & np.isfinite(points[:, 0])
    p = points[sure] if sure.sum() >= 3 else points[np.isfinite(points[:, 0])]
    centre = p.mean(axis=0)
    p = centre + (1.0 + grow) * (p - centre)
    hull = cv2.convexHull(np.round(p).astype(np.int32)).reshape(-1, 2)
    return tuple((int(x), int(y)) for x, y in hull)


def track_box(before: np.ndarray, conf: np.ndarray, size: tuple[int, int],
              gap: int = 1) -> Box | None:
    """Where to look for a figure last seen at `before`, `gap` frames later: its box with
    a margin growing with the gap."""
    return pad_box(figure_box(before, conf), size, PAD + 0.05 * max(0, gap - 1))


# --- the actor, given by a pixel point ------------------------------------------

BONES = tuple((INDEX[a], INDEX[b]) for a, b in (
    ("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("nose", "left_shoulder"), ("nose", "right_shoulder")))


def figure_distance(point: Sequence[float], points: np.ndarray, conf: np.ndarray) -> float:
    """Pixels from `point` to the nearest bone of a figure (its sure ones), or the torso
    inside: 0 when the point is within the shoulders-hips quadrilateral's box."""
    p = np.asarray(point, float)
    a = np.array([points[i] for i, j in BONES if min(conf[i], conf[j]) >= MIN_CONF])
    b = np.array([points[j] for i, j in BONES if min(conf[i], conf[j]) >= MIN_CONF])
    if not len(a):
        return float("inf")
    d = b - a
    t = np.clip(np.einsum("ni,ni->n", p - a, d) / np.maximum(np.einsum("ni,ni->n", d, d),
                                                             1e-9), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - p, axis=1)))


def point_box(point: Sequence[float], scale: float, size: tuple[int, int]) -> Box | None:
    """A crop centred on `point` big enough for a standing figure `scale` px tall."""
    x, y = (float(v) for v in point)
    half = 0.5 * scale
    return pad_box((x - 0.5 * half, y - half, x + 0.5 * half, y + half), size, 0.2)


def point_param(given: Any, size: tuple[int, int]) -> tuple[float, float] | None:
    """The `person` param: None ([] or empty: the reference view's person at the first
    frame) or an [x, y] pixel inside a picture of `size`; ValueError saying what is
    expected otherwise."""
    if given is None or (isinstance(given, list | tuple | str) and not len(given)):
        return None
    try:
        if isinstance(given, str | dict):
            raise ValueError
        x, y = (float(v) for v in given)
        if not (0 <= x < size[0] and 0 <= y < size[1]):
            raise ValueError
    except (TypeError, ValueError):
        from nodegraph.params import short_repr

        raise ValueError(f"expected [x, y], a pixel on the actor in the first frame "
                         f"(inside {size[0]}x{size[1]}), or [] for the person detected "
                         f"there; got {short_repr(given, 60)}") from None
    return x, y


def choose_actor(candidates: Sequence[Pose], point: Sequence[float]) -> int:
    """The index of the figure nearest `point` (ties: the first)."""
    d = [figure_distance(point, p, c) for p, c in candidates]
    return int(np.argmin(d))


# --- agreement across views -------------------------------------------------------

def triangulate_centres(rig: CameraRig, poses: Mapping[str, Pose],
                        subsets: Sequence[Sequence[str]]) -> tuple[np.ndarray, np.ndarray]:
    """Per subset of views, its (P, 3) centre points triangulated from those views' poses
    and which are ok: (S, P, 3), (S, P); one batched triangulation for all subsets."""
    from .triangulate import dlt, triangulate_points, undistort_pixels

    names = [n for n in rig.names if n in poses]
    P = len(CENTRE_PAIRS) + 1
    centres = {n: centre_points(*poses[n])[0] for n in names}
    px = np.full((len(rig.names), len(subsets) * P, 2), np.nan)
    seen = np.zeros((len(rig.names), len(subsets) * P), bool)
    for s, sub in enumerate(subsets):
        for n in sub:
            v = rig.names.index(n)
            px[v, s * P:(s + 1) * P] = centres[n]
            seen[v, s * P:(s + 1) * P] = np.isfinite(centres[n][:, 0])
    seen &= np.isfinite(px).all(axis=-1)
    if rig.method == "calibrated":  # the points alone: triangulate_points's reprojection
        # and ray distances are not needed here and cost more than the points
        X, ok = dlt(rig.cameras, undistort_pixels(rig.cameras, px, seen), seen)
    else:
        X, _, _, ok = triangulate_points(rig, px, seen)
    return X.reshape(len(subsets), P, 3), ok.reshape(len(subsets), P)


def view_errors(rig: CameraRig, poses: Mapping[str, Pose], X: np.ndarray, ok: np.ndarray,
                views: Sequence[str]) -> np.ndarray:
    """(S, len(views)): how far each view's figure is from each of S sets of 3-D centre
    points (X (S, P, 3), ok (S, P)), in its body sizes: the median over the centre points
    both have (inf when fewer than MIN_POINTS). One projection per view for all sets (a
    distorted camera's projection has a fixed cost per call)."""
    S, P = ok.shape
    out = np.full((S, len(views)), np.inf)
    for j, n in enumerate(views):
        c, _ = centre_points(*poses[n])
        size = body_px(poses[n][0])
        use = ok & np.isfinite(c[:, 0])[None]
        rows = use.sum(axis=1) >= MIN_POINTS
        if not rows.any() or not np.isfinite(size) or size <= 0:
            continue
        d = np.full((S, P), np.inf)
        seen_px = project_view(rig, rig.camera(n), X[use])
        d[use] = np.linalg.norm(seen_px - np.broadcast_to(c, (S, P, 2))[use], axis=1)
        out[rows, j] = _row_medians(d[rows], use[rows].sum(axis=1)) / size
    return out


def _row_medians(d: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Each row's median over its first k values once sorted (the rest are inf): what
    np.median of those k gives, without nanmedian's cost per row."""
    d = np.sort(d, axis=1)
    lo = np.take_along_axis(d, ((k - 1) // 2)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(d, (k // 2)[:, None], axis=1)[:, 0]
    return (lo + hi) / 2


def view_error(rig: CameraRig, view: str, X: np.ndarray, ok: np.ndarray, pose: Pose) -> float:
    """`view_errors` of one figure against one set of centre points."""
    return float(view_errors(rig, {view: pose}, X[None], ok[None], [view])[0, 0])


def agreeing_views(rig: CameraRig, poses: Mapping[str, Pose], anchor: str,
                   tol: float = AGREE) -> tuple[list[str], dict[str, float],
                                                np.ndarray | None, np.ndarray | None]:
    """The largest set of views (with `anchor`) whose figures are one person: every one
    within `tol` body sizes of the centre points triangulated from them all (least mean
    error among sets as large). Returns it, each view's error against it (the views
    outside: against it too; inf where they cannot be judged) and its centre points
    (P, 3) and which are ok (None when the anchor is alone)."""
    others = [n for n in rig.names if n in poses and n != anchor]
    if len(others) <= MAX_SUBSETS:
        subsets = [(anchor, *c) for k in range(len(others), 0, -1)
                   for c in combinations(others, k)]
    else:  # too many to try them all: the anchor with each other view, then grown
        subsets = [(anchor, n) for n in others]
    if not subsets:
        return [anchor], {anchor: 0.0}, None, None
    names = [anchor, *others]
    X, ok = triangulate_centres(rig, poses, subsets)
    E = view_errors(rig, poses, X, ok, names)
    col = {n: j for j, n in enumerate(names)}
    best, size_done, best_mean = -1, 0, float("inf")
    for s, sub in enumerate(subsets):
        if len(sub) < size_done:
            break  # a larger set agreed
        errs = E[s, [col[n] for n in sub]]
        worst, mean = float(errs.max()), float(np.mean(errs))
        if worst < tol and mean < best_mean:
            size_done, best_mean, best = len(sub), mean, s
    chosen = list(subsets[best]) if best >= 0 else [anchor]
    if len(others) > MAX_SUBSETS and len(chosen) == 2:
        chosen = _grow(rig, poses, chosen, others, tol)
        X, ok = triangulate_centres(rig, poses, [chosen])
        E, best = view_errors(rig, poses, X, ok, names), 0
    if len(chosen) < 2:
        return [anchor], {anchor: 0.0}, None, None
    errs = {n: float(E[best, col[n]]) for n in names}
    return [n for n in rig.names if n in chosen], errs, X[best], ok[best]


def _grow(rig: CameraRig, poses: Mapping[str, Pose], chosen: list[str], others: list[str],
          tol: float) -> list[str]:
    """Views added one at a time while they agree with the ones chosen (many cameras)."""
    chosen = list(chosen)
    for n in others:
        if n in chosen:
            continue
        X, ok = triangulate_centres(rig, poses, [chosen])
        if view_error(rig, n, X[0], ok[0], poses[n]) < tol:
            chosen.append(n)
    return chosen


def best_combination(rig: CameraRig, anchor: str, options: Mapping[str, Sequence[Pose]],
                     tol: float = AGREE) -> dict[str, int]:
    """Which of each view's figures (`options`: the anchor's first, the others' any) make
    one person with the anchor's: the combination (a view may take none) with the most
    views all within `tol` body sizes of their triangulation, then the fewest figures
    other than each view's first, then the least mean error. Returns {view: index}."""
    views = [n for n in rig.names if n in options and n != anchor]
    best, rank = {anchor: 0}, (1, 0, 0.0)
    for pick in product(*[range(-1, len(options[n])) for n in views]):
        chosen = {anchor: 0, **{n: i for n, i in zip(views, pick, strict=True) if i >= 0}}
        if len(chosen) < max(2, rank[0]):
            continue
        poses = {n: options[n][i] for n, i in chosen.items()}
        X, ok = triangulate_centres(rig, poses, [list(poses)])
        errs = [view_error(rig, n, X[0], ok[0], p) for n, p in poses.items()]
        here = (len(chosen), -sum(i > 0 for i in chosen.values()), -float(np.mean(errs)))
        if max(errs) < tol and here > rank:
            best, rank = chosen, here
    return best


def projected_box(rig: CameraRig, view: str, X: np.ndarray, ok: np.ndarray,
                  size: tuple[int, int]) -> Box | None:
    """Where the agreeing views put the actor in `view`: the box of its projected centre
    points, widened by a body size for the limbs, with a margin; None if off the picture."""
    if ok.sum() < MIN_POINTS:
        return None
    p = project_view(rig, rig.camera(view), X[ok])
    full = np.full((len(CENTRE_PAIRS) + 1, 2), np.nan)
    full[np.flatnonzero(ok)] = p
    shoulders, hip = full[1], full[3]  # CENTRE_PAIRS order: ear, shoulder, elbow, hip...
    body = float(np.linalg.norm(shoulders - hip)) if np.all(np.isfinite(
        [shoulders, hip])) else 0.25 * float(np.ptp(p[:, 1]))
    x0, y0 = p.min(axis=0) - body
    x1, y1 = p.max(axis=0) + body
    if x1 < 0 or y1 < 0 or x0 > size[0] or y0 > size[1]:
        return None
    return pad_box((x0, y0, x1, y1), size, 0.1)


# --- the whole clip -------------------------------------------------------------------

def select_person(dets: Detections, rig: CameraRig | None, reference: str,
                  redetect: Redetect, start: int | None = None,
                  point: Sequence[float] | None = None, tol: float = AGREE
                  ) -> tuple[Detections, dict[str, Any]]:
    """The detections with, in every view and frame, the actor or nothing (see the
    module doc), and a report: per view the sync frames where another person was
    detected and what was done (`found_in_crop`, `left_out`), and how the actor was
    chosen. `start`: the sync frame the actor is taken at (default the first);
    `redetect(view, source frame, box)` detects inside a box."""
    names = dets.names
    if rig is not None and sum(n in dets.views for n in rig.names) < 2:
        rig = None  # one filmed camera: nothing to triangulate, only time to go by
    frames = dets.sync_frames()
    if not frames:
        return dets, {"actor": None, "views": {}}
    first = frames[0] if start is None else min(frames, key=lambda f: (abs(f - start), f))
    pts = {n: v.points.copy() for n, v in dets.views.items()}
    conf = {n: v.conf.copy() for n, v in dets.views.items()}
    log: dict[str, dict[str, list[int]]] = {n: {"found_in_crop": [], "left_out": []}
                                            for n in names}
    state = _Track(dets, rig, reference, redetect, tol, pts, conf, log)
    actor = state.begin(first, point)
    for f in [f for f in frames if f > first]:
        state.frame(f)
    state.last, state.last_3d = state.at_start
    for f in [f for f in reversed(frames) if f < first]:
        state.frame(f)
    views = {n: replace(v, points=pts[n], conf=conf[n]) for n, v in dets.views.items()}
    report = {"actor": actor, "method": "views and time" if rig is not None else
              "time only (no rig: each view kept on one person over time)",
              "views": {n: {k: sorted(fs) for k, fs in log[n].items() if fs}
                        for n in names if any(log[n].values())}}
    return dets.with_views(views), report


class _Track:
    """The per-frame steps of `select_person`, with where the actor was last seen."""

    def __init__(self, dets: Detections, rig: CameraRig | None, reference: str,
                 redetect: Redetect, tol: float, pts: dict, conf: dict, log: dict):
        self.dets, self.rig, self.ref, self.redetect, self.tol = dets, rig, reference, \
            redetect, tol
        self.pts, self.conf, self.log = pts, conf, log
        self.last: dict[str, tuple[int, Pose]] = {}  # view -> (sync frame, actor pose)
        # the actor's centre points triangulated last: (P, 3), ok (P,), sync frame
        self.last_3d: tuple[np.ndarray, np.ndarray, int] | None = None
        self.at_start: tuple[dict, Any] = ({}, None)

    def pose(self, n: str, f: int) -> Pose | None:
        i = self.dets.views[n].index_of(f + self.dets.offset(n))
        if i is None or not np.isfinite(self.pts[n][i, 0, 0]):
            return None
        return self.pts[n][i], self.conf[n][i]

    def has(self, n: str, f: int) -> bool:
        return self.dets.views[n].index_of(f + self.dets.offset(n)) is not None

    def set(self, n: str, f: int, pose: Pose | None, why: str | None) -> None:
        i = self.dets.views[n].index_of(f + self.dets.offset(n))
        if pose is None:
            self.pts[n][i], self.conf[n][i] = np.nan, 0.0
        else:
            self.pts[n][i], self.conf[n][i] = pose
            self.last[n] = (f, pose)
        if why is not None:
            self.log[n][why].append(int(f))

    def look(self, n: str, f: int, box: Box | None, mask: Polygon | None = None
             ) -> Pose | None:
        if box is None:
            return None
        d = self.redetect(n, f + self.dets.offset(n), box, mask)
        return (d.points, d.confidence) if d.found else None

    def find(self, n: str, f: int, box: Box | None, accept: Callable[[Pose], bool]
             ) -> Pose | None:
        """The actor inside `box` if the model finds it there, or, when it finds someone
        `accept` refuses, with that person painted over; else None."""
        got = self.look(n, f, box)
        if got is None or accept(got):
            return got
        got = self.look(n, f, box, mask_polygon(*got))
        return got if got is not None and accept(got) else None

    def size(self, n: str) -> tuple[int, int]:
        return tuple(self.dets.views[n].size)

    def begin(self, f: int, point: Sequence[float] | None) -> dict[str, Any]:
        """The actor at the first frame: the reference's person, or the one nearest
        `point` (its detection or one in a crop around the point)."""
        chosen: dict[str, Any] = {"view": self.ref, "frame": int(f)}
        got = self.pose(self.ref, f) if self.has(self.ref, f) else None
        if point is not None and self.has(self.ref, f):
            scale = (figure_box(*got)[3] - figure_box(*got)[1]) if got is not None else \
                self.size(self.ref)[1] / 2
            box = point_box(point, 1.2 * scale, self.size(self.ref))
            near = self.find(self.ref, f, box, lambda p: got is None or figure_distance(
                point, *p) < figure_distance(point, *got))
            cands = [c for c in (got, near) if c is not None]
            chosen["point"] = [float(point[0]), float(point[1])]
            if cands:
                k = choose_actor(cands, point)
                chosen["found_in_crop"] = bool(cands[k] is not got)
                chosen["distance_px"] = round(figure_distance(point, *cands[k]), 1)
                if cands[k] is not got:
                    self.set(self.ref, f, cands[k], None)
                got = cands[k]
        if got is not None:
            chosen["box"] = [round(b) for b in figure_box(*got)]
            chosen["hips"] = [round(float(v), 1) for v in hips(got[0])]
        self.frame(f)
        self.at_start = (dict(self.last), self.last_3d)
        return chosen

    def keep_on(self, n: str, f: int, got: Pose | None) -> None:
        """A view's actor over time alone: its detection if it goes on from where the
        actor was last seen, else one found in a crop there, else none."""
        last = self.last.get(n)
        if last is None:
            if got is not None:
                self.last[n] = (f, got)
            return
        gap = abs(f - last[0])
        if got is not None and not leapt(last[1][0], got[0], gap):
            self.last[n] = (f, got)
            return
        found = self.find(n, f, track_box(*last[1], self.size(n), gap),
                          lambda p: not leapt(last[1][0], p[0], gap))
        self.set(n, f, found, "found_in_crop" if found is not None else
                 "left_out" if got is not None else None)

    def frame(self, f: int) -> None:
        names = [n for n in self.dets.names if self.has(n, f)]
        if self.rig is None:  # each view on its own over time (the reference too)
            for n in names:
                self.keep_on(n, f, self.pose(n, f))
            return
        self.across(f, [n for n in names if n in self.rig.names])

    def across(self, f: int, names: list[str]) -> None:
        """With a rig: the views whose detections agree with each other and with where
        the actor was at the last frame (at the first: with the reference's) are kept;
        the others are looked at again in a crop around where those put the actor."""
        rig = self.rig
        poses = {n: p for n in names if (p := self.pose(n, f)) is not None}
        cropped: set[str] = set()
        prior = self.last_3d
        if prior is None:  # the first frame: the reference's person is the actor
            anchor = self.ref if self.ref in poses else None
            cands = dict(poses)
            if anchor is not None:
                cropped = self.first_agreement(f, poses, anchor, cands)
        else:
            X0, ok0, f0 = prior
            move = min(1.0, MOVE + 0.1 * (abs(f - f0) - 1))
            near = dict(zip(poses, view_errors(rig, poses, X0[None], ok0[None],
                                               list(poses))[0], strict=True))
            cands = {n: poses[n] for n in poses if near[n] < move}
            anchor = (self.ref if self.ref in cands else
                      min(cands, key=near.__getitem__) if cands else None)
        chosen, _, X, ok = agreeing_views(rig, cands, anchor, self.tol) if anchor else \
            ([], {}, None, None)
        if prior is not None and len(chosen) < 2:
            # one view or none on the actor: look again in the others, around where the
            # actor was
            for n in names:
                if n in chosen:
                    continue
                found = self.find(n, f, projected_box(rig, n, X0, ok0, self.size(n)),
                                  lambda p, n=n: view_error(rig, n, X0, ok0, p) < move)
                if found is not None:
                    cands[n] = found
                    cropped.add(n)
            if anchor is None and cands:
                anchor = min(cands, key=lambda n: view_error(rig, n, X0, ok0, cands[n]))
            chosen, _, X, ok = agreeing_views(rig, cands, anchor, self.tol) if anchor else \
                ([], {}, None, None)
        if len(chosen) < 2:  # the actor is nowhere to be triangulated at this frame
            for n in names:
                if n not in chosen and n in poses:
                    self.set(n, f, None, "left_out")
            return
        for n in names:
            if n in chosen:
                self.set(n, f, cands[n], "found_in_crop" if n in cropped else None)
                continue
            found = self.find(n, f, projected_box(rig, n, X, ok, self.size(n)),
                              lambda p, n=n: view_error(rig, n, X, ok, p) < self.tol)
            if found is not None:
                self.set(n, f, found, "found_in_crop")
            elif n in poses:
                self.set(n, f, None, "left_out")
        self.last_3d = X, ok, f

    def first_agreement(self, f: int, poses: dict[str, Pose], anchor: str,
                        cands: dict[str, Pose]) -> set[str]:
        """At the first frame, where not every view's figure is the anchor's person: the
        others looked for again over each picture with its figure painted over, and the
        combination making one person with the anchor's kept in `cands` (those not in
        it taken out). Returns the views whose figure came from that second look."""
        chosen = agreeing_views(self.rig, poses, anchor, self.tol)[0]
        if len(chosen) == len(poses):
            return set()
        options = {n: [p] for n, p in poses.items()}
        for n, p in poses.items():
            if n != anchor:
                w, h = self.size(n)
                again = self.look(n, f, (0, 0, w, h), mask_polygon(*p))
                if again is not None:
                    options[n].append(again)
        pick = best_combination(self.rig, anchor, options, self.tol)
        cands.clear()
        cands.update({n: options[n][i] for n, i in pick.items()})
        return {n for n, i in pick.items() if i > 0}


# --- limbs of someone else --------------------------------------------------------

STRAY = 0.4  # body sizes: a landmark this far from where the other views put it


def drop_strays(dets: Detections, rig: CameraRig, tol: float = STRAY
                ) -> tuple[Detections, dict[str, int]]:
    """Where people overlap, a view's figure of the actor can carry a limb of the person
    in front (BlazePose finds one figure in what it sees). Per sync frame and landmark
    seen by three views or more, the view furthest from the others' triangulation, if
    beyond `tol` of its body size, has that landmark's confidence set to 0 (so no
    suggestion ends there), then the next, while three remain. Run after the left/right
    swaps are resolved (the labels agree across views). Returns the detections and the
    landmarks dropped per view."""
    from .triangulate import triangulate_points

    names = [n for n in rig.names if n in dets.views]
    conf = {n: dets.views[n].conf.copy() for n in names}
    dropped = dict.fromkeys(names, 0)
    for f in dets.sync_frames():
        at = {n: dets.views[n].index_of(f + dets.offset(n)) for n in names}
        px = np.full((len(rig.names), N_LANDMARKS, 2), np.nan)
        seen = np.zeros((len(rig.names), N_LANDMARKS), bool)
        size = np.full(len(rig.names), np.nan)
        for n, i in at.items():
            if i is None or not dets.views[n].found[i]:
                continue
            v = rig.names.index(n)
            px[v], seen[v] = dets.views[n].points[i], conf[n][i] >= MIN_CONF
            size[v] = body_px(px[v])
        while True:
            counts = seen.sum(axis=0)
            todo = np.flatnonzero(counts >= 3)
            if not len(todo):
                break
            err = _left_out_errors(rig, px[:, todo], seen[:, todo], triangulate_points)
            err = err / size[:, None]
            err[~seen[:, todo] | ~np.isfinite(err)] = -1.0
            worst = np.argmax(err, axis=0)
            bad = err[worst, np.arange(len(todo))] > tol
            if not bad.any():
                break
            for k in np.flatnonzero(bad):
                v, lm = int(worst[k]), int(todo[k])
                n = rig.names[v]
                seen[v, lm] = False
                conf[n][at[n], lm] = 0.0
                dropped[n] += 1
    views = {n: replace(v, conf=conf[n]) if n in conf else v for n, v in dets.views.items()}
    return dets.with_views(views), {n: c for n, c in dropped.items() if c}


def _left_out_errors(rig: CameraRig, px: np.ndarray, seen: np.ndarray, triangulate
                     ) -> np.ndarray:
    """(V, N) pixels each view is from the points triangulated by the other views."""
    V, N = seen.shape
    pix = np.repeat(px[:, None], V, axis=1).reshape(len(rig.names), V * N, 2)
    s = np.repeat(seen[:, None], V, axis=1)
    for v in range(V):
        s[v, v] = False  # the view left out of its own row
    X, _, _, ok = triangulate(rig, pix, s.reshape(len(rig.names), V * N))
    X = X.reshape(V, N, 3)
    ok = ok.reshape(V, N)
    err = np.full((V, N), np.nan)
    for v, n in enumerate(rig.names):
        use = ok[v] & seen[v]
        if use.any():
            seen_px = project_view(rig, rig.camera(n), X[v, use])
            err[v, use] = np.linalg.norm(seen_px - px[v, use], axis=1)
    return err
