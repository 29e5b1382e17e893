"""Interpolate keyed poses into a clip (thesis §4.0: linear, cubic B-spline or Catmull-Rom).

Per channel (root translation and unwrapped Euler degrees) the keyframes are either the
control points of a cubic B-spline (the thesis's default: C², smooth, but it approximates:
it misses its control points, see fine_tune), the points a Catmull-Rom spline passes
through (sharp moves), or the corners of a polyline. Knots sit at the keyframe times, so
uneven keyframe spacing stays C²; the ends get mirrored phantom points and knots so the
curve starts and ends on the first and last key. Rotations may instead be interpolated on
the quaternion manifold (Slerp / scipy's C² RotationSpline) to compare: no Euler flips.

The node is `window(3)`: the samples of keyframe k's interval depend on keys k-3..k+3 only
(a cubic B-spline segment needs four control points and six knots), so editing one key of
fifty re-samples a handful of intervals.

Time: output frame i is the instant i / fps on the source clock (source frame f is at
f / source_fps); the clip starts at the first output instant at or after the first key.
With `source_fps` 0 the keys' rate is the linked footage's (`video`), so a take shot at
30 fps in a template made for 60 still plays at its own speed; `fps` 0 keeps that rate.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.interpolate import BSpline, CubicHermiteSpline
from scipy.spatial.transform import Rotation, RotationSpline, Slerp

from nodegraph import Context, Input, NodeError, NodeType, Output, Param, window
from nodes.anim import Clip, Pose, PoseSet, Skeleton, quats_to_euler, unwrap_degrees
from nodes.anim.timing import TimingCurve, footage_rate, identity_timing, same_rate

from . import window_splines

METHODS = ("bspline", "catmull_rom", "linear")
ROTATIONS = ("euler", "quaternion")
_EPS = 1e-9


# --- the spline maths ---------------------------------------------------------------------

def _extend(times: np.ndarray, j: int, side: str) -> float:
    """Knot j places beyond an end, mirrored about it (so the end key is hit exactly)."""
    K = len(times)
    if side == "left":
        t0, step = times[0], (times[1] - times[0]) if K > 1 else 1.0
        inside = times[j] if j < K else times[-1] + (j - K + 1) * step
        return 2 * t0 - inside
    tl, step = times[-1], (times[-1] - times[-2]) if K > 1 else 1.0
    inside = times[K - 1 - j] if j < K else times[0] - (j - K + 1) * step
    return 2 * tl - inside


def bspline_knots(times: np.ndarray) -> np.ndarray:
    """(K + 6,) knots: three mirrored ones each side of the keyframe times."""
    t = np.asarray(times, float)
    left = [_extend(t, j, "left") for j in (3, 2, 1)]
    right = [_extend(t, j, "right") for j in (1, 2, 3)]
    return np.concatenate([left, t, right])


def extension_matrix(K: int) -> np.ndarray:
    """(K + 2, K): control points = E @ keyed values, with the phantoms 2 P0 - P1 and
    2 P_last - P_last-1 (mirror images: the curve starts and ends on its end keys)."""
    return _extension(K).copy()


@functools.lru_cache(maxsize=64)
def _extension(K: int) -> np.ndarray:
    """`extension_matrix`, made once per size and read-only: the node's windows are a few
    keys long, so a long clip asks for the same handful of sizes once per key."""
    E = np.zeros((K + 2, K))
    E[1:-1] = np.eye(K)
    if K == 1:
        E[0, 0] = E[-1, 0] = 1.0
    else:
        E[0, 0], E[0, 1] = 2.0, -1.0
        E[-1, -1], E[-1, -2] = 2.0, -1.0
    E.setflags(write=False)
    return E


def bspline_of_keys(times: np.ndarray, values: np.ndarray) -> BSpline:
    """The approximating cubic B-spline with the keyed values as control points."""
    values = np.asarray(values, float)
    ctrl = np.ascontiguousarray(np.tensordot(_extension(len(times)), values, axes=(1, 0)))
    knots = bspline_knots(times)
    if len(knots) < 8 or not (np.diff(knots) > 0).all():
        return BSpline(knots, ctrl, 3, extrapolate=False)  # its checks name what is wrong
    # Rising knots and float64 C-order coefficients, K + 2 of them for K + 6 knots: what
    # the constructor's checks and conversions would accept as they are (it is a third
    # of a long clip's interpolation, one spline per key's window).
    return BSpline.construct_fast(knots, ctrl, 3, extrapolate=False)


def bspline_design(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), K): the B-spline's values at `at` as a linear map of the keyed values."""
    knots = bspline_knots(times)
    at = np.clip(np.asarray(at, float), times[0], times[-1])
    A = BSpline.design_matrix(at, knots, 3)  # sparse: four basis functions per row
    return np.asarray(A @ extension_matrix(len(times)))


