"""Node `rotoscope.solve`: joint rotations from triangulated segments, keyframe by keyframe
(the solve itself: analytic_solve.py)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from nodegraph import Input, Keyed, NodeError, NodeType, Output, Param, window
from nodegraph.hashing import value_hash
from nodes.anim.skeleton import Skeleton

from .analytic_solve import AIMS, CARRY_WINDOW, check_report, solve_keys, solve_windowed
from .solve_warnings import all_rest_message, pose_gaps


def _overrides(params: Mapping[str, Any]) -> dict[int, Mapping[str, Sequence[float]]]:
    raw = params["overrides"] or {}
    if not isinstance(raw, Mapping):
        raise NodeError("overrides must be {frame: {link: [x, y, z] degrees}}")
    try:
        return {int(f): dict(v) for f, v in raw.items()}
    except (TypeError, ValueError) as exc:
        raise NodeError(f"overrides must be {{frame: {{link: [x, y, z]}}}}: {exc}") from exc


def _solve_key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    sk = inputs["skeleton"]
    window = {k: s for k, s in inputs["segments"].items() if k <= key and s is not None}
    if key not in window:
        raise NodeError(f"no segments at keyframe {key}")
    poses = solve_keys(sk, list(window.values()), _checked_overrides(params, sk), params["aim"])
    return {"poses": next(p for p in poses if p.frame == key)}


def _checked_overrides(params: Mapping[str, Any], sk: Skeleton
                       ) -> dict[int, Mapping[str, Sequence[float]]]:
    overrides = _overrides(params)
    unknown = sorted({n for per in overrides.values() for n in per if n not in sk})
    if unknown:
        raise NodeError(f"overrides name unknown joints {unknown}")
    return overrides


def _solve_keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty key's analytic solve in two vectorised passes (see
    `solve_windowed`)."""
    sk, segs = inputs["skeleton"], inputs["segments"]
    missing = [k for k in keys if segs.get(k) is None]
    if missing:
        raise NodeError(f"no segments at keyframe {missing[0]}"
                        + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    overrides = _checked_overrides(params, sk)
    poses = solve_windowed(sk, segs, ctx.keys, keys, overrides, params["aim"], ctx.radius)
    return {k: {"poses": poses[k]} for k in keys}


def _solve_finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    segs = [s for s in inputs["segments"].values() if s is not None]
    report = _check_part(ctx, inputs["skeleton"], inputs["segments"], keyed["poses"])
    report["method"] = "analytic"
    part, lines, all_rest = pose_gaps(inputs["skeleton"], keyed["poses"], CARRY_WINDOW,
                                      ctx.memo.setdefault("pose_gaps", {}))
    if all_rest:
        raise NodeError(all_rest_message(inputs["skeleton"], segs))
    report.update(part)
    for line in lines:
        ctx.warn(line)
    return {"report": report}


def _check_part(ctx: Any, sk: Skeleton, segs: Mapping[int, Any], poses: Mapping[int, Any]
                ) -> dict[str, Any]:
    """`check_report` over every key, computed only for the keys whose segments or pose
    changed since the node's last evaluation (the rest from ctx.memo, checked by hash),
    so a one-key edit does not redo the whole clip's report."""
    frames = [f for f in poses if segs.get(f) is not None]
    sig = {f: _key_hash(segs, f) + _key_hash(poses, f) for f in frames}
    old = ctx.memo.get("check", {})
    todo = [f for f in frames if old.get(f, (b"",))[0] != sig[f]]
    memo = {}
    if todo:
        part = check_report(sk, [segs[f] for f in todo], [poses[f] for f in todo])["per_key"]
        for f in todo:
            vals = list(part[f]["check_deg"].values())
            memo[f] = (sig[f], part[f], math.fsum(vals), len(vals), max(vals, default=None),
                       tuple(Counter(poses[f].provenance.values()).items()))
    memo = {f: memo.get(f) or old[f] for f in frames}
    ctx.memo["check"] = memo
    # whole-clip sums in C-level passes over the kept parts (same order as a fresh run);
    # keys share a few provenance mixes, so those are counted once each, then expanded
    entries = memo.values()
    total, n = sum(e[2] for e in entries), sum(e[3] for e in entries)
    top = max((e[4] for e in entries if e[4] is not None), default=None)
    counts: Counter[str] = Counter()
    for mix, times in Counter(e[5] for e in entries).items():
        for kind, c in mix:
            counts[kind] += c * times
    return {"keyframes": len(frames), "provenance": dict(counts),
            "check_deg_mean": total / n if n else None, "check_deg_max": top,
            "per_key": {f: e[1] for f, e in memo.items()}}


def _key_hash(values: Mapping[int, Any], key: int) -> bytes:
    return values.key_hash(key) if isinstance(values, Keyed) else value_hash(values[key])


SOLVE = NodeType(
    name="rotoscope.solve", category="rotoscope",
    doc="Joint rotations from 3D segments: exact shortest-arc swing onto each traced "
        "link plus its twist (hand-entered, else the link's default); missing links "
        f"keep the previous keyframe's rotation (up to {CARRY_WINDOW} keyframes back); "
        "reports the thesis's check angle per link. To fit the traced pixels with bone "
        "lengths fixed, feed these poses to rotoscope.constrained_solve.",
    inputs=(Input("segments", "segments3d", keyed=True),
            Input("skeleton", "skeleton")),
    outputs=(Output("poses", "poseset"), Output("report", "report", keyed=False)),
    params=(
        Param("aim", "choice", "tip", choices=AIMS,
              doc="segment: onto each traced segment (thesis); tip: from the solved joint "
                  "to the traced tip (metric data; errors do not pile up down chains)"),
        Param("overrides", "json", {}, widget="multiline",
              doc="{frame: {link: [x, y, z]}} Euler offsets (deg, the joint's order) "
                  "rotating the solved limb about its parent's axes"),
    ),
    # window: a missing link's rotation comes from the keyframes before it
    keying=window(CARRY_WINDOW), compute_key=_solve_key, compute_keys=_solve_keys,
    finish=_solve_finish,
    meta=lambda ctx, inputs, params: {"poses": inputs["skeleton"]},
)


NODE_TYPES = [SOLVE]
