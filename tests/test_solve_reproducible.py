"""The whole-clip solve is reproducible: traces that differ by rounding (another machine,
another BLAS) give the same animation, not one whose joints move by degrees."""

from __future__ import annotations

import numpy as np
import solve_runs as sr
from motion_cases import retimed

from nodes.anim.trace import TraceKey
from nodes.rotoscope.constrained_fit import ConstrainedParams, cap_covariance, constrained_solve


def _nudged(keys: list[TraceKey], eps: float, seed: int) -> list[TraceKey]:
    """Every traced coordinate moved by ±eps px."""
    rng = np.random.default_rng(seed)
    return [TraceKey(frame=k.frame,
                     segments={v: {n: s + eps * rng.choice([-1.0, 1.0], s.shape)
                                   for n, s in links.items()}
                               for v, links in k.segments.items()},
                     twist=k.twist,
                     root={v: p + eps * rng.choice([-1.0, 1.0], p.shape)
                           for v, p in k.root.items()})
            for k in keys]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle between unit quaternions, accurate near 0 (unlike arccos)."""
    s = np.sign(np.einsum("...i,...i->...", a, b))[..., None]
    return np.degrees(4 * np.arcsin(np.clip(np.linalg.norm(a - s * b, axis=-1) / 2, 0, 1)))


def test_rounding_sized_trace_change_moves_no_joint() -> None:
    # the case where a 1e-12 px change moved a hand by ~8° (a rank-deficient joint
    # covariance's zero eigenvalue flipping sign, and with it the clip prior)
    case = retimed("walk_02_01", (1.0, 2.5))
    cams = sr.rig()
    keys = sr.trace_keys(case, cams, 3.0, seed=0, twist=False)
    params = ConstrainedParams(temporal=1.0)
    base = constrained_solve(case.skeleton, cams, keys, sr.analytic(case.skeleton, cams, keys),
                             params).poses
    q0 = np.array([p.quats for p in base])
    for seed in (1, 2):
        k2 = _nudged(keys, 1e-12, seed)
        out = constrained_solve(case.skeleton, cams, k2, sr.analytic(case.skeleton, cams, k2),
                                params).poses
        assert _angle_deg(q0, np.array([p.quats for p in out])).max() < 1e-6
        assert np.abs(np.array([p.root for p in out]) - [p.root for p in base]).max() < 1e-9


def test_cap_keeps_a_numerical_zero_at_zero() -> None:
    # a hinge's covariance: no unknown about two axes, exact zeros rounded either side
    cap = np.deg2rad(10.0) ** 2
    V = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    for zero in (1e-19, -1e-19):
        C = (V * [zero, zero, 0.01]) @ V.T
        assert np.allclose(cap_covariance(C, cap), (V * [0, 0, 0.01]) @ V.T, atol=1e-15)
    # huge (unconstrained) or large negative (an ill-conditioned inverse): unknown, the cap
    C = (V * [1e9, -1e6, 0.01]) @ V.T
    assert np.allclose(np.linalg.eigvalsh(cap_covariance(C, cap)), [0.01, cap, cap], atol=1e-6)
