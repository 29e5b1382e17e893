"""Joint merging of connected stick figures: which endpoints are one joint, the weighted
mean, the connected flag, and that merging helps the analytic solve under noise."""

from __future__ import annotations

import numpy as np
from test_constrained_solve import analytic, direction_errors, load, noisy

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey
from nodes.rotoscope.joint_merge import merge_key, merge_keys, point_map

SK = humanoid17()


def col(sk, name: str) -> int:
    return sk.links.index(name)


def test_point_map_shares_joints() -> None:
    pm = point_map(SK)
    assert pm.start[col(SK, "LeftForeArm")] == pm.tip[col(SK, "LeftArm")]
    assert pm.start[col(SK, "Spine")] == pm.tip[col(SK, "Hips")]
    assert pm.root == pm.start[col(SK, "Hips")]
    assert pm.start[col(SK, "LeftArm")] != pm.start[col(SK, "RightArm")]
    tips = [pm.tip[col(SK, n)] for n in ("Head", "LeftHand", "RightHand", "LeftFoot")]
    assert len(set(tips)) == 4 and all(pm.end_of[t] >= 0 for t in tips)


def test_point_map_cmu_zero_offsets_and_twin_children() -> None:
    sk = load("walk_05_01", step=300)[0]
    pm = point_map(sk)
    assert pm.start[col(sk, "LowerBack")] == pm.root  # zero offset from the root
    # thumb and finger base hang from the hand at the same offset: one point
    assert pm.start[col(sk, "LThumb")] == pm.start[col(sk, "LeftFingerBase")] \
        == pm.tip[col(sk, "LeftHand")]


def test_ideal_trace_is_unchanged() -> None:
    rig = two_view_rig("perspective")
    key = ideal_trace_key(rig, SK, 0, SK.rest_positions[0], np.tile([0, 0, 0, 1.0], (17, 1)))
    merged = merge_key(SK, key)
    for view, segs in key.segments.items():
        for name, s in segs.items():
            assert np.abs(merged.segments[view][name] - s).max() < 1e-9
    assert merged.twist == key.twist


def test_weighted_mean_by_segment_length() -> None:
    segs = {"LeftArm": np.array([[0.0, 0.0], [100.0, 0.0]]),  # 100 px, tip at the elbow
            "LeftForeArm": np.array([[106.0, 0.0], [106.0, 25.0]])}  # 25 px, starts there
    key = TraceKey(0, {"front": segs}, root={})
    out = merge_key(SK, key).segments["front"]
    elbow = (100 * np.array([100.0, 0.0]) + 25 * np.array([106.0, 0.0])) / 125
    assert np.allclose(out["LeftArm"][1], elbow) and np.allclose(out["LeftForeArm"][0], elbow)
    assert np.allclose(out["LeftArm"][0], [0, 0]) and np.allclose(out["LeftForeArm"][1], [106, 25])
    equal = merge_key(SK, key, weighting="equal").segments["front"]
    assert np.allclose(equal["LeftArm"][1], [103.0, 0.0])


def test_root_mark_merges_with_the_hips() -> None:
    segs = {"Hips": np.array([[10.0, 10.0], [10.0, -20.0]])}
    key = TraceKey(0, {"front": segs}, root={"front": [14.0, 10.0]})
    out = merge_key(SK, key)
    assert np.allclose(out.root["front"], [12.0, 10.0])
    assert np.allclose(out.segments["front"]["Hips"][0], [12.0, 10.0])


def test_unconnected_figure_is_left_alone() -> None:
    segs = {"LeftArm": np.array([[0.0, 0.0], [100.0, 0.0]]),
            "LeftForeArm": np.array([[106.0, 0.0], [106.0, 25.0]])}
    key = TraceKey(0, {"front": segs}, connected=False)
    assert merge_key(SK, key) is key


def test_merging_helps_the_analytic_solve() -> None:
    sk, frames, roots, quats = load("walk_05_01")
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=21)
    plain = direction_errors(sk, analytic(rig, sk, keys), quats)
    merged = direction_errors(sk, analytic(rig, sk, merge_keys(sk, keys)), quats)
    assert merged.mean() < plain.mean()
