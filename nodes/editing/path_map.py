"""Path map (thesis §4.4): walk a gait cycle along an animator-drawn ground path.

The ground path Q(u) runs through control points [x, z] on the floor (a uniform cubic
B-spline, the thesis's default, or a Catmull-Rom spline through the points). The gait's
travelled distance V(t) is matched to the path's arclength s(u): either through a table
built by forward differencing (the thesis's numerical route, inverted by table lookup)
or through a chord-length reparameterisation (Guenter & Parent): a B-spline fitted to
dense samples of Q against their accumulated chord length, so that Q~(s) is evaluated
at an arclength directly. The cycle repeats as often as the path's length needs; each
cycle starts where the previous one's stride ended, so the planted foot lines up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip, quats_to_euler, unwrap_degrees
from nodes.anim.path import BSPLINE, CATMULL_ROM, CHORD, FORWARD, ArclengthMap, Path
from nodes.anim.velocity import Velocity, velocity_from_clip

# Travel directions a cycle may have in its own clip: name -> unit [x, z] on the floor.
AXES = {"+z": (0.0, 1.0), "-z": (0.0, -1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}


# --------------------------------------------------------------------------- mapping
@dataclass(frozen=True, eq=False)
class PathMapping:
    clip: Clip  # the cycled motion with its root on the path
    distance: np.ndarray  # (G,) arclength reached at each output frame
    cycle: np.ndarray  # (G,) cycle index
    phase: np.ndarray  # (G,) frame within the cycle clip
    heading: np.ndarray  # (G,) degrees of yaw about +Y (0 = facing +Z)
    stride: float  # metres per cycle on the path (after the stride scale)
    scale: float  # the stride scale used
    path_length: float


def cycle_travel(clip: Clip, velocity: Velocity | None, axis: str = "+z") -> np.ndarray:
    """V at every frame of the cycle clip, relative to its first frame (metres)."""
    if velocity is not None:
        first, last = float(velocity.frames[0]), float(velocity.frames[-1])
        # The clip spans the velocity curve's keyframes, first to last.
        src = np.linspace(first, last, clip.n_frames)
        v = velocity.distance_at(src)
    else:
        v = velocity_from_clip(clip, AXES[axis]).distance
    return v - v[0]


def limit_turn_rate(heading_deg: np.ndarray, max_step_deg: float) -> np.ndarray:
    """Follow the (unwrapped) target heading, turning at most max_step_deg per frame."""
    target = unwrap_degrees(np.asarray(heading_deg, dtype=np.float64))
    if max_step_deg <= 0 or target.size == 0:
        return target
    out = np.empty_like(target)
    out[0] = target[0]
    # A sequential clamp: each frame depends on the heading actually reached before it.
    for i in range(1, target.size):
        out[i] = out[i - 1] + np.clip(target[i] - out[i - 1], -max_step_deg, max_step_deg)
    return out


def map_to_path(clip: Clip, path: Path, velocity: Velocity | None = None, *,
                stride_scale: float = 1.0, fit_cycles: bool = False, method: str = CHORD,
                samples: int = 2048, max_turn_rate: float = 360.0, axis: str = "+z",
                keep_lateral: bool = True, closed_cycle: bool = True,
                arclength: ArclengthMap | None = None) -> PathMapping:
    """Cycle `clip` along `path` by arclength; see the module docstring.

    `closed_cycle`: the clip's last frame repeats its first pose one stride on, so a
    cycle lasts F-1 frames; otherwise F frames, with the last stride step extrapolated.
    `max_turn_rate` is in degrees per second (0 = no limit)."""
    if axis not in AXES:
        raise ValueError(f"axis must be one of {', '.join(AXES)}, got {axis!r}")
    if stride_scale <= 0:
        raise ValueError(f"stride scale must be positive, got {stride_scale}")
    F = clip.n_frames
    if F < 2:
        raise ValueError("a cycle clip needs at least 2 frames")
    travel = cycle_travel(clip, velocity, axis)
    period = F - 1 if closed_cycle else F
    stride = float(travel[-1] if closed_cycle else 2 * travel[-1] - travel[-2])
    if stride <= 1e-6:
        raise ValueError(f"the cycle does not travel (stride {stride:.4g} m): nothing to map")
    amap = arclength or ArclengthMap(path, method, samples)
    length = amap.length
    scale = float(stride_scale)
    if fit_cycles:  # the thesis's heuristic: a whole number of strides fills the path
        scale = length / (max(1, round(length / (stride * scale))) * stride)

    n_cycles = int(math.ceil(length / (stride * scale) - 1e-9)) + 1
    cycle = np.repeat(np.arange(n_cycles), period)
    phase = np.tile(np.arange(period), n_cycles)
    dist = scale * (cycle * stride + travel[phase])
    keep = dist <= length + 1e-9
    cycle, phase, dist = cycle[keep], phase[keep], dist[keep]

    pos, tan = amap.at(dist)
    target = np.degrees(np.arctan2(tan[:, 0], tan[:, 1]))  # yaw taking +Z onto the tangent
    heading = limit_turn_rate(target, max_turn_rate / clip.fps if max_turn_rate > 0 else 0.0)

    ax = np.array(AXES[axis])
    own_yaw = math.degrees(math.atan2(ax[0], ax[1]))  # the cycle's own travel heading
    yaw = np.radians(heading - own_yaw)
    root = clip.root[phase]
    left_of_axis = np.array([ax[1], -ax[0]])  # figure's left when travelling along ax
    lateral = clip.root[:, [0, 2]] @ left_of_axis
    lateral = (lateral - lateral[:period].mean())[phase] if keep_lateral else np.zeros(len(phase))
    left = np.stack([np.cos(np.radians(heading)), -np.sin(np.radians(heading))], axis=1)
    ground = pos + lateral[:, None] * left
    new_root = np.stack([ground[:, 0], root[:, 1], ground[:, 1]], axis=1)

    quats = clip.quats[phase].copy()
    turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    quats[:, 0] = (turn * Rotation.from_quat(quats[:, 0])).as_quat()  # the root joint turns
    channels = unwrap_degrees(quats_to_euler(clip.skeleton, quats))
    out = Clip(clip.skeleton, clip.fps, new_root, channels)
    return PathMapping(out, dist, cycle, phase, heading, stride * scale, scale, length)


# --------------------------------------------------------------------------- node
def path_from_params(params: dict, path_in: Path | None) -> Path:
    if path_in is not None:
        return path_in
    try:
        return Path.from_json(params["points"], params["kind"], bool(params["closed"]))
    except ValueError as e:
        raise NodeError(f"path: {e}") from None


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    clip = inputs["clip"]
    if clip is None:
        raise NodeError("path map needs a clip (one gait cycle)")
    path = path_from_params(params, inputs.get("path"))
    try:
        m = map_to_path(clip, path, inputs.get("velocity"),
                        stride_scale=float(params["stride_scale"]),
                        fit_cycles=bool(params["fit_cycles"]), method=params["method"],
                        samples=int(params["samples"]),
                        max_turn_rate=float(params["max_turn_rate"]), axis=params["axis"],
                        keep_lateral=bool(params["keep_lateral"]),
                        closed_cycle=bool(params["closed_cycle"]))
    except ValueError as e:
        raise NodeError(str(e)) from None
    if m.distance[-1] < m.path_length - m.stride:
        ctx.warn("the mapped motion ends more than a stride before the path's end")
    report = {"path_length": m.path_length, "stride": m.stride, "scale": m.scale,
              "cycles": int(m.cycle.max()) + 1, "frames": m.clip.n_frames,
              "reached": float(m.distance[-1])}
    return {"clip": m.clip, "path": path, "report": report}


PATH_MAP = NodeType(
    name="editing.path_map",
    category="editing",
    doc="Map a gait cycle's travelled distance V(t) onto a ground path by arclength, cycling "
        "the motion as the path needs, heading along the tangent (thesis §4.4).",
    inputs=(Input("clip", "clip", doc="one gait cycle (last frame repeats the first pose)"),
            Input("velocity", "velocity", optional=True,
                  doc="V(t) of the cycle; default: from the clip's root or support foot"),
            Input("path", "path", optional=True, doc="overrides the points param")),
    outputs=(Output("clip", "clip", doc="the motion walking the path"),
             Output("path", "path", doc="the path used"),
             Output("report", "report")),
    params=(
        Param("points", "json", [[0.0, 0.0], [0.0, 2.0], [1.0, 4.0], [3.0, 5.0]],
              widget="path", doc="ground path control points, a list of [x, z] metres"),
        Param("kind", "choice", BSPLINE, choices=(BSPLINE, CATMULL_ROM),
              doc="B-spline (approximating) or Catmull-Rom (through the points)"),
        Param("closed", "bool", False, doc="close the path into a loop"),
        Param("stride_scale", "float", 1.0, min=0.05, max=10.0, widget="drag",
              doc="multiplies the distance travelled per cycle"),
        Param("fit_cycles", "bool", False,
              doc="adjust the stride scale so a whole number of cycles fills the path"),
        Param("method", "choice", CHORD, choices=(CHORD, FORWARD),
              doc="arclength: chord-length reparameterisation or forward differencing"),
        Param("samples", "int", 2048, min=16, max=1_000_000, doc="arclength table size"),
        Param("max_turn_rate", "float", 360.0, min=0.0, max=3600.0,
              doc="degrees per second the heading may turn (0 = unlimited)"),
        Param("axis", "choice", "+z", choices=tuple(AXES),
              doc="the direction the cycle travels in its own clip"),
        Param("keep_lateral", "bool", True, doc="keep the root's side-to-side sway"),
        Param("closed_cycle", "bool", True,
              doc="the clip's last frame repeats the first pose one stride on"),
    ),
    compute=_compute,
    bypass={"clip": "clip"},
)

NODE_TYPES = [PATH_MAP]
