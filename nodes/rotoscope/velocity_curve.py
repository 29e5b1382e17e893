"""Position for a single-view figure (thesis §4.0, §4.3): velocity and trajectory curves.

- Velocity curve from tracking arrows: at each keyframe the animator puts an arrow under
  the support foot. The planted foot does not move, so the body advanced by as much as
  the foot fell behind it: Δs(k→k+1) = rel_k − rel_k+1, with rel the foot's offset from
  the character's origin along the direction of travel. V(t) accumulates the Δs.
- Velocity curve from the poses themselves (Fig. 4.6): the same, with the support foot
  found as the one that stays lowest over the interval.
- Trajectory curve: marks of the character's position at uniform intervals (not every
  keyframe), interpolated to the keyframes.
- A floor line dragged to the lower foot gives the height of the root above the floor.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim import Pose, PoseSet, Skeleton
from nodes.anim.trace import TraceKey
from nodes.anim.velocity import (
    ARROWS,
    AXES3,
    DEFAULT_FEET,
    POSES,
    TRAJECTORY,
    Velocity,
    foot_indices,
    velocity_from_poses,
)

# --------------------------------------------------------------------------- feet


def velocity_from_arrows(frames: np.ndarray, arrow_u: np.ndarray, arrow_foot: list[str],
                         origin_u: np.ndarray, scale: float, u_sign: float, *,
                         poses: PoseSet | None = None, axis: str = "+z",
                         fps: float = 30.0) -> Velocity:
    """V(t) from tracking arrows under the support foot at each keyframe.

    arrow_u / origin_u: image u of the arrow and of the character's origin per keyframe
    (pixels); scale: metres per pixel; u_sign: +1 when image u runs with the travel.
    Over interval k→k+1 the foot of arrow k is the planted one. When arrow k+1 names
    another foot (the support changed hands), that planted foot's offset at k+1 is the
    new arrow's plus the two feet's separation in pose k+1, which needs the poses."""
    rel = (np.asarray(arrow_u, float) - np.asarray(origin_u, float)) * scale * u_sign
    swap_offsets = None
    if poses is not None:
        skel = poses.skeleton
        named = sorted({f for f in arrow_foot if f})
        fi = foot_indices(skel, tuple(named)) if named else []
        pos = poses.positions()
        d = np.array(AXES3[axis])
        swap_offsets = {n: pos[:, i] @ d for n, i in zip(named, fi, strict=True)}
        key_row = {int(f): r for r, f in enumerate(poses.frames)}
    steps = []
    for k in range(len(frames) - 1):
        a, b = arrow_foot[k], arrow_foot[k + 1]
        end = rel[k + 1]
        if a and b and a != b:
            if swap_offsets is None:
                raise ValueError(f"the arrows change support foot between frames {frames[k]} "
                                 f"and {frames[k + 1]} ({a} -> {b}): connect the poses so "
                                 "the feet's separation is known")
            r = key_row.get(int(frames[k + 1]))
            if r is None:
                raise ValueError(f"no pose at frame {frames[k + 1]} for the support change")
            end = end + swap_offsets[a][r] - swap_offsets[b][r]
        steps.append(rel[k] - end)
    dist = np.concatenate([[0.0], np.cumsum(steps)])
    return Velocity(np.asarray(frames), dist, fps, None, tuple(arrow_foot[:-1]), ARROWS)


def trajectory_positions(mark_frames: np.ndarray, marks: np.ndarray,
                         frames: np.ndarray) -> np.ndarray:
    """Interpolate trajectory marks (M, 2) pixels at their frames to `frames`: (K, 2)."""
    mark_frames = np.asarray(mark_frames, float)
    order = np.argsort(mark_frames)
    k = min(3, len(order) - 1)
    if k < 1:
        raise ValueError("a trajectory curve needs at least two marks")
    spline = make_interp_spline(mark_frames[order], np.asarray(marks, float)[order], k=k)
    return spline(np.asarray(frames, float))


def velocity_from_trajectory(frames: np.ndarray, mark_frames: np.ndarray, marks: np.ndarray,
                             scale: float, u_sign: float, floor_v: float = -1.0,
                             fps: float = 30.0) -> Velocity:
    pts = trajectory_positions(mark_frames, marks, frames)
    dist = (pts[:, 0] - pts[0, 0]) * scale * u_sign
    height = (floor_v - pts[:, 1]) * scale if floor_v >= 0 else None
    return Velocity(np.asarray(frames), dist, fps, height, (), TRAJECTORY)


def floor_heights(root_v: np.ndarray, floor_v: float, scale: float) -> np.ndarray:
    """Root height above a floor line at image row floor_v (v grows downward)."""
    return (floor_v - np.asarray(root_v, float)) * scale


def place_roots(poses: PoseSet, velocity: Velocity, axis: str = "+z") -> dict[int, Pose]:
    """Poses moved so the root travels V(t) along the axis and sits at its floor height."""
    d = np.array(AXES3[axis])
    heights = velocity.height_at(poses.frames)
    dist = velocity.distance_at(poses.frames)
    out = {}
    for n, (k, p) in enumerate(poses.items()):
        root = p.root - (p.root @ d) * d + dist[n] * d
        if heights is not None:
            root[1] = heights[n]
        out[k] = Pose(p.skeleton, p.frame, root, p.quats, p.provenance)
    return out


# --------------------------------------------------------------------------- node
def _frame_dict(value: Any, what: str) -> dict[int, Any]:
    if value in (None, "", {}):
        return {}
    if not isinstance(value, Mapping):
        raise NodeError(f"{what} must be an object {{frame: ...}}, got {type(value).__name__}")
    try:
        return {int(k): v for k, v in value.items()}
    except ValueError:
        raise NodeError(f"{what}: keys must be frame numbers, got {sorted(value)}") from None


def _u_sign(view: str, axis: str) -> float:
    from nodes.rotoscope.single_view import view_plane

    sign = float(view_plane(view).e_u @ np.array(AXES3[axis]))
    if abs(sign) < 0.5:
        raise NodeError(f"view {view!r} does not show travel along {axis}")
    return sign


def _scale_and_view(trace: Mapping[int, TraceKey] | None, frames: np.ndarray,
                    poses: PoseSet, params: dict) -> tuple[float, str]:
    from nodes.rotoscope.single_view import pixel_scale

    view = params["view"]
    if trace is not None and not view:
        first = trace[int(frames[0])] if int(frames[0]) in trace else next(iter(trace.values()))
        view = next(iter(first.segments), "")
    view = view or "side"
    scale = float(params["metres_per_pixel"])
    if scale <= 0:
        if trace is None:
            raise NodeError("set metres_per_pixel, or connect the trace to scale by the figure")
        scale = float(np.median([pixel_scale(trace[int(f)], view, poses.skeleton)
                                 for f in frames if int(f) in trace]))
    return scale, view


def _origins(trace: Mapping[int, TraceKey] | None, frames: np.ndarray, view: str,
             params: dict) -> np.ndarray:
    """The character's origin (u, v) per keyframe: its root mark, else the image centre."""
    w, h = (float(v) for v in params["image_size"])
    out = np.tile([w / 2.0, h / 2.0], (len(frames), 1))
    if trace is not None:
        for n, f in enumerate(frames):
            mark = trace[int(f)].root.get(view) if int(f) in trace else None
            if mark is not None:
                out[n] = mark
    return out


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    keyed = inputs["poses"]
    poses = keyed if isinstance(keyed, PoseSet) else PoseSet(
        keyed, getattr(keyed, "meta", None) if isinstance(getattr(keyed, "meta", None),
                                                          Skeleton) else None)
    trace = inputs.get("trace")
    frames = poses.frames
    axis, fps, method = params["axis"], float(params["fps"]), params["method"]
    floor_v = float(params["floor_v"])
    feet = tuple(f.strip() for f in params["feet"].split(",") if f.strip()) or DEFAULT_FEET
    try:
        if method == POSES:
            vel = velocity_from_poses(poses, axis=axis, fps=fps, feet=feet)
        else:
            scale, view = _scale_and_view(trace, frames, poses, params)
            sign = _u_sign(view, axis)
            origins = _origins(trace, frames, view, params)
            if method == ARROWS:
                arrows = _frame_dict(params["arrows"], "arrows")
                lost = [int(f) for f in frames if int(f) not in arrows]
                if lost:
                    raise NodeError(f"no tracking arrow at keyframe(s) {lost}")
                ent = [arrows[int(f)] for f in frames]
                u = np.array([e[0] if isinstance(e, list | tuple) else e for e in ent], float)
                foot = [str(e[1]) if isinstance(e, list | tuple) and len(e) > 1 else ""
                        for e in ent]
                vel = velocity_from_arrows(frames, u, foot, origins[:, 0], scale, sign,
                                           poses=poses, axis=axis, fps=fps)
                if floor_v >= 0:
                    vel = _with_height(vel, floor_heights(origins[:, 1], floor_v, scale))
            else:
                marks = _frame_dict(params["marks"], "marks")
                if len(marks) < 2:
                    raise NodeError("a trajectory curve needs at least two marks")
                mf = np.array(sorted(marks), float)
                mp = np.array([marks[int(f)] for f in mf], float)
                vel = velocity_from_trajectory(frames, mf, mp, scale, sign, floor_v, fps)
        if vel.height is None:  # no floor line: the lower foot of each pose is on the floor
            vel = _with_height(vel, velocity_from_poses(poses, axis=axis, feet=feet).height)
    except ValueError as e:
        raise NodeError(str(e)) from None
    placed = place_roots(poses, vel, axis)
    from nodegraph import Keyed

    return {"velocity": vel, "poses": Keyed(placed, poses.skeleton),
            "report": {"method": method, "distance": vel.stride,
                       "mean_speed": vel.stride / max(vel.times[-1], 1e-9),
                       "support": list(vel.support)}}


