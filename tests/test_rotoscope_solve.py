"""Analytic solve: exact recovery from ideal traces, twist, carrying, overrides, the check."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim.motion import CARRIED, HAND_SET, REST, SOLVED, forward_kinematics
from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.rotations import link_twists, shortest_arc, twist_angles
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.analytic_solve import check_report, plan_for, solve_keys
from nodes.rotoscope.bounding_volume_scale import place_root
from nodes.rotoscope.skeleton import traceable_mapping
from nodes.rotoscope.triangulate import triangulate_keys

MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mocap"
PX_PER_M = 250.0


def random_pose(skeleton, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random rotations on every solvable joint, rest on the fixed ones."""
    rng = np.random.default_rng(seed)
    quats = Rotation.random(n * len(skeleton), random_state=seed).as_quat()
    quats = quats.reshape(n, len(skeleton), 4)
    for i, jp in enumerate(plan_for(skeleton).joints):
        if jp.kind == "fixed":
            quats[:, i] = [0, 0, 0, 1]
    roots = rng.normal(scale=0.4, size=(n, 3)) + [0, 1.0, 0]
    return roots, quats


def cmu_05():
    from nodes.anim.bvh import read_bvh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk, clip = read_bvh(MOCAP / "walk_05_01.bvh", scale=0.056444)
    return traceable_mapping(sk, clip)[:2]


def direction_errors(sk, quats_a, quats_b) -> np.ndarray:
    """Degrees between world link directions of two sets of poses."""
    K = len(quats_a)
    ja, ta = forward_kinematics(sk, np.zeros((K, 3)), quats_a, with_tips=True)
    jb, tb = forward_kinematics(sk, np.zeros((K, 3)), quats_b, with_tips=True)
    a, b = (ta - ja)[:, sk.link_indices], (tb - jb)[:, sk.link_indices]
    cross = np.linalg.norm(np.cross(a, b), axis=-1)  # atan2: exact near zero, unlike arccos
    return np.rad2deg(np.arctan2(cross, np.einsum("kli,kli->kl", a, b)))


def solve_ideal(sk, roots, quats, method: str, twist_for: str = "all", aim: str = "segment"):
    rig = two_view_rig(method)
    keys = [ideal_trace_key(rig, sk, k, roots[k], quats[k], PX_PER_M, twist_for)
            for k in range(len(roots))]
    segs = triangulate_keys(rig, keys, sk.links)
    poses = solve_keys(sk, segs, aim=aim)
    if method == "orthogonal":
        poses = [place_root(p, s)[0] for p, s in zip(poses, segs, strict=True)]
    return segs, poses


@pytest.mark.parametrize("figure", ["humanoid17", "cmu"])
@pytest.mark.parametrize("method,aim", [("orthogonal", "segment"), ("perspective", "segment"),
                                        ("calibrated", "segment"), ("perspective", "tip")])
def test_random_poses_recovered_exactly(figure: str, method: str, aim: str) -> None:
    sk = humanoid17() if figure == "humanoid17" else cmu_05()[0]
    roots, quats = random_pose(sk, 25, seed=3)
    if method != "orthogonal":  # keep the figure in front of both cameras
        roots = roots * 0.2 + [0, 0.8, 0]
    segs, poses = solve_ideal(sk, roots, quats, method, aim=aim)
    got = np.array([p.quats for p in poses])
    assert direction_errors(sk, got, quats).max() < 1e-6
    height = sk.height()
    pos = forward_kinematics(sk, np.array([p.root for p in poses]), got)
    assert np.abs(pos - forward_kinematics(sk, roots, quats)).max() < 1e-9 * height
    assert check_report(sk, segs, poses)["check_deg_max"] < 1e-6


def test_directions_exact_without_hand_twist_on_limbs() -> None:
    """Only the twist links get a hand-entered twist: every direction is still exact."""
    sk = humanoid17()
    roots, quats = random_pose(sk, 20, seed=5)
    _, poses = solve_ideal(sk, roots, quats, "orthogonal", twist_for="twist_links")
    got = np.array([p.quats for p in poses])
    assert direction_errors(sk, got, quats).max() < 1e-6
    limbs = [i for i in sk.link_indices if not sk.joints[i].twist_link]
    assert np.allclose(link_twists(sk, got)[:, limbs], 0.0, atol=1e-9)  # the default twist


