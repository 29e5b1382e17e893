"""Footholds: the support foot, its sliding, and the root fix that plants it."""

from __future__ import annotations

import numpy as np

from nodes.anim.motion import Pose, euler_to_quats
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.footholds import default_feet, fix_footholds, foot_points
from nodes.rotoscope.sample_motions import walk_motion


def poses_from(sk, roots: np.ndarray, quats: np.ndarray, step: int = 4) -> dict[int, Pose]:
    return {k * step: Pose(sk, k * step, roots[k], quats[k]) for k in range(len(roots))}


def test_default_feet_of_humanoid() -> None:
    assert default_feet(humanoid17()) == ["LeftFoot", "RightFoot"]


def test_sliding_stance_is_detected_and_removed() -> None:
    sk = humanoid17()
    t = np.arange(0, 2.4, 0.1)
    roots, channels = walk_motion(t, sk)
    quats = euler_to_quats(sk, channels)
    planted, clean = fix_footholds(poses_from(sk, roots, quats), tolerance=0.01)
    assert clean["slide_after_total"] < 1e-9
    roots = np.array([planted[f].root for f in sorted(planted)])
    # on that planted walk the actor's root drifts 3 cm per keyframe sideways: the foot skates
    drift = roots + np.outer(np.arange(len(t)), [0.03, 0.0, 0.0])
    fixed, rep = fix_footholds(poses_from(sk, drift, quats), tolerance=0.01)
    before = np.array([v["slide_before"] for v in rep["per_key"].values()])
    after = np.array([v["slide_after"] for v in rep["per_key"].values()])
    same = np.array([v["support"] for v in rep["per_key"].values()])
    stance = np.r_[False, same[1:] == same[:-1]]
    # the 3 cm drift shows on the stance steps (a little less where the support changes feet)
    assert np.median(before[stance]) > 0.025 and before[stance].min() > 0.01
    assert after.max() < 1e-9
    assert rep["slide_after_total"] < 1e-9 < rep["slide_before_total"]
    assert set(same) == {"LeftFoot", "RightFoot"}  # support transfers during the walk
    # the fix changes only the root, horizontally
    k = sorted(fixed)[5]
    assert np.allclose(fixed[k].quats, quats[5])
    assert fixed[k].root[1] == drift[5, 1]
    pts = foot_points(sk, np.array([fixed[f].root for f in sorted(fixed)]), quats, rep["feet"])
    for i in np.flatnonzero(stance):  # heel or toe of the support foot stays put
        f = rep["feet"].index(same[i])
        step = np.linalg.norm((pts[i, f] - pts[i - 1, f])[:, [0, 2]], axis=1)
        assert step.min() < 1e-9


def test_standing_figure_without_sliding_is_left_alone() -> None:
    sk = humanoid17()
    roots = np.tile(sk.rest_positions[0], (5, 1))
    quats = np.tile([0, 0, 0, 1.0], (5, len(sk), 1))
    fixed, rep = fix_footholds(poses_from(sk, roots, quats))
    assert rep["slide_before_total"] == 0.0
    assert all(np.allclose(fixed[f].root, roots[0]) for f in fixed)
