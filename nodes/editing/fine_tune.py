"""Fine-tune transitions (thesis §5.2): give quick moves their peaks back.

A cubic B-spline misses its control points, so a punch keyed at 85° peaks at ~50° and the
character "casually swings his arm". Here chosen control points are re-solved so that the
curve passes through the keyed values at chosen keyframes (or at every channel's "peaks":
the keys where it has a local extremum the plain spline misses by more than `min_loss`),
while every other control point stays put, so the rest of the curve keeps approximating.

The correction is linear in the control points, so it is applied as a B-spline of the
control-point *changes* added to the incoming clip, sampled at each output frame's source
time (through the timing curve: fine-tuning works before or after re-timing).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip, PoseSet, Skeleton
from nodes.anim.channels import channel_names, flat_channels, select_joints
from nodes.anim.timing import TimingCurve
from nodes.anim.trace import frame_numbers

from .interpolate import bspline_design, bspline_of_keys, pose_values

MODES = ("peaks", "keyframes", "all")
ROOT_SCALE = 0.01  # min_loss is in degrees; for root translation read it as centimetres


def peak_keys(values: np.ndarray, miss: np.ndarray, min_loss: float) -> np.ndarray:
    """Interior keys where a channel has a strict local extremum the spline misses."""
    v = np.asarray(values, float)
    if len(v) < 3:
        return np.zeros(0, dtype=int)
    ext = (v[1:-1] - v[:-2]) * (v[1:-1] - v[2:]) > 0
    idx = np.nonzero(ext)[0] + 1
    return idx[np.abs(miss[idx]) > min_loss]


def solve_controls(M: np.ndarray, values: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """Control points equal to `values` except at `chosen`, where they are solved so that
    the curve (M @ controls at the keys) passes through the keyed values exactly."""
    ctrl = np.array(values, float)
    if len(chosen) == 0:
        return ctrl
    rest = np.setdiff1d(np.arange(len(values)), chosen)
    rhs = values[chosen] - M[np.ix_(chosen, rest)] @ values[rest]
    ctrl[chosen] = np.linalg.solve(M[np.ix_(chosen, chosen)], rhs)
    return ctrl


@dataclass(frozen=True)
class FineTuneResult:
    clip: Clip
    controls: np.ndarray  # (K, C) re-solved control points
    values: np.ndarray  # (K, C) keyed values
    chosen: dict[int, np.ndarray]  # column -> chosen key indices
    report: dict


def fine_tune_clip(clip: Clip, poses: PoseSet, timing: TimingCurve, mode: str = "peaks",
                   keys: Sequence[int] = (), joints: str = "", include_root: bool = True,
                   min_loss: float = 0.5) -> FineTuneResult:
    """Re-solve control points so the B-spline passes through the keys chosen by `mode`."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r} (one of {', '.join(MODES)})")
    if clip.n_frames != timing.n_frames or abs(clip.fps - timing.fps) > 1e-9:
        raise ValueError(f"the timing curve ({timing.n_frames} frames at {timing.fps:g} fps) "
                         f"does not belong to this clip ({clip.n_frames} at {clip.fps:g})")
    frames = poses.frames
    times = frames / timing.source_fps
    V = pose_values(poses)
    M = bspline_design(times, times)
    miss = V - M @ V  # how far the plain spline passes from each key
    cols = _columns(poses.skeleton, joints, include_root)
    chosen = _choose(mode, frames, keys, V, miss, cols, min_loss)
    ctrl = V.copy()
    for group, cs in _group_by_choice(chosen).items():
        ctrl[:, cs] = solve_controls(M, V[:, cs], np.array(group, dtype=int))
    delta = ctrl - V
    src = timing.source_frames(np.arange(clip.n_frames) / clip.fps) / timing.source_fps
    D = bspline_of_keys(times, delta)(np.clip(src, times[0], times[-1]))
    J = len(poses.skeleton)
    out = clip.replace(root=clip.root + D[:, :3],
                       channels=clip.channels + D[:, 3:].reshape(-1, J, 3))
    report = _report(poses.skeleton, frames, V, M, ctrl, chosen, clip, out, mode)
    return FineTuneResult(out, ctrl, V, chosen, report)


def _columns(skeleton: Skeleton, joints: str, include_root: bool) -> list[int]:
    cols = list(range(3)) if include_root else []
    for j in select_joints(skeleton, joints):
        cols.extend(3 + 3 * j + a for a in range(3))
    return cols


