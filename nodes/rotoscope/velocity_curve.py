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
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator, make_interp_spline

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip, Pose, PoseSet, Skeleton, forward_kinematics
from nodes.anim.trace import TraceKey

ARROWS, POSES, TRAJECTORY = "arrows", "poses", "trajectory"
AXES3 = {"+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0),
         "-x": (-1.0, 0.0, 0.0)}
DEFAULT_FEET = ("LeftFoot", "RightFoot")


@dataclass(frozen=True, eq=False)
class Velocity:
    """V(t): distance travelled (metres) at source frames, with the root's floor height."""

    frames: np.ndarray  # (K,) source frames, increasing
    distance: np.ndarray  # (K,) accumulated distance, V(frames[0]) = 0
    fps: float = 30.0
    height: np.ndarray | None = None  # (K,) root height above the floor
    support: tuple[str, ...] = ()  # support foot of each interval (K-1), "" when unknown
    source: str = POSES

    def __post_init__(self) -> None:
        f = np.asarray(self.frames, dtype=np.float64).ravel()
        d = np.asarray(self.distance, dtype=np.float64).ravel()
        if f.size < 2 or f.shape != d.shape:
            raise ValueError(f"a velocity curve needs >= 2 matching frames and distances, "
                             f"got {f.shape} and {d.shape}")
        if np.any(np.diff(f) <= 0):
            raise ValueError("velocity curve frames must increase")
        object.__setattr__(self, "frames", f)
        object.__setattr__(self, "distance", d)
        if self.height is not None:
            object.__setattr__(self, "height", np.asarray(self.height, float).ravel())

    @property
    def times(self) -> np.ndarray:
        return (self.frames - self.frames[0]) / self.fps

    @property
    def stride(self) -> float:
        """Distance covered from the first keyframe to the last."""
        return float(self.distance[-1] - self.distance[0])

    @cached_property
    def _curve(self) -> PchipInterpolator:
        # Monotone cubic: a forward-only walk never appears to step back between keys.
        return PchipInterpolator(self.frames, self.distance, extrapolate=True)

    def distance_at(self, frames: np.ndarray | float) -> np.ndarray:
        return self._curve(np.asarray(frames, dtype=np.float64))

    def speed_at(self, frames: np.ndarray | float) -> np.ndarray:
        """dV/dt in metres per second."""
        return self._curve(np.asarray(frames, dtype=np.float64), nu=1) * self.fps

    def height_at(self, frames: np.ndarray | float) -> np.ndarray | None:
        if self.height is None:
            return None
        return PchipInterpolator(self.frames, self.height)(np.asarray(frames, float))

    def content_key(self) -> bytes:
        h = b"" if self.height is None else self.height.tobytes()
        return (self.frames.tobytes() + self.distance.tobytes() + h
                + repr((self.fps, self.support, self.source)).encode())


# --------------------------------------------------------------------------- feet
def foot_indices(skeleton: Skeleton, feet: tuple[str, ...] = DEFAULT_FEET) -> list[int]:
    missing = [f for f in feet if f not in skeleton]
    if missing:
        raise ValueError(f"skeleton {skeleton.name!r} has no foot joint(s) {', '.join(missing)}")
    return [skeleton.index(f) for f in feet]


def foot_contact(skeleton: Skeleton, pos: np.ndarray, tips: np.ndarray,
                 feet: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Ground points (F, nf, 3) (the ankles) and contact heights (F, nf).

    A foot touches down with its heel (the ankle dropped by the foot's rest height) or
    its toe (the link's tip), whichever is lower."""
    drop = np.array([abs(min(0.0, float(skeleton.tip_offsets[i][1]))) for i in feet])
    ankles = pos[:, feet]
    heel = ankles[..., 1] - drop
    toe = tips[:, feet, 1]
    return ankles, np.minimum(heel, toe)


def travel_from_feet(root: np.ndarray, feet_pos: np.ndarray, feet_h: np.ndarray,
                     direction: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """V at each sample with the support foot fixed (thesis Fig. 4.6).

    root (K, 3), feet_pos (K, nf, 3), feet_h (K, nf), direction (3,). For each interval
    the support foot is the one whose higher end stays lowest; the body advanced by as
    much as that foot fell behind it."""
    rel = np.einsum("kfi,i->kf", feet_pos - root[:, None, :], direction)
    worst = np.maximum(feet_h[:-1], feet_h[1:])  # (K-1, nf)
    support = np.argmin(worst, axis=1)
    idx = np.arange(len(support))
    step = rel[idx, support] - rel[idx + 1, support]
    return np.concatenate([[0.0], np.cumsum(step)]), support.tolist()


def _fk(skeleton: Skeleton, root: np.ndarray, quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return forward_kinematics(skeleton, root, quats, with_tips=True)  # type: ignore[return-value]


def velocity_from_poses(poses: PoseSet, *, axis: str = "+z", fps: float = 30.0,
                        feet: tuple[str, ...] = DEFAULT_FEET) -> Velocity:
    """V(t) from the keyframe poses, support foot fixed; heights put the lower foot on
    the floor."""
    skel = poses.skeleton
    fi = foot_indices(skel, feet)
    pos, tips = _fk(skel, poses.roots(), poses.quats())
    ankles, h = foot_contact(skel, pos, tips, fi)
    dist, sup = travel_from_feet(pos[:, 0], ankles, h, np.array(AXES3[axis]))
    height = pos[:, 0, 1] - h.min(axis=1)
    return Velocity(poses.frames, dist, fps, height, tuple(feet[i] for i in sup), POSES)


def velocity_from_clip(clip: Clip, direction2: tuple[float, float] = (0.0, 1.0),
                       feet: tuple[str, ...] = DEFAULT_FEET) -> Velocity:
    """V at every frame of a clip: its root's travel when the root moves, else (a cycle
    animated in place) the support-foot method."""
    d3 = np.array([direction2[0], 0.0, direction2[1]])
    along = clip.root @ d3
    if abs(along[-1] - along[0]) > 1e-3:
        return Velocity(np.arange(clip.n_frames), along - along[0], clip.fps, source="root")
    skel = clip.skeleton
    fi = foot_indices(skel, feet)
    pos, tips = _fk(skel, clip.root, clip.quats)
    ankles, h = foot_contact(skel, pos, tips, fi)
    dist, sup = travel_from_feet(pos[:, 0], ankles, h, d3)
    return Velocity(np.arange(clip.n_frames), dist, clip.fps, None,
                    tuple(feet[i] for i in sup), POSES)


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
        Param("floor_v", "float", -1.0, doc="image row of the floor line (-1 = none)"),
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
