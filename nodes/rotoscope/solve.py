"""Node `rotoscope.solve`: joint rotations from triangulated segments, keyframe by keyframe
(the solve itself: analytic_solve.py)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from nodegraph import Input, Keyed, KeyParts, NodeError, NodeType, Output, Param, window
from nodes.anim.skeleton import Skeleton

from .analytic_solve import (
    AIMS,
    CARRY_WINDOW,
    check_report,
    provenance_mix,
    solve_keys,
    solve_windowed,
)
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
    kept: dict = {}
    poses = solve_windowed(sk, segs, ctx.keys, keys, overrides, params["aim"], ctx.radius,
                           kept)
    # the check's inputs, by the pose object (only this evaluation's poses match): the
    # finish's check report takes them instead of making them again
    ctx.memo["check_rows"] = {k: (poses[k], *kept[k]) for k in keys if k in kept}
    return {k: {"poses": poses[k]} for k in keys}


def _solve_finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    changed = getattr(ctx, "changed", None)  # keys re-made since the last finish (None: all)
    report = _check_part(ctx, inputs["skeleton"], inputs["segments"], keyed["poses"], changed)
    report["method"] = "analytic"
    part, lines, all_rest = pose_gaps(inputs["skeleton"], keyed["poses"], CARRY_WINDOW,
                                      KeyParts.kept(ctx, "pose_gaps"), changed)
    if all_rest:
        segs = [s for s in inputs["segments"].values() if s is not None]
        raise NodeError(all_rest_message(inputs["skeleton"], segs))
    report.update(part)
    for line in lines:
        ctx.warn(line)
    return {"report": report}


def _check_part(ctx: Any, sk: Skeleton, segs: Mapping[int, Any], poses: Mapping[int, Any],
                changed: list[int] | None) -> dict[str, Any]:
    """`check_report` over every key from per-key parts kept between evaluations
    (`KeyParts`): an edit re-checks only the keys whose segments or pose changed."""
    made = ctx.memo.pop("check_rows", {}) if isinstance(getattr(ctx, "memo", None), dict) \
        else {}

    def make(frames: list[int]) -> list[Any]:
        have = [f for f in frames if segs.get(f) is not None]
        rows = {f: made[f][1:] for f in have if f in made and made[f][0] is poses[f]}
        per_key = check_report(sk, [segs[f] for f in have], [poses[f] for f in have],
                               rows)["per_key"] if have else {}
        out = []
        for f in frames:
            e = per_key.get(f)
            if e is None:
                out.append(None)
                continue
            vals = list(e["check_deg"].values())
            out.append((e, (math.fsum(vals), len(vals), max(vals, default=math.nan)),
                        provenance_mix(poses[f].provenance)[0], None))
        return out

    frames = poses.keys_sorted if isinstance(poses, Keyed) else sorted(poses)
    parts = KeyParts.kept(ctx, "check", 3).update(frames, changed, make)
    n = parts.total(1)
    counts: Counter[str] = Counter()
    for mix, times in parts.tallies().items():  # keys share a few provenance mixes
        for kind, c in mix:
            counts[kind] += c * times
    return {"keyframes": len(parts), "provenance": dict(counts),
            "check_deg_mean": parts.total(0) / n if n else None, "check_deg_max": parts.top(2),
            "per_key": parts.entries()}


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
    # window: a missing link's rotation comes from the keyframes before it (only those)
    keying=window(CARRY_WINDOW, ahead=0), compute_key=_solve_key, compute_keys=_solve_keys,
    finish=_solve_finish,
    meta=lambda ctx, inputs, params: {"poses": inputs["skeleton"]},
)


NODE_TYPES = [SOLVE]