def catmull_rom_of_keys(times: np.ndarray, values: np.ndarray) -> CubicHermiteSpline:
    """Catmull-Rom: Hermite with central-difference tangents (one-sided at the ends)."""
    t = np.asarray(times, float)
    v = np.asarray(values, float)
    m = np.empty_like(v)
    m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2]).reshape((-1,) + (1,) * (v.ndim - 1))
    m[0] = (v[1] - v[0]) / (t[1] - t[0])
    m[-1] = (v[-1] - v[-2]) / (t[-1] - t[-2])
    return CubicHermiteSpline(t, v, m, extrapolate=False)


def interpolate_values(times: np.ndarray, values: np.ndarray, at: np.ndarray,
                       method: str = "bspline") -> np.ndarray:
    """Values (K, C) keyed at `times` sampled at `at` (within the keys' span)."""
    times = np.asarray(times, float)
    values = np.asarray(values, float)
    at = np.clip(np.asarray(at, float), times[0], times[-1])
    if len(times) == 1:
        return np.repeat(values[:1], len(at), axis=0)
    if method == "bspline":
        return bspline_of_keys(times, values)(at)
    if method == "catmull_rom":
        return catmull_rom_of_keys(times, values)(at)
    if method == "linear":
        flat = values.reshape(len(times), -1)
        out = np.stack([np.interp(at, times, flat[:, c]) for c in range(flat.shape[1])], 1)
        return out.reshape((len(at),) + values.shape[1:])
    raise ValueError(f"unknown interpolation {method!r} (one of {', '.join(METHODS)})")


def interpolate_rotations(times: np.ndarray, quats: np.ndarray, at: np.ndarray,
                          method: str) -> np.ndarray:
    """(K, J, 4) keyed rotations -> (len(at), J, 4) on the quaternion manifold."""
    at = np.clip(np.asarray(at, float), times[0], times[-1])
    K, J = quats.shape[:2]
    if K == 1:
        return np.repeat(quats[:1], len(at), axis=0)
    out = np.empty((len(at), J, 4))
    for j in range(J):
        rots = Rotation.from_quat(quats[:, j])
        if method == "linear" or K < 3:
            out[:, j] = Slerp(times, rots)(at).as_quat()
        else:  # C² through the keys (scipy has no approximating rotation B-spline)
            out[:, j] = RotationSpline(times, rots)(at).as_quat()
    return out


# --- poses -> samples -----------------------------------------------------------------------

def pose_values(poses: PoseSet) -> np.ndarray:
    """(K, 3 + 3J): root position then every joint's unwrapped Euler channels."""
    K = len(poses)
    return np.concatenate([poses.roots(), poses.euler().reshape(K, -1)], axis=1)


def grid(t_lo: float, t_hi: float, fps: float, closed: bool) -> np.ndarray:
    """Output instants i / fps in [t_lo, t_hi) (or [t_lo, t_hi] when closed)."""
    i0 = int(np.ceil(t_lo * fps - _EPS))
    i1 = int(np.floor(t_hi * fps + _EPS)) if closed else int(np.ceil(t_hi * fps - _EPS)) - 1
    return np.arange(i0, i1 + 1) / fps


def clip_start(first_frame: int, source_fps: float, fps: float) -> float:
    """Source seconds of the clip's frame 0."""
    return float(np.ceil(first_frame / source_fps * fps - _EPS) / fps)


def sample_poses(poses: PoseSet, at: np.ndarray, method: str, rotation: str,
                 source_fps: float) -> np.ndarray:
    """(len(at), 3 + 3J) samples at source seconds `at`; Euler channels may be wrapped
    (quaternion mode) or offset by whole turns: assemble_clip unwraps them."""
    quats = poses.quats()
    return sample_arrays(poses.skeleton, poses.frames, poses.roots(), quats,
                         quats_to_euler(poses.skeleton, quats), at, method, rotation,
                         source_fps)


