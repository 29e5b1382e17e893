"""Connected stick figures: merge the traced endpoints that denote the same joint.

An animator drawing a connected figure draws each joint once, but a trace stores every
link as its own segment, so a joint appears as the tip of its parent's link and as the
start of its own (and of siblings that start at the same place). Hand tracing puts these
endpoints a pixel or three apart; averaging them per view before triangulation gives
every link the same, better estimate of the shared joint. The weights are the segments'
pixel lengths, so a short link (hand, neck) is pinned to the end of its long neighbour
rather than dragging it. Figures traced as free segments (`TraceKey.connected` False,
as in the thesis) are left untouched.

`point_map` names, for a skeleton, the distinct skeleton points the segment endpoints
denote; the constrained solve uses the same map.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nodegraph import LOCAL, Input, NodeError, NodeType, Output, Param
from nodes.anim.skeleton import Skeleton
from nodes.anim.trace import TraceKey

ZERO = 1e-12


@dataclass(frozen=True, eq=False)
class PointMap:
    """Distinct points of a skeleton that traced endpoints denote.

    Point i is the position of joint `joint[i]` when `end_of[i] < 0`, else the end site of
    joint `end_of[i]`. It moves with the rotation of joint `frame[i]` and its ancestors."""

    links: tuple[str, ...]  # skeleton.links, the order of `start` and `tip`
    start: np.ndarray  # (L,) point of each link's joint
    tip: np.ndarray  # (L,) point of each link's tip
    root: int  # point of the root joint (the root mark)
    joint: np.ndarray  # (P,) representative joint of a joint point (-1 for end sites)
    end_of: np.ndarray  # (P,) joint whose end site the point is (-1 for joint points)
    frame: np.ndarray  # (P,) joint whose frame holds the point (-1: world, the root)

    @property
    def n_points(self) -> int:
        return len(self.joint)


@lru_cache(maxsize=32)
def point_map(skeleton: Skeleton) -> PointMap:
    keys: dict[tuple, int] = {}
    joint: list[int] = []
    end_of: list[int] = []
    frame: list[int] = []

    def add(key: tuple, j: int, e: int, f: int) -> int:
        if key not in keys:
            keys[key] = len(joint)
            joint.append(j)
            end_of.append(e)
            frame.append(f)
        return keys[key]

    def joint_point(c: int) -> int:
        p = int(skeleton.parents[c])
        if p < 0:
            return add(("root",), c, -1, -1)
        off = skeleton.offsets[c]
        if np.linalg.norm(off) < ZERO:  # a zero offset sits on its parent, whatever rotates
            return joint_point(p)
        # same parent and offset: the same point in every pose
        return add(("off", p, tuple(np.round(off, 9))), c, -1, p)

    starts, tips = [], []
    for i in skeleton.link_indices:
        starts.append(joint_point(int(i)))
        t = skeleton.tip_index(int(i))
        tips.append(joint_point(t) if t is not None else add(("end", int(i)), -1, int(i), int(i)))
    root = joint_point(0)
    return PointMap(tuple(skeleton.links), np.array(starts, np.int64), np.array(tips, np.int64),
                    root, np.array(joint, np.int64), np.array(end_of, np.int64),
                    np.array(frame, np.int64))


def merged_view(pm: PointMap, segments: dict[str, np.ndarray], root: np.ndarray | None,
                weighting: str = "length") -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """One view: link -> (2, 2) segments and the root mark, with endpoints of the same
    point replaced by their weighted mean. The root mark weighs as much as the mean
    segment of its group (it has no length of its own)."""
    col = {n: c for c, n in enumerate(pm.links)}
    acc = np.zeros((pm.n_points, 2))
    wsum = np.zeros(pm.n_points)
    count = np.zeros(pm.n_points)
    for name, seg in segments.items():
        c = col.get(name)
        if c is None:
            continue
        w = float(np.linalg.norm(seg[1] - seg[0])) if weighting == "length" else 1.0
        w = max(w, 1e-6)  # a zero-length segment still counts, barely
        for p, pt in ((pm.start[c], seg[0]), (pm.tip[c], seg[1])):
            acc[p] += w * pt
            wsum[p] += w
            count[p] += 1
    if root is not None:
        p = pm.root
        w = wsum[p] / count[p] if count[p] else 1.0
        acc[p] += w * np.asarray(root, float)
        wsum[p] += w
    mean = acc / np.maximum(wsum, 1e-300)[:, None]
    out = {}
    for name, seg in segments.items():
        c = col.get(name)
        out[name] = np.array(seg, float) if c is None else \
            np.stack([mean[pm.start[c]], mean[pm.tip[c]]])
    return out, (None if root is None else mean[pm.root].copy())


def merge_key(skeleton: Skeleton, key: TraceKey, weighting: str = "length") -> TraceKey:
    """The keyframe with shared joints merged per view (unchanged if drawn unconnected)."""
    return merge_keys(skeleton, [key], weighting)[0]


def merge_keys(skeleton: Skeleton, keys: Sequence[TraceKey], weighting: str = "length"
               ) -> list[TraceKey]:
    """`merged_view` for every view of every connected keyframe in one vectorised pass:
    one row per (keyframe, view), the endpoints summed into their points by incidence
    matrices. Unconnected keyframes are returned as they are."""
    pm = point_map(skeleton)
    col = {n: c for c, n in enumerate(pm.links)}
    L, P = len(pm.links), pm.n_points
    rows: list[tuple[int, str]] = []  # (index in keys, view)
    for i, key in enumerate(keys):
        if key.connected:
            rows += [(i, v) for v in key.segments]
    if not rows:
        return list(keys)
    R = len(rows)
    seg = np.zeros((R, L, 2, 2))
    has = np.zeros((R, L), bool)
    root = np.zeros((R, 2))
    has_root = np.zeros(R, bool)
    for r, (i, v) in enumerate(rows):
        links = keys[i].segments[v]
        idx = [col[n] for n in links if n in col]
        if idx:
            seg[r, idx] = [links[n] for n in links if n in col]
            has[r, idx] = True
        mark = keys[i].root.get(v)
        if mark is not None:
            root[r], has_root[r] = mark, True
    if weighting == "length":
        w = np.maximum(np.linalg.norm(seg[:, :, 1] - seg[:, :, 0], axis=-1), 1e-6)
    else:
        w = np.ones((R, L))
    w = np.where(has, w, 0.0)  # a zero-length segment still counts, barely
    S = np.zeros((P, L))  # S[p, c]: link c starts at point p; T: ends there
    T = np.zeros((P, L))
    S[pm.start, np.arange(L)] = 1.0
    T[pm.tip, np.arange(L)] = 1.0
    acc = np.einsum("pc,rc,rcd->rpd", S, w, seg[:, :, 0]) + \
        np.einsum("pc,rc,rcd->rpd", T, w, seg[:, :, 1])
    wsum = w @ (S + T).T
    count = has.astype(float) @ (S + T).T
    p = pm.root  # the root mark weighs as much as the mean segment of its group
    wr = np.where(count[:, p] > 0, wsum[:, p] / np.maximum(count[:, p], 1.0), 1.0)
    wr = np.where(has_root, wr, 0.0)
    acc[:, p] += wr[:, None] * root
    wsum[:, p] += wr
    mean = acc / np.maximum(wsum, 1e-300)[..., None]
    merged = np.stack([mean[:, pm.start], mean[:, pm.tip]], axis=2)  # (R, L, 2, 2)
    merged.setflags(write=False)
    roots = mean[:, p].copy()
    roots.setflags(write=False)
    out = list(keys)
    segs: dict[int, dict[str, dict[str, np.ndarray]]] = {}
    marks: dict[int, dict[str, np.ndarray]] = {}
    for r, (i, v) in enumerate(rows):
        links = keys[i].segments[v]
        segs.setdefault(i, {})[v] = {n: merged[r, col[n]] if n in col else links[n]
                                     for n in links}
        if has_root[r]:
            marks.setdefault(i, {})[v] = roots[r]
    for i, views in segs.items():
        key = keys[i]
        mk = marks.get(i, {})
        for view, r in key.root.items():  # a root mark in a view with no segments stays
            mk.setdefault(view, r)
        out[i] = key.with_points(views, mk)
    return out


# --- node ------------------------------------------------------------------

WEIGHTINGS = ("length", "equal")


def _merge_key(ctx: object, key: int, inputs: dict, params: dict) -> dict:
    sk = inputs["skeleton"]
    tk = inputs["trace"]
    if tk is None:
        raise NodeError(f"no trace at keyframe {key}")
    if params["weighting"] not in WEIGHTINGS:
        raise NodeError(f"weighting must be one of {WEIGHTINGS}")
    return {"trace": merge_key(sk, tk, params["weighting"])}


def _merge_keys(ctx: object, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty keyframe in one vectorised merge."""
    trace = inputs["trace"]
    missing = [k for k in keys if trace.get(k) is None]
    if missing:
        raise NodeError(f"no trace at keyframe {missing[0]}")
    if params["weighting"] not in WEIGHTINGS:
        raise NodeError(f"weighting must be one of {WEIGHTINGS}")
    merged = merge_keys(inputs["skeleton"], [trace[k] for k in keys], params["weighting"])
    return {k: {"trace": m} for k, m in zip(keys, merged, strict=True)}


JOINT_MERGE = NodeType(
    name="rotoscope.joint_merge", category="rotoscope",
    doc="Connected stick figures: per view, the traced endpoints that are one joint (a "
        "link's start and its parent's tip, the root mark and the hips) are replaced by "
        "their mean weighted by segment length, before triangulation. Keyframes drawn "
        "as free segments (connected = false) pass unchanged.",
    inputs=(Input("trace", "trace", keyed=True), Input("skeleton", "skeleton")),
    outputs=(Output("trace", "trace"),),
    params=(Param("weighting", "choice", "length", choices=WEIGHTINGS,
                  doc="length: long segments pin short ones; equal: plain mean"),),
    keying=LOCAL, compute_key=_merge_key, compute_keys=_merge_keys, bypass={"trace": "trace"},
)


NODE_TYPES = [JOINT_MERGE]
