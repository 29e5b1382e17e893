"""Node `rotoscope.constrained_solve`, the one door to the constrained solver: the trace,
the rig, the skeleton and initial poses (the analytic solve) in, refined poses and a
report out (the fit itself: constrained_fit.py)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param, window
from nodes.anim.motion import Pose
from nodes.anim.skeleton import Skeleton
from nodes.anim.trace import TraceKey

from .constrained_fit import LOSSES, ConstrainedParams, constrained_solve, params_from
from .temporal import movement

TEMPORAL_WINDOW = 2  # keyframes each side the temporal pull sees in the node


def _key_inputs(inputs: dict) -> tuple[list[TraceKey], list[Pose]]:
    trace, poses = inputs["trace"], inputs["poses"]
    frames = sorted(f for f in trace if trace[f] is not None and poses.get(f) is not None)
    if not frames:
        raise NodeError("no keyframe has both a trace and an initial pose")
    return [trace[f] for f in frames], [poses[f] for f in frames]


def _solve_key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    from .triangulate import fitted_rig

    p = params_from(params)
    rig, _ = fitted_rig(ctx, inputs)  # checked against the trace's views, fitted to sizes
    if p.temporal <= 0:  # no neighbour matters: solve this keyframe alone
        inputs = dict(inputs, trace={key: inputs["trace"].get(key)},
                      poses={key: inputs["poses"].get(key)})
    keys, init = _key_inputs(inputs)
    if key not in {k.frame for k in keys}:
        raise NodeError(f"keyframe {key} needs both a trace and an initial pose")
    try:
        res = constrained_solve(inputs["skeleton"], rig, keys, init, p)
    except ValueError as exc:
        raise NodeError(str(exc)) from exc
    return {"poses": next(q for q in res.poses if q.frame == key)}


def _solve_keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: with the temporal pull off, and a scale that does not come from the keys
    solved together (given, or a metric rig), no keyframe's fit reads another's, so every
    dirty key is one row of one batch; otherwise each key is fitted in its window."""
    from nodegraph import NodeError

    from .triangulate import fitted_rig

    p = params_from(params)
    rig, _ = fitted_rig(ctx, inputs)
    if p.temporal > 0 or (rig.method == "orthogonal" and p.scale <= 0):
        return {k: _solve_key(ctx, k, dict(inputs, trace={w: inputs["trace"][w] for w in
                                                          ctx.window(k) if w in inputs["trace"]},
                                           poses={w: inputs["poses"][w] for w in ctx.window(k)
                                                  if w in inputs["poses"]}), params)
                for k in keys}
    trace, poses = inputs["trace"], inputs["poses"]
    bad = [k for k in keys if trace.get(k) is None or poses.get(k) is None]
    if bad:
        raise NodeError(f"keyframe {bad[0]} needs both a trace and an initial pose")
    try:
        res = constrained_solve(inputs["skeleton"], rig, [trace[k] for k in keys],
                                [poses[k] for k in keys], p)
    except ValueError as exc:
        raise NodeError(str(exc)) from exc
    return {q.frame: {"poses": q} for q in res.poses}