def _with_height(vel: Velocity, height: np.ndarray | None) -> Velocity:
    return Velocity(vel.frames, vel.distance, vel.fps, height, vel.support, vel.source)


VELOCITY_CURVE = NodeType(
    name="rotoscope.velocity_curve",
    category="rotoscope",
    doc="Position a single-view figure: V(t) from tracking arrows under the support foot, "
        "from the poses themselves (support foot fixed), or a trajectory curve of marks; a "
        "floor line gives the height (thesis §4.0, §4.3).",
    inputs=(Input("poses", "poseset", doc="solved keyframe poses"),
            Input("trace", "trace", optional=True,
                  doc="the trace: root marks and the image scale for arrows and marks")),
    outputs=(Output("velocity", "velocity", doc="V(t), distance travelled"),
             Output("poses", "poseset", doc="poses with the root placed along V(t)"),
             Output("report", "report")),
    params=(
        Param("method", "choice", POSES, choices=(POSES, ARROWS, TRAJECTORY)),
        Param("arrows", "json", {}, widget="arrows",
              doc='{frame: [u_pixel, "LeftFoot"]}: tracking arrow under the support foot'),
        Param("marks", "json", {}, widget="marks",
              doc="{frame: [u, v]}: trajectory marks at uniform intervals"),
        Param("floor_v", "float", -1.0, min=-1.0, max=100_000.0,
              doc="image row of the floor line (-1 = none)"),
        Param("axis", "choice", "+z", choices=tuple(AXES3), doc="direction of travel"),
        Param("view", "str", "", doc="view of the arrows/marks (default: the trace's)"),
        Param("metres_per_pixel", "float", 0.0, min=0.0,
              doc="image scale; 0 = from the traced figure"),
        Param("image_size", "vec2", [0.0, 0.0],
              doc="width, height: the image centre is the origin when a key has no root mark"),
        Param("fps", "float", 30.0, min=0.001, doc="frames per second of the source"),
        Param("feet", "str", "LeftFoot,RightFoot", doc="foot joints, comma-separated"),
    ),
    compute=_compute,
)

NODE_TYPES = [VELOCITY_CURVE]
