"""Temporal pull: interpolation targets, a punch's peak kept, noisy walks improved, and
the report of how far each keyframe moved."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation
from test_constrained_solve import analytic, direction_errors, load, noisy

from nodes.anim.motion import forward_kinematics
from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.joint_merge import merge_keys
from nodes.rotoscope.temporal import interior_rotation_targets, interior_targets, movement

SK = humanoid17()


def test_targets_are_exact_for_uniform_motion() -> None:
    times = np.array([0.0, 1.0, 3.0, 4.0, 8.0])
    pts = times[:, None, None] * np.array([[[0.5, -1.0, 2.0]]]) + 1.0
    t = interior_targets(pts, times)
    assert np.isnan(t[0]).all() and np.isnan(t[-1]).all()
    assert np.allclose(t[1:-1], pts[1:-1])
    rot = Rotation.from_rotvec(times[:, None] * [0.1, 0.2, -0.05]).as_matrix()[:, None]
    rt = interior_rotation_targets(rot, times)
    assert np.allclose(rt[1:-1], rot[1:-1]) and np.isnan(rt[0]).all()


def test_movement_reports_mean_and_max() -> None:
    a = np.zeros((2, 3, 3))
    b = a.copy()
    b[1, 2] = [0, 0.3, 0.4]
    assert np.allclose(movement(a, b), [[0, 0], [0.5 / 3, 0.5]])


def punch(n: int = 9, peak: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Right arm chambered at the side, then thrown straight forward at one keyframe."""
    quats = np.tile([0, 0, 0, 1.0], (n, 17, 1))
    arm, fore = SK.index("RightArm"), SK.index("RightForeArm")
    chamber_arm = Rotation.from_euler("y", 80, degrees=True) * Rotation.from_euler("z", -60,
                                                                                    degrees=True)
    quats[:, arm] = chamber_arm.as_quat()
    quats[:, fore] = Rotation.from_euler("y", 120, degrees=True).as_quat()
    quats[peak, arm] = Rotation.from_euler("y", 90, degrees=True).as_quat()  # arm forward
    quats[peak, fore] = [0, 0, 0, 1.0]  # straight
    roots = np.tile([0.0, 0.95, 0.0], (n, 1))
    return roots, quats


def hand_at_peak(poses) -> np.ndarray:
    return forward_kinematics(SK, np.array([p.root for p in poses]),
                              np.array([p.quats for p in poses]))[4, SK.index("RightHand")]


def test_punch_peak_is_kept() -> None:
    """With 3 px noise (the pull is on), the thrown fist stays within 2% of the reach; a
    plain quadratic pull of the same kind flattens it."""
    roots, quats = punch()
    rig = two_view_rig("perspective")
    truth = forward_kinematics(SK, roots, quats)[:, SK.index("RightHand")]
    reach = np.linalg.norm(truth[4] - truth[3])
    for seed in range(3):
        keys = noisy(rig, SK, 5 * np.arange(len(roots)), roots, quats, 3.0, seed=seed)
        init = analytic(rig, SK, keys)
        res = constrained_solve(SK, rig, keys, init, ConstrainedParams(temporal=1.0))
        assert np.linalg.norm(hand_at_peak(res.poses) - truth[4]) <= 0.02 * reach
        assert res.moved_mm is not None and res.moved_mm.shape == (len(keys), 2)
        assert res.moved_mm[:, 1].max() > 0.1  # it did act
    flat = constrained_solve(SK, rig, keys, init,
                             ConstrainedParams(temporal=10.0, temporal_px=100.0))
    assert np.linalg.norm(hand_at_peak(flat.poses) - truth[4]) > 0.2 * reach


def test_clean_traces_are_left_alone() -> None:
    roots, quats = punch()
    rig = two_view_rig("perspective")
    keys = [ideal_trace_key(rig, SK, 5 * k, roots[k], quats[k]) for k in range(len(roots))]
    res = constrained_solve(SK, rig, keys, analytic(rig, SK, keys),
                            ConstrainedParams(temporal=1.0))
    assert np.linalg.norm(hand_at_peak(res.poses) - forward_kinematics(SK, roots, quats)[
        4, SK.index("RightHand")]) < 1e-6
    assert res.moved_mm[:, 1].max() < 1e-3


def test_temporal_improves_noisy_walks_and_reports_movement() -> None:
    for name in ("walk_05_01", "walk_02_01"):
        sk, frames, roots, quats = load(name)
        rig = two_view_rig("perspective")
        keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=31)
        init = analytic(rig, sk, merge_keys(sk, keys))
        plain = constrained_solve(sk, rig, keys, init)
        smooth = constrained_solve(sk, rig, keys, init, ConstrainedParams(temporal=1.0))
        assert direction_errors(sk, smooth.poses, quats).mean() < \
            direction_errors(sk, plain.poses, quats).mean()
        assert plain.moved_mm is None
        assert (smooth.moved_mm[:, 1] > 0).any() and (smooth.moved_mm[:, 1] < 200).all()
        assert "moved_mm_max" in smooth.report()


def test_second_difference_maps_are_transposes() -> None:
    from nodes.rotoscope.temporal import (
        second_difference,
        second_difference_diag,
        second_difference_t,
        time_fractions,
    )

    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(1, 4, 9))
    a = time_fractions(times)
    x, y = rng.normal(size=(9, 2, 3)), rng.normal(size=(7, 2, 3))
    assert np.isclose((second_difference(x, a) * y).sum(), (x * second_difference_t(y, a)).sum())
    assert np.allclose(second_difference(np.outer(times, [1.0, -2.0]), a), 0.0)  # linear: none
    w = rng.uniform(0.5, 2, 7)
    D = np.stack([second_difference(e, a) for e in np.eye(9)], axis=1)  # (7, 9)
    assert np.allclose(second_difference_diag(w, a), np.diag(D.T @ np.diag(w) @ D))


def test_temporal_reaches_the_whole_clip() -> None:
    """The acceleration term is solved over the whole clip at once: moving one endpoint
    at the first keyframe moves keyframes beyond a two-key window (slightly)."""
    sk, frames, roots, quats = load("walk_02_01")
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:12], roots[:12], quats[:12], 3.0, seed=5)
    init = analytic(rig, sk, keys)
    params = ConstrainedParams(temporal=1.0, joint_prior=0.0)
    a = constrained_solve(sk, rig, keys, init, params)
    k0 = keys[0]
    view = next(iter(k0.segments))
    link = "lHand"
    segs = {v: dict(s) for v, s in k0.segments.items()}
    segs[view][link] = segs[view][link] + np.array([[0.0, 0.0], [4.0, -3.0]])
    keys[0] = k0.__class__(frame=k0.frame, segments=segs, twist=k0.twist, root=k0.root)
    b = constrained_solve(sk, rig, keys, init, params)
    hand = sk.index(link)
    change = [Rotation.from_quat(a.poses[k].quats[hand]).inv() * Rotation.from_quat(
        b.poses[k].quats[hand]) for k in range(12)]
    assert change[0].magnitude() > 1e-3
    assert change[4].magnitude() > 1e-7  # beyond two keys each side