def test_cmu_walk_recovered_exactly() -> None:
    sk, clip = cmu_05()
    idx = np.arange(0, clip.n_frames, 60)
    roots, quats = clip.root[idx], clip.quats[idx]
    _, poses = solve_ideal(sk, roots, quats, "perspective", twist_for="all")
    pos = forward_kinematics(sk, np.array([p.root for p in poses]),
                             np.array([p.quats for p in poses]))
    assert np.abs(pos - forward_kinematics(sk, roots, quats)).max() < 1e-9 * sk.height()


def test_hand_entered_twist_is_honoured_exactly() -> None:
    sk = humanoid17()
    rig = two_view_rig("orthogonal")
    key = ideal_trace_key(rig, sk, 0, sk.rest_positions[0], np.tile([0, 0, 0, 1.0], (17, 1)))
    twists = {"Chest": 37.5, "Hips": -120.0, "Head": 179.0, "LeftForeArm": 12.25}
    key = type(key)(frame=0, segments=key.segments, twist=twists, root=key.root)
    pose = solve_keys(sk, triangulate_keys(rig, [key], sk.links))[0]
    tw = link_twists(sk, pose.quats[None])[0]
    for name, value in twists.items():
        assert tw[sk.index(name)] == pytest.approx(value, abs=1e-9)
    # twist is about the link's own axis: the link still points along its trace
    rep = check_report(sk, triangulate_keys(rig, [key], sk.links), [pose])
    assert rep["check_deg_max"] < 1e-9


def test_default_twist_used_when_none_entered() -> None:
    import dataclasses

    from nodes.anim.skeleton import Skeleton

    base = humanoid17()
    joints = list(base.joints)
    i = base.index("LeftArm")
    joints[i] = dataclasses.replace(joints[i], default_twist=25.0)
    sk = Skeleton(base.name, tuple(joints))
    rig = two_view_rig("perspective")
    key = ideal_trace_key(rig, sk, 0, sk.rest_positions[0], np.tile([0, 0, 0, 1.0], (17, 1)))
    pose = solve_keys(sk, triangulate_keys(rig, [key], sk.links))[0]
    assert link_twists(sk, pose.quats[None])[0, i] == pytest.approx(25.0, abs=1e-9)


def test_missing_links_are_carried_from_the_previous_keyframe_and_flagged() -> None:
    sk = humanoid17()
    roots, quats = random_pose(sk, 3, seed=11)
    roots = roots * 0.2 + [0, 0.8, 0]
    rig = two_view_rig("perspective")
    keys = [ideal_trace_key(rig, sk, f, roots[k], quats[k], twist_for="all")
            for k, f in enumerate((0, 10, 20))]
    # frame 10: LeftForeArm missing in the side view; frame 0: RightLeg missing everywhere
    segs10 = {v: dict(s) for v, s in keys[1].segments.items()}
    del segs10["side"]["LeftForeArm"]
    segs0 = {v: {n: s for n, s in d.items() if n != "RightLeg"}
             for v, d in keys[0].segments.items()}
    K = type(keys[0])
    keys[1] = K(frame=10, segments=segs10, twist=keys[1].twist, root=keys[1].root)
    keys[0] = K(frame=0, segments=segs0, twist=keys[0].twist, root=keys[0].root)
    segs = triangulate_keys(rig, keys, sk.links)
    assert "LeftForeArm" in segs[1].missing["side"]
    assert "LeftForeArm" not in segs[1].segments
    poses = solve_keys(sk, segs)
    i, r = sk.index("LeftForeArm"), sk.index("RightLeg")
    assert poses[1].provenance["LeftForeArm"] == CARRIED
    assert np.allclose(poses[1].quats[i], poses[0].quats[i])
    assert poses[0].provenance["RightLeg"] == REST
    assert np.allclose(poses[0].quats[r], [0, 0, 0, 1])
    assert poses[2].provenance["LeftForeArm"] == SOLVED
    report = check_report(sk, segs, poses)
    assert report["per_key"][10]["carried"] == ["LeftForeArm"]
    assert "LeftForeArm" not in report["per_key"][10]["check_deg"]