def sample_arrays(skeleton: Skeleton, frames: np.ndarray, roots: np.ndarray,
                  quats: np.ndarray, euler: np.ndarray, at: np.ndarray, method: str,
                  rotation: str, source_fps: float) -> np.ndarray:
    """`sample_poses` from the keys' arrays: frames (K,), roots (K, 3), quats (K, J, 4)
    and their wrapped Euler degrees (K, J, 3), so a batch converts every key once."""
    times = frames / source_fps
    if rotation == "euler":
        values = np.concatenate([roots, unwrap_degrees(euler).reshape(len(frames), -1)],
                                axis=1)
        return interpolate_values(times, values, at, method)
    if rotation != "quaternion":
        raise ValueError(f"unknown rotation mode {rotation!r} (one of {', '.join(ROTATIONS)})")
    root = interpolate_values(times, roots, at, method)
    q = interpolate_rotations(times, quats, at, method)
    eul = quats_to_euler(skeleton, q).reshape(len(at), -1)
    return np.concatenate([root, eul], axis=1)


def interval_grid(frames: np.ndarray, i: int, source_fps: float, fps: float) -> np.ndarray:
    """Source seconds of the output frames in keyframe frames[i]'s interval."""
    last = i == len(frames) - 1
    t_lo = frames[i] / source_fps
    t_hi = t_lo if last else frames[i + 1] / source_fps
    return grid(t_lo, t_hi, fps, closed=last)


def interval_samples(window_poses: Mapping[int, Pose], key: int, method: str, rotation: str,
                     source_fps: float, fps: float, skeleton: Skeleton | None = None
                     ) -> np.ndarray:
    """Samples of keyframe `key`'s interval [key, next key) from the poses around it."""
    ps = PoseSet(window_poses, skeleton)
    frames = ps.frames
    i = int(np.searchsorted(frames, key))
    return sample_poses(ps, interval_grid(frames, i, source_fps, fps), method, rotation,
                        source_fps)


BLOCK_KEYS = 2048  # keys sampled together: a batch's arrays are bounded by this, not the clip


def window_samples(skeleton: Skeleton, poses: Mapping[int, Pose], order: Sequence[int],
                   keys: Sequence[int], position: Callable[[int], int], radius: int,
                   method: str, rotation: str, source_fps: float, fps: float,
                   block: int = BLOCK_KEYS) -> dict[int, np.ndarray]:
    """`interval_samples` of each of `keys` from its window (`radius` keys each side in
    `order`), every needed key's Euler angles converted once per block of `block` keys;
    each window's spline is the per-key one, on the same numbers. Blocks bound the batch's
    arrays (windows, Euler angles, basis: ~7x the samples) by the block, not the clip
    (100,000 keys in one batch held ~2 GB at once); every value is still its own window's."""
    keys = sorted(keys, key=position)
    out: dict[int, np.ndarray] = {}
    for i in range(0, len(keys), max(1, block)):
        out.update(_block_samples(skeleton, poses, order, keys[i:i + block], position,
                                  radius, method, rotation, source_fps, fps))
    return out


def _block_samples(skeleton: Skeleton, poses: Mapping[int, Pose], order: Sequence[int],
                   keys: Sequence[int], position: Callable[[int], int], radius: int,
                   method: str, rotation: str, source_fps: float, fps: float
                   ) -> dict[int, np.ndarray]:
    """`window_samples` of one block of keys."""
    spans = {k: (max(0, position(k) - radius), min(len(order), position(k) + radius + 1))
             for k in keys}
    need = sorted({j for lo, hi in spans.values() for j in range(lo, hi)})
    row = {j: r for r, j in enumerate(need)}
    frames = np.array([order[j] for j in need], dtype=np.int64)
    roots = np.array([poses[order[j]].root for j in need]).reshape(-1, 3)
    quats = np.array([poses[order[j]].quats for j in need]).reshape(-1, len(skeleton), 4)
    euler = quats_to_euler(skeleton, quats)
    out = _interior_batch(spans, row, frames, roots, euler, radius, method, rotation,
                          source_fps, fps, len(order))
    for k in keys:
        if k in out:
            continue
        lo, hi = spans[k]
        a, b = row[lo], row[hi - 1] + 1  # a window is a run of consecutive keys
        at = interval_grid(frames[a:b], position(k) - lo, source_fps, fps)
        out[k] = sample_arrays(skeleton, frames[a:b], roots[a:b], quats[a:b], euler[a:b], at,
                               method, rotation, source_fps)
    return out