def _choose(mode: str, frames: np.ndarray, keys: Sequence[int], V: np.ndarray,
            miss: np.ndarray, cols: list[int], min_loss: float) -> dict[int, np.ndarray]:
    K = len(frames)
    if mode == "all":
        return {c: np.arange(K) for c in cols}
    if mode == "keyframes":
        index = {int(f): i for i, f in enumerate(frames)}
        bad = [k for k in keys if int(k) not in index]
        if bad:
            raise ValueError(f"not keyframes: {bad} (keyframes: {frames.tolist()})")
        idx = np.array(sorted({index[int(k)] for k in keys}), dtype=int)
        return {c: idx for c in cols}
    out = {}
    for c in cols:
        tol = min_loss * (ROOT_SCALE if c < 3 else 1.0)
        idx = peak_keys(V[:, c], miss[:, c], tol)
        if len(idx):
            out[c] = idx
    return out


def _group_by_choice(chosen: Mapping[int, np.ndarray]) -> dict[tuple[int, ...], list[int]]:
    """Columns that re-solve the same keys share one factorisation."""
    groups: dict[tuple[int, ...], list[int]] = {}
    for c, idx in chosen.items():
        if len(idx):
            groups.setdefault(tuple(int(i) for i in idx), []).append(c)
    return groups


def _report(skeleton: Skeleton, frames: np.ndarray, V: np.ndarray, M: np.ndarray,
            ctrl: np.ndarray, chosen: Mapping[int, np.ndarray], before: Clip, after: Clip,
            mode: str) -> dict:
    """Per channel: how far the curve passed from its chosen keys, before and after, and
    its sampled range against the keyed range."""
    names = channel_names(skeleton)
    flat_b = flat_channels(before)
    flat_a = flat_channels(after)
    rows = []
    tot_b = tot_a = 0.0
    for c, idx in sorted(chosen.items()):
        if not len(idx):
            continue
        lost_b = float(np.max(np.abs(V[idx, c] - M[idx] @ V[:, c])))
        lost_a = float(np.max(np.abs(V[idx, c] - M[idx] @ ctrl[:, c])))
        tot_b += lost_b
        tot_a += lost_a
        rows.append({"channel": names[c], "keys": frames[idx].tolist(),
                     "lost_before": lost_b, "lost_after": lost_a,
                     "range_keyed": float(np.ptp(V[:, c])),
                     "range_before": float(np.ptp(flat_b[:, c])),
                     "range_after": float(np.ptp(flat_a[:, c]))})
    restored = 1.0 - tot_a / tot_b if tot_b > 0 else 1.0
    return {"mode": mode, "key_frames": frames.tolist(), "channels": rows, "restored": restored,
            "lost_before": tot_b, "lost_after": tot_a}


# --- node -----------------------------------------------------------------------------------

def _compute(ctx: Context, inputs: dict, params: dict) -> dict:
    poses_in = inputs["poses"]
    poses = PoseSet(poses_in, getattr(poses_in, "meta", None))
    if len(poses) == 0:
        raise NodeError("no keyframes")
    try:
        keys = frame_numbers(params["keys"] or [], "keys")
        res = fine_tune_clip(inputs["clip"], poses, inputs["timing"], params["at"],
                             keys, params["joints"],
                             params["include_root"], params["min_loss"])
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    files: list[str] = []
    if params["plot"]:
        from .curve_plots import plot_fine_tune

        with ctx.outputs() as written:
            plot_fine_tune(res, inputs["clip"], inputs["timing"],
                           written.temp(written.path(f"{ctx.node_id}_fine_tune", ".png")))
        files = written.files
    return {"clip": res.clip, "report": res.report, "files": files}


FINE_TUNE = NodeType(
    name="editing.fine_tune",
    category="editing",
    doc="Re-solve B-spline control points so the curve passes through the keyed values at "
        "chosen keyframes or at every channel's peaks, restoring quick moves (thesis §5.2).",
    inputs=(
        Input("clip", "clip", doc="the B-spline-interpolated clip (re-timed or not)"),
        Input("poses", "poseset", doc="the keyframes it was interpolated from"),
        Input("timing", "timing", doc="its clock: interpolate's or a timing curve's output"),
    ),
    outputs=(
        Output("clip", "clip"),
        Output("report", "report", doc="amplitude lost at the chosen keys, before/after"),
        Output("files", "files", doc="the PNG picture, when `plot` is on"),
    ),
    params=(
        Param("at", "choice", "peaks", choices=MODES,
              doc="peaks: each channel's local extrema; keyframes: the `keys` list; all"),
        Param("keys", "json", [], widget="text", doc="keyframes to pass through (at=keyframes)"),
        Param("joints", "str", "", doc="comma-separated joint names or globs; empty = all"),
        Param("include_root", "bool", True, doc="fine-tune the root translation too"),
        Param("min_loss", "float", 0.5, min=0.0, max=90.0,
              doc="peaks only: ignore peaks the spline misses by less (degrees; root: cm)"),
        Param("plot", "bool", False, doc="write a PNG of the restored peaks"),
    ),
    compute=_compute, writes_files=lambda p: p["plot"],
    bypass={"clip": "clip"},
)

NODE_TYPES = [FINE_TUNE]