def test_manual_override_rotates_limb_about_parent_axes() -> None:
    sk = humanoid17()
    rig = two_view_rig("perspective")
    rest = np.tile([0, 0, 0, 1.0], (17, 1))
    key = ideal_trace_key(rig, sk, 4, sk.rest_positions[0], rest)
    segs = triangulate_keys(rig, [key], sk.links)
    pose = solve_keys(sk, segs, overrides={"4": {"LeftArm": [0.0, 0.0, -30.0]}})[0]
    i = sk.index("LeftArm")
    assert pose.provenance["LeftArm"] == HAND_SET
    expect = Rotation.from_euler("z", -30, degrees=True).as_quat()
    assert Rotation.from_quat(pose.quats[i]).approx_equal(Rotation.from_quat(expect), 1e-9)
    # the check sees the override as a 30 degree departure from the trace
    rep = check_report(sk, segs, [pose])
    assert rep["per_key"][4]["check_deg"]["LeftArm"] == pytest.approx(30.0, abs=1e-6)
    assert pose.provenance["RightArm"] == SOLVED


def test_check_reports_a_wrong_rotation() -> None:
    sk = humanoid17()
    roots, quats = random_pose(sk, 2, seed=2)
    segs, poses = solve_ideal(sk, roots, quats, "orthogonal")
    bad = poses[0].quats.copy()
    i = sk.index("RightForeArm")
    bad[i] = (Rotation.from_quat(bad[i]) * Rotation.from_euler("y", 10, degrees=True)).as_quat()
    from nodes.anim.motion import Pose

    broken = Pose(sk, poses[0].frame, poses[0].root, bad, poses[0].provenance)
    ang = check_report(sk, segs[:1], [broken])["per_key"][0]["check_deg"]
    assert ang["RightForeArm"] > 1.0
    assert ang["LeftForeArm"] < 1e-6


def test_shortest_arc_handles_parallel_and_antiparallel() -> None:
    a = np.array([[0, 1.0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    b = np.array([[0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    q = shortest_arc(a, b)
    assert np.allclose(Rotation.from_quat(q).apply(a), b, atol=1e-12)
    assert np.allclose(twist_angles(q, a), 0.0, atol=1e-9)  # a pure swing has no twist


def test_aim_at_tip_keeps_noise_from_piling_up_down_chains() -> None:
    from nodes.anim.trace import TraceKey

    sk, clip = cmu_05()
    idx = np.arange(100, 400, 15)
    rig = two_view_rig("perspective")
    rng = np.random.default_rng(0)
    keys = []
    for f in idx:
        k = ideal_trace_key(rig, sk, int(f), clip.root[f] - [0, 0, clip.root[f, 2]], clip.quats[f])
        keys.append(TraceKey(k.frame, {v: {n: s + rng.normal(0, 1.0, s.shape) for n, s in d.items()}
                                       for v, d in k.segments.items()}, k.twist, k.root))
    segs = triangulate_keys(rig, keys, sk.links)
    truth = forward_kinematics(sk, clip.root[idx] - clip.root[idx] * [0, 0, 1], clip.quats[idx])
    err = {}
    for aim in ("segment", "tip"):
        poses = solve_keys(sk, segs, aim=aim)
        pos = forward_kinematics(sk, np.array([p.root for p in poses]),
                                 np.array([p.quats for p in poses]))
        err[aim] = np.linalg.norm(pos - truth, axis=-1).mean()
    assert err["tip"] < 0.7 * err["segment"]


def test_a_key_without_its_root_fits_the_others_without_numpy_warnings() -> None:
    """Aim "tip" fits a root link with off-axis points (humanoid17's pelvis and hips) to
    them all at once; a key where none of them is traced must leave the fitted keys exact
    and print nothing (it divided 0 by 0 for that key: a numpy warning on the real
    multi-person demo)."""
    sk = humanoid17()
    roots, quats = random_pose(sk, 3, seed=5)
    rig = two_view_rig("perspective")
    keys = [ideal_trace_key(rig, sk, k, roots[k], quats[k], PX_PER_M) for k in range(3)]
    arm = ("LeftArm", "LeftForeArm")  # the middle key keeps one arm: nothing near the root
    bare = {v: {n: s for n, s in d.items() if n in arm} for v, d in keys[1].segments.items()}
    keys[1] = type(keys[1])(frame=1, segments=bare, twist=keys[1].twist, root={})
    segs = triangulate_keys(rig, keys, sk.links)
    assert plan_for(sk).joints[0].extra  # the case under test: a root fitted to more points
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        poses = solve_keys(sk, segs, aim="tip")
    for k in (0, 2):
        assert direction_errors(sk, poses[k].quats[None], quats[k][None]).max() < 1e-6
        assert np.allclose(poses[k].root, roots[k], atol=1e-9)
    assert np.isfinite(poses[1].quats).all() and np.isfinite(poses[1].root).all()