def _interior_batch(spans: Mapping[int, tuple[int, int]], row: Mapping[int, int],
                    frames: np.ndarray, roots: np.ndarray, euler: np.ndarray, radius: int,
                    method: str, rotation: str, source_fps: float, fps: float, n_keys: int
                    ) -> dict[int, np.ndarray]:
    """The keys whose window is whole (three keys each side), sampled all at once by
    `window_splines` (the B-spline of Euler channels only: the others stay per key)."""
    if method != "bspline" or rotation != "euler" or radius != window_splines.RADIUS:
        return {}
    inner = {k: row[lo + radius] for k, (lo, hi) in spans.items()
             if hi - lo == 2 * radius + 1}
    if not inner:
        return {}
    by_row = {r: k for k, r in inner.items()}
    got = window_splines.interior_samples(frames / source_fps, roots, euler,
                                          np.array(sorted(by_row)), fps)
    return {by_row[r]: v for r, v in got.items()}


def assemble_clip(chunks: Sequence[np.ndarray], skeleton: Skeleton, fps: float) -> Clip:
    """Concatenate interval samples into a clip, unwrapping the rotation channels."""
    data = np.concatenate([c.reshape(-1, 3 + 3 * len(skeleton)) for c in chunks], axis=0)
    if len(data) == 0:
        raise ValueError("no output frame falls within the keyframes (raise the frame rate)")
    ch = unwrap_degrees(data[:, 3:].reshape(len(data), len(skeleton), 3))
    return Clip(skeleton, float(fps), data[:, :3].copy(), ch)


def interpolate_poses(poses: PoseSet, method: str = "bspline", rotation: str = "euler",
                      source_fps: float = 30.0, fps: float = 30.0) -> Clip:
    """The whole clip in one go (same samples as the node's per-interval evaluation)."""
    frames = poses.frames
    at = grid(frames[0] / source_fps, frames[-1] / source_fps, fps, closed=True)
    return assemble_clip([sample_poses(poses, at, method, rotation, source_fps)],
                         poses.skeleton, fps)


def keys_timing(frames: np.ndarray, source_fps: float, fps: float, n_frames: int
                ) -> TimingCurve:
    """The identity clock of an interpolated clip, with its keyframes as knots."""
    start = clip_start(int(frames[0]), source_fps, fps)
    keys = frames / source_fps - start
    return identity_timing(keys, max(n_frames, 2), fps, [int(f) for f in frames], source_fps,
                           start * source_fps)


# --- node -----------------------------------------------------------------------------------

MIN_RATE = 0.01  # frames per second: a time-lapse's; slower is a typo


def resolve_rates(source_fps: float, fps: float, footage_fps: float) -> tuple[float, float]:
    """(keys' rate, output rate): 0 means the footage's rate for the keys and the keys'
    rate for the output. ValueError when a rate is left to footage that gives none."""
    src = float(source_fps) or float(footage_fps)
    if src <= 0:
        raise ValueError("source_fps is 0 (the footage's rate) but no footage with a frame "
                         "rate is linked to the video input: link the footage or set "
                         "source_fps")
    out = float(fps) or src
    for name, rate in (("source_fps", src), ("fps", out)):
        if rate < MIN_RATE:  # 1e-300 fps puts the keys ~1e300 s apart: times overflow
            raise ValueError(f"{name} {rate:g} is not a frame rate (at least {MIN_RATE:g})")
    return src, out


def rate_mismatch(source_fps: float, footage_fps: float) -> str | None:
    """A warning when an explicit keys' rate disagrees with the linked footage's."""
    if source_fps <= 0 or footage_fps <= 0:
        return None
    if same_rate(source_fps, footage_fps):
        return None
    return (f"source_fps is {source_fps:g} but the linked footage runs at {footage_fps:g} "
            f"fps: the clip plays {source_fps / footage_fps:.3g}x its real speed (set "
            "source_fps to 0 to take the footage's rate)")


