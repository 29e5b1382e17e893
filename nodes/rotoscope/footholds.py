"""Footholds — node `rotoscope.footholds` (thesis ch. 3).

At each keyframe the support foot is the lowest one (its lowest point: the foot link's
joint or tip); when the feet are within `tolerance` of the same height, the slower one
(least moved since the previous keyframe) supports. Sliding is the horizontal (XZ)
movement of the support foot between consecutive keyframes on which the same foot
supports, measured at its pivot — whichever of heel (joint) and toe (tip) moved least, so
a foot rolling from heel to toe does not count as sliding. The fix moves the root
horizontally so the support foot stays planted until its transfer phase (the keyframe
where the other foot takes over); the correction accumulates, so the figure never jumps
at a transfer.

Needs the whole sequence, so the node is not keyed per keyframe (it is cheap).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from nodegraph import Input, Keyed, NodeError, NodeType, Output, Param
from nodes.anim.motion import Pose, forward_kinematics
from nodes.anim.skeleton import Skeleton

HORIZONTAL = np.array([1.0, 0.0, 1.0])


def default_feet(skeleton: Skeleton) -> list[str]:
    """Per side (sign of rest x), the end-site link whose rest tip is lowest."""
    idx = [i for i in skeleton.link_indices if skeleton.joints[i].end_site is not None]
    tips = skeleton.rest_tips
    feet = []
    for side in (1.0, -1.0):
        cands = [i for i in idx if np.sign(tips[i, 0]) == side]
        if cands:
            feet.append(skeleton.names[min(cands, key=lambda i: tips[i, 1])])
    return feet


def foot_points(skeleton: Skeleton, roots: np.ndarray, quats: np.ndarray,
                feet: Sequence[str]) -> np.ndarray:
    """(K, F, 2, 3) per keyframe and foot: the foot link's joint (heel/ankle) and tip (toe)."""
    idx = [skeleton.index(f) for f in feet]
    joints, tips = forward_kinematics(skeleton, roots, quats, with_tips=True, only=idx)
    return np.stack([joints[:, idx], tips[:, idx]], axis=2)


def support_feet(points: np.ndarray, tolerance: float) -> np.ndarray:
    """(K, F, 2, 3) foot points -> (K,) index of the support foot (lowest, then slowest)."""
    K = points.shape[0]
    h = points[..., 1].min(axis=2)
    speed = np.zeros(h.shape)
    speed[1:] = _steps(points)[1:].min(axis=2)
    near = h <= h.min(axis=1, keepdims=True) + tolerance
    return np.argmin(np.where(near, speed, np.inf), axis=1) if K else np.zeros(0, int)


def _steps(points: np.ndarray) -> np.ndarray:
    """(K, F, 2) horizontal movement of each foot point since the previous keyframe."""
    out = np.zeros(points.shape[:3])
    out[1:] = np.linalg.norm((points[1:] - points[:-1]) * HORIZONTAL, axis=-1)
    return out


def _pivots(points: np.ndarray, support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per keyframe the support foot's pivot (the point of heel/toe that moved least: a
    rolling foot pivots on one of them) and its slide; slide 0 at a transfer."""
    K = points.shape[0]
    steps = _steps(points)[np.arange(K), support]  # (K, 2)
    pivot = np.argmin(steps, axis=1)
    slide = steps[np.arange(K), pivot]
    same = np.r_[False, support[1:] == support[:-1]] if K else np.zeros(0, bool)
    return pivot, np.where(same, slide, 0.0)


def slides(points: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(K,) horizontal slide of the support foot since the previous keyframe (0 at a
    transfer or the first keyframe), world units."""
    return _pivots(points, support)[1]


def plant_offsets(points: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(K, 3) horizontal root corrections that keep each support foot's pivot where it was."""
    K = points.shape[0]
    pivot, _ = _pivots(points, support)
    if K < 2:
        return np.zeros((K, 3))
    k, f, p = np.arange(1, K), support[1:], pivot[1:]
    step = (points[k, f, p] - points[k - 1, f, p]) * HORIZONTAL
    same = (support[:-1] == f)[:, None]  # same support: undo its pivot's horizontal motion
    # the running sum from a zero row, as a loop of acc = acc - step would make it (0 - x
    # is 0 + -x; a transfer adds +0, which leaves a sum that is never -0 unchanged)
    return np.cumsum(np.concatenate([np.zeros((1, 3)), np.where(same, -step, 0.0)]), axis=0)


def fix_footholds(poses: Mapping[int, Pose], feet: Sequence[str] | None = None,
                  tolerance: float = 0.02) -> tuple[dict[int, Pose], dict[str, Any]]:
    """Detect and remove support-foot sliding; returns fixed poses and a report."""
    frames = sorted(poses)
    if not frames:
        return {}, {"keyframes": 0}
    sk = poses[frames[0]].skeleton
    feet = list(feet) if feet else default_feet(sk)
    roots = np.array([poses[f].root for f in frames])
    quats = np.array([poses[f].quats for f in frames])
    pts = foot_points(sk, roots, quats, feet)
    support = support_feet(pts, tolerance)
    before = slides(pts, support)
    new_roots = roots + plant_offsets(pts, support)
    after = slides(foot_points(sk, new_roots, quats, feet), support)
    fixed = {f: Pose(sk, f, new_roots[k], poses[f].quats, dict(poses[f].provenance))
             for k, f in enumerate(frames)}
    report = {"feet": feet, "keyframes": len(frames),
              "slide_before_total": float(before.sum()), "slide_after_total": float(after.sum()),
              "per_key": {int(f): {"support": feet[support[k]], "slide_before": float(before[k]),
                                   "slide_after": float(after[k])}
                          for k, f in enumerate(frames)}}
    return fixed, report


# --- node ------------------------------------------------------------------

def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    poses = inputs["poses"]
    feet = [f.strip() for f in params["feet"].split(",") if f.strip()]
    if poses:
        sk = next(iter(poses.values())).skeleton
        unknown = [f for f in feet if f not in sk]
        if unknown:
            raise NodeError(f"unknown foot joints {unknown}; skeleton has {sk.names}")
    fixed, report = fix_footholds(poses, feet or None, params["tolerance"])
    if not params["fix"]:
        fixed = dict(poses)
    return {"poses": Keyed(fixed, meta=getattr(poses, "meta", None)), "report": report}


FOOTHOLDS = NodeType(
    name="rotoscope.footholds", category="rotoscope",
    doc="Find the support foot at each keyframe, measure its sliding and move the root "
        "so it stays planted until the transfer.",
    inputs=(Input("poses", "poseset", keyed=True),),
    outputs=(Output("poses", "poseset"), Output("report", "report")),
    params=(
        Param("feet", "str", "", doc="comma-separated foot links; empty = lowest end "
                                     "sites, one per side"),
        Param("tolerance", "float", 0.02, min=0.0, max=1.0,
              doc="feet within this height (m) count as equally low; the slower supports"),
        Param("fix", "bool", True, doc="move the root to remove the sliding"),
    ),
    compute=_compute,
    bypass={"poses": "poses"},
)


NODE_TYPES = [FOOTHOLDS]
