"""Outlying endpoints (a detector's misses, 30 px) must not pull the rest of the figure:
the constrained solve's redescending refit finds them, drops them and reports them."""

from __future__ import annotations

import numpy as np
from pose_errors import link_errors
from test_constrained_solve import analytic, load

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.trace import TraceKey
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.joint_merge import merge_keys


def with_outliers(keys: list[TraceKey], share: float, px: float, seed: int
                  ) -> tuple[list[TraceKey], int]:
    rng = np.random.default_rng(seed)
    out, moved = [], 0
    for k in keys:
        segs = {v: {n: s.copy() for n, s in ls.items()} for v, ls in k.segments.items()}
        for ls in segs.values():
            for s in ls.values():
                for end in range(2):
                    if rng.random() < share:
                        a = rng.uniform(0, 2 * np.pi)
                        s[end] += px * np.array([np.cos(a), np.sin(a)])
                        moved += 1
        out.append(TraceKey(frame=k.frame, segments=segs, twist={}, root=k.root))
    return out, moved


def long_link_error(sk, poses, roots, quats) -> float:
    ang, _ = link_errors(sk, np.array([p.root for p in poses]),
                         np.array([p.quats for p in poses]), roots, quats)
    return float(ang[:, np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1) >= 0.10].mean())


def test_five_percent_of_endpoints_30px_off_cost_under_half_a_degree() -> None:
    sk, frames, roots, quats = load("walk_02_01")
    rig = two_view_rig("perspective")
    clean = [ideal_trace_key(rig, sk, int(f), r, q)
             for f, r, q in zip(frames, roots, quats, strict=True)]
    keys, moved = with_outliers(clean, 0.05, 30.0, seed=4)
    init = analytic(rig, sk, merge_keys(sk, keys))
    for params in (ConstrainedParams(), ConstrainedParams(temporal=1.0)):
        res = constrained_solve(sk, rig, keys, init, params)
        assert long_link_error(sk, res.poses, roots, quats) < 0.5
        report = res.report()
        # each moved endpoint is seen in one view: about that many observations dropped
        assert 0.7 * moved <= report["outliers"] <= 1.3 * moved
    plain = constrained_solve(sk, rig, keys, init, ConstrainedParams(outlier_sigmas=0.0))
    assert long_link_error(sk, plain.poses, roots, quats) > 0.8  # what the refit saves


def test_without_neighbours_a_key_does_not_depend_on_the_others() -> None:
    """`neighbours=False` (the node's LOCAL path: an edit re-fits its key alone): a
    keyframe solved with the clip or on its own gives the same pose, outliers and all;
    with neighbours (the default) the time hypotheses may use the others."""
    sk, frames, roots, quats = load("walk_02_01")
    rig = two_view_rig("perspective")
    clean = [ideal_trace_key(rig, sk, int(f), r, q)
             for f, r, q in zip(frames[:12], roots[:12], quats[:12], strict=True)]
    keys, _ = with_outliers(clean, 0.05, 30.0, seed=4)
    init = analytic(rig, sk, merge_keys(sk, keys))
    p = ConstrainedParams(neighbours=False)
    together = constrained_solve(sk, rig, keys, init, p).poses
    for k in (3, 7):
        alone = constrained_solve(sk, rig, [keys[k]], [init[k]], p).poses[0]
        assert np.allclose(alone.quats, together[k].quats, atol=1e-9)