MAX_RATE_RATIO = 10_000.0  # output frames per key frame: more is a typo, not a retime


def _rates(inputs: Mapping, params: Mapping) -> tuple[float, float]:
    if params["source_fps"] < 0 or params["fps"] < 0:
        raise NodeError("frame rates must be positive (or 0: from the footage)")
    try:
        src, out = resolve_rates(params["source_fps"], params["fps"],
                                 footage_rate(inputs.get("video")))
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    if out / src > MAX_RATE_RATIO:  # source_fps 1e-300 asked numpy for 1e302 frames
        raise NodeError(f"fps {out:g} over source_fps {src:g}: every frame of the keys "
                        f"would become {out / src:.3g} output frames (at most "
                        f"{MAX_RATE_RATIO:g}); check the two rates")
    return src, out


def _compute_key(ctx: Context, key: int, inputs: dict, params: dict) -> dict:
    src, out = _rates(inputs, params)
    win = inputs["poses"]
    skel = next(iter(win.values())).skeleton
    return {"samples": interval_samples(win, key, params["method"], params["rotation"],
                                        src, out, skel)}


def _compute_keys(ctx: Context, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty key's interval from its window, the keys' Euler angles
    converted once for the batch."""
    src, out = _rates(inputs, params)
    poses = inputs["poses"]
    skel = poses[keys[0]].skeleton
    samples = window_samples(skel, poses, ctx.keys, keys, ctx.position, ctx.radius,
                             params["method"], params["rotation"], src, out)
    return {k: {"samples": v} for k, v in samples.items()}


def _finish(ctx: Context, keyed: dict, inputs: dict, params: dict) -> dict:
    poses = inputs["poses"]
    if len(poses) == 0:
        raise NodeError("no keyframes to interpolate")
    if len(poses) == 1:  # the timing and fine-tune nodes after it then disagreed on length
        raise NodeError(f"one keyframe (frame {next(iter(poses))}) is a still, not motion: "
                        "in-betweening needs at least two keyframes; trace another")
    src, out = _rates(inputs, params)
    said = rate_mismatch(params["source_fps"], footage_rate(inputs.get("video")))
    if said:
        ctx.warn(said)
    skel = getattr(poses, "meta", None) or next(iter(poses.values())).skeleton
    samples = keyed["samples"]
    try:
        clip = assemble_clip([samples[k] for k in sorted(samples)], skel, out)
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    frames = np.array(sorted(poses), dtype=np.int64)
    timing = keys_timing(frames, src, out, clip.n_frames)
    return {"clip": clip, "timing": timing}


INTERPOLATE = NodeType(
    name="editing.interpolate",
    category="editing",
    doc="Keyed poses -> clip: cubic B-spline (default, C², approximates), Catmull-Rom "
        "(through the keys) or linear, per unwrapped Euler channel and root translation; "
        "optionally on the quaternion manifold (thesis §4.0).",
    inputs=(Input("poses", "poseset", doc="keyframes (source-frame indices)", keyed=True),
            Input("video", "video", optional=True,
                  doc="the footage the keyframes index: its rate when source_fps is 0")),
    outputs=(
        Output("samples", "clip_samples", doc="each keyframe interval's samples (internal)"),
        Output("clip", "clip", doc="the interpolated clip", keyed=False),
        Output("timing", "timing", doc="identity clock with the keyframes as knots",
               keyed=False),
    ),
    params=(
        Param("method", "choice", "bspline", choices=METHODS,
              doc="bspline: smooth, misses its keys; catmull_rom: through the keys; linear"),
        Param("rotation", "choice", "euler", choices=ROTATIONS,
              doc="interpolate Euler channels, or rotations as quaternions (no flips)"),
        Param("source_fps", "float", 30.0, min=0.0, max=240.0,
              doc="frame rate of the keys; 0 = the linked footage's"),
        Param("fps", "float", 30.0, min=0.0, max=240.0,
              doc="output frame rate; 0 = the keys' rate"),
    ),
    keying=window(3),
    compute_key=_compute_key,
    compute_keys=_compute_keys,
    finish=_finish,
)

NODE_TYPES = [INTERPOLATE]
PORT_TYPES = [("clip_samples", None)]