def _finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    from .triangulate import fitted_rig
    from .uncertainty import link_uncertainty

    sk, (rig, _) = inputs["skeleton"], fitted_rig(ctx, inputs)
    solved = keyed["poses"]
    frames = [f for f in sorted(solved) if inputs["trace"].get(f) is not None]
    keys = [inputs["trace"][f] for f in frames]
    poses = [solved[f] for f in frames]
    p = params_from(params)
    report: dict[str, Any] = {"method": "constrained", "loss": p.loss, "temporal": p.temporal,
                              "keyframes": len(frames)}
    if not frames:
        return {"report": report}
    init = [inputs["poses"][f] for f in frames]
    # residuals of the initial and the solved poses, in one batch (no iterations)
    start = constrained_solve(sk, rig, keys, init, ConstrainedParams(
        iterations=0, scale=p.scale)).rms_px
    fit = constrained_solve(sk, rig, keys, poses, ConstrainedParams(iterations=0, scale=p.scale))
    end = fit.rms_px
    # how far each keyframe's joints moved from the initial (analytic) pose, mm
    moved = movement(_points(sk, init), _points(sk, poses)) * 1000.0
    report.update(rms_px_start_mean=float(start.mean()), rms_px_mean=float(end.mean()),
                  noise_px=fit.noise_px,
                  moved_mm_max=float(moved[:, 1].max()))
    report["per_key"] = {f: {"rms_px_start": float(start[k]), "rms_px": float(end[k]),
                             "moved_mm_mean": float(moved[k, 0]),
                             "moved_mm_max": float(moved[k, 1])} for k, f in enumerate(frames)}
    if rig.metric:
        report["uncertainty"] = link_uncertainty(rig, sk, keys, poses).report()
    return {"report": report}


def _points(sk: Skeleton, poses: Sequence[Pose]) -> np.ndarray:
    from nodes.anim.motion import forward_kinematics

    j, t = forward_kinematics(sk, np.array([p.root for p in poses]),
                              np.array([p.quats for p in poses]), with_tips=True)
    return np.concatenate([j[:, sk.link_indices], t[:, sk.link_indices]], axis=1)


CONSTRAINED_SOLVE = NodeType(
    name="rotoscope.constrained_solve", category="rotoscope",
    doc="Skeleton-aware solve: per keyframe, fit the root and every joint rotation to "
        "the traced endpoints in all views (robust reprojection error in pixels, bone "
        "lengths fixed, hand-entered twists and hand-set joints held), starting from the "
        "analytic solve; optional light temporal pull on joint acceleration. Reports "
        "residuals, how far each keyframe moved and each link's direction uncertainty.",
    inputs=(Input("trace", "trace", keyed=True, doc="stick trace keyframes (pixels)"),
            Input("rig", "camera_rig", doc="the cameras the trace was drawn in"),
            Input("skeleton", "skeleton"),
            Input("poses", "poseset", keyed=True,
                  doc="initial poses: the analytic solve (after bounding-volume scale "
                      "for orthogonal rigs)")),
    outputs=(Output("poses", "poseset"), Output("report", "report", keyed=False)),
    params=(
        Param("loss", "choice", "huber", choices=LOSSES,
              doc="robust loss on each endpoint's pixel error"),
        Param("loss_px", "float", 5.0, min=0.1, max=100.0,
              doc="robust scale: endpoints further off count less, px"),
        Param("iterations", "int", 3, min=0, max=50),
        Param("scale", "float", 0.0, min=0.0, max=10000.0,
              doc="figure scale. Metric rigs: actor size / skeleton size (0 = 1). "
                  "Orthogonal rigs: px per metre (0 = estimated from the traced link "
                  "lengths of the keyframes solved together)"),
        Param("temporal", "float", 0.0, min=0.0, max=10.0, widget="slider",
              doc=f"weight of the joint-acceleration pull (0 = off; 1 is light); sees "
                  f"{TEMPORAL_WINDOW} keyframes each side"),
        Param("temporal_px", "float", 2.0, min=0.1, max=100.0,
              doc="robust scale of the pull: bigger accelerations count linearly, px"),
        Param("joint_prior", "float", 1.0, min=0.0, max=10.0,
              doc="with the temporal pull: weight of the prior on each joint's rotation "
                  "relative to its parent, learned from the keyframes solved together "
                  "(short links follow their parent where their traces are weak; 0 = off)"),
    ),
    keying=window(TEMPORAL_WINDOW), compute_key=_solve_key, compute_keys=_solve_keys,
    finish=_finish,
    meta=lambda ctx, inputs, params: {"poses": inputs["skeleton"]},
)


NODE_TYPES = [CONSTRAINED_SOLVE]
