"""Clip prior on joint rotations (joint_prior.py): the motion spread it learns, and what it
does inside the constrained solve (short links better under noise, clean traces exact)."""

from __future__ import annotations

import numpy as np
from pose_errors import link_errors
from scipy.spatial.transform import Rotation
from test_constrained_solve import analytic, load, noisy

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.joint_merge import merge_keys
from nodes.rotoscope.joint_prior import MIN_KEYS, estimate, information


def test_spread_minus_noise_is_the_motion() -> None:
    """A hinge swinging ±20° about x seen through 5° of isotropic fit noise: the learned
    covariance is long along x, thin (at the floor) across it, centred on the hinge mean."""
    rng = np.random.default_rng(0)
    K = 400
    base = Rotation.from_euler("y", 30, degrees=True)
    swing = np.deg2rad(20) * rng.standard_normal(K)
    noise = np.deg2rad(5) * rng.standard_normal((K, 3))
    R = (Rotation.from_rotvec(noise) * Rotation.from_rotvec(swing[:, None] * [1, 0, 0])
         * base).as_matrix()[:, None]
    meas = np.tile(np.eye(3) * np.deg2rad(5) ** 2, (K, 1, 1, 1))
    prior = estimate(R, meas, np.ones((K, 1), bool))
    assert prior is not None
    sd = np.rad2deg(np.sqrt(np.diag(prior.cov[0])))
    assert 17 < sd[0] < 24 and sd[1] < 4 and sd[2] < 4
    assert (Rotation.from_quat(prior.mean[0]) * base.inv()).magnitude() < 0.05
    assert np.allclose(information(prior, 0.0), 0.0)  # no noise, no prior


def test_short_clips_and_unseen_joints_get_no_prior() -> None:
    R = np.tile(np.eye(3), (MIN_KEYS - 1, 2, 1, 1))
    assert estimate(R, np.zeros_like(R), np.ones((MIN_KEYS - 1, 2), bool)) is None
    R = np.tile(np.eye(3), (MIN_KEYS * 2, 2, 1, 1))
    seen = np.ones((MIN_KEYS * 2, 2), bool)
    seen[:, 1] = False
    prior = estimate(R, np.zeros_like(R), seen)
    info = information(prior, 3.0)
    assert np.abs(info[1]).max() < 1e-3 < np.abs(info[0]).max()


def test_prior_helps_short_links_and_keeps_clean_traces_exact() -> None:
    sk, frames, roots, quats = load("walk_05_01")
    rig = two_view_rig("perspective")
    short = np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1) < 0.10
    for seed in (3, 4):
        keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=seed)
        keys = [k.__class__(frame=k.frame, segments=k.segments, twist={}, root=k.root)
                for k in keys]  # no twist entered
        init = analytic(rig, sk, merge_keys(sk, keys))
        err = {}
        for w in (0.0, 1.0):
            res = constrained_solve(sk, rig, keys, init,
                                    ConstrainedParams(temporal=1.0, joint_prior=w))
            ang, _ = link_errors(sk, np.array([p.root for p in res.poses]),
                                 np.array([p.quats for p in res.poses]), roots, quats)
            err[w] = ang[:, short].mean()
        assert err[1.0] < 0.95 * err[0.0]
    keys = [ideal_trace_key(rig, sk, int(f), r, q) for f, r, q in zip(frames, roots, quats,
                                                                       strict=True)]
    res = constrained_solve(sk, rig, keys, analytic(rig, sk, keys),
                            ConstrainedParams(temporal=1.0))
    ang, _ = link_errors(sk, np.array([p.root for p in res.poses]),
                         np.array([p.quats for p in res.poses]), roots, quats)
    assert ang.max() < 1e-5


def test_twist_uncertainty_is_reported_shown_or_hidden() -> None:
    """No twist entered: the pelvis's and chest's world twist show through the hips and
    shoulders (a few degrees), the head's and neck's do not (no traced point off their
    axes, and no twist unknown of their own)."""
    sk, frames, roots, quats = load("walk_02_01")
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=6)
    keys = [k.__class__(frame=k.frame, segments=k.segments, twist={}, root=k.root)
            for k in keys]
    res = constrained_solve(sk, rig, keys, analytic(rig, sk, merge_keys(sk, keys)),
                            ConstrainedParams(temporal=1.0))
    rep = res.report()
    assert {"head", "neck"} <= set(rep["twist_hidden"])
    assert 0.3 < rep["twist_sd_deg_median"]["hip"] < 10
    assert 0.3 < rep["twist_sd_deg_median"]["chest"] < 10
    first = rep["per_key"][int(frames[0])]["twist_sd_deg"]
    assert first["head"] is None and first["hip"] > 0
