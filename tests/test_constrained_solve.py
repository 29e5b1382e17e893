"""Constrained (skeleton-aware) solve: exact on ideal traces, better than analytic under
noise on real mocap, bone lengths exact, hand-entered twists and hand-set joints held."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from mocap_walks import CLIPS, load  # noqa: F401  (the other constrained tests import load here)
from scipy.spatial.transform import Rotation

from nodes.anim.motion import HAND_SET, Pose, forward_kinematics
from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.rotations import link_twists
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.bounding_volume_scale import place_root
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.hinge_twist import apply_hinges
from nodes.rotoscope.joint_merge import merge_keys
from nodes.rotoscope.spine_twist import split_spine_twist
from nodes.rotoscope.triangulate import triangulate_keys


def noisy(rig, sk, frames, roots, quats, sigma: float, seed: int = 0, px_per_m: float = 1.0):
    rng = np.random.default_rng(seed)
    keys = []
    for f, r, q in zip(frames, roots, quats, strict=True):
        k = ideal_trace_key(rig, sk, int(f), r, q, px_per_m)
        segs = {v: {n: s + rng.normal(0, sigma, (2, 2)) for n, s in ls.items()}
                for v, ls in k.segments.items()}
        keys.append(TraceKey(k.frame, segs, k.twist, {v: p + rng.normal(0, sigma, 2)
                                                     for v, p in k.root.items()}))
    return keys


def analytic(rig, sk, keys):
    return solve_keys(sk, triangulate_keys(rig, keys, sk.links))


def direction_errors(sk, poses, quats) -> np.ndarray:
    got = np.array([p.quats for p in poses])
    K = len(got)
    ja, ta = forward_kinematics(sk, np.zeros((K, 3)), got, with_tips=True)
    jb, tb = forward_kinematics(sk, np.zeros((K, 3)), quats, with_tips=True)
    a, b = (ta - ja)[:, sk.link_indices], (tb - jb)[:, sk.link_indices]
    return np.rad2deg(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.einsum("kli,kli->kl", a, b)))


def rotation_change_deg(a: list[Pose], b: list[Pose]) -> float:
    qa = np.array([p.quats for p in a]).reshape(-1, 4)
    qb = np.array([p.quats for p in b]).reshape(-1, 4)
    return float(np.rad2deg((Rotation.from_quat(qa).inv() * Rotation.from_quat(qb))
                            .magnitude()).max())


@pytest.fixture(scope="module")
def walk05():
    return load("walk_05_01")


@pytest.mark.parametrize("name", list(CLIPS))
def test_noiseless_constrained_equals_analytic(name: str) -> None:
    sk, frames, roots, quats = load(name, step=40)
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames, roots, quats, 0.0)
    init = analytic(rig, sk, keys)
    res = constrained_solve(sk, rig, keys, init)
    # the analytic solve's pose, its knees and elbows re-expressed as hinges and its
    # spine's twist shared (the same world pose: hinge_twist.py, spine_twist.py), is the
    # constrained solve's
    q0 = np.array([p.quats for p in init])
    held = np.zeros(q0.shape[:2], bool)
    for k, key in enumerate(keys):  # the twist links carry their twist: left alone
        held[k, [sk.index(n) for n in key.twist]] = True
    hinged = apply_hinges(sk, q0, frames.astype(float), held,
                          carry=False).quats  # a per-key fit: no carry between keys
    hinged = split_spine_twist(sk, hinged, held)
    assert rotation_change_deg([replace(p, quats=q) for p, q in zip(init, hinged, strict=True)],
                               res.poses) <= 1e-6
    assert direction_errors(sk, res.poses, q0).max() <= 1e-6
    assert np.abs(np.array([p.root for p in res.poses]) - roots).max() < 1e-9
    assert res.rms_px.max() < 1e-6


def test_noiseless_orthogonal_rig_matches_analytic() -> None:
    """The thesis's orthographic view frame (pixels): the figure scale is px per metre."""
    sk = humanoid17()
    rng = np.random.default_rng(4)
    quats = Rotation.from_euler("ZXY", rng.uniform(-40, 40, (6 * 17, 3)), degrees=True) \
        .as_quat().reshape(6, 17, 4)
    roots = np.column_stack([rng.uniform(-.3, .3, 6), np.full(6, 0.95), rng.uniform(-.3, .3, 6)])
    rig = two_view_rig("orthogonal")
    keys = noisy(rig, sk, np.arange(6), roots, quats, 0.0, px_per_m=200.0)
    segs = triangulate_keys(rig, keys, sk.links)
    init = [place_root(p, s)[0] for p, s in zip(solve_keys(sk, segs), segs, strict=True)]
    for scale in (200.0, 0.0):  # given, and estimated from the traced lengths
        res = constrained_solve(sk, rig, keys, init, ConstrainedParams(scale=scale))
        assert direction_errors(sk, res.poses, quats).max() < 1e-6
        assert np.abs(np.array([p.root for p in res.poses]) - roots).max() < 1e-6
        assert res.scale == pytest.approx(200.0)


@pytest.mark.parametrize("name", list(CLIPS))
def test_noisy_walk_constrained_not_worse_than_analytic(name: str) -> None:
    sk, frames, roots, quats = load(name)
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=11)
    plain = analytic(rig, sk, keys)
    merged = analytic(rig, sk, merge_keys(sk, keys))
    long = np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1) >= 0.10
    e_plain = direction_errors(sk, plain, quats)
    for init in (plain, merged):
        res = constrained_solve(sk, rig, keys, init)
        e = direction_errors(sk, res.poses, quats)
        assert e.mean() < e_plain.mean()
        assert e[:, long].mean() < e_plain[:, long].mean()
        assert (res.rms_px <= res.rms_px_start + 1e-9).all()  # the fit only ever improves
    pos = forward_kinematics(sk, np.array([p.root for p in res.poses]),
                             np.array([p.quats for p in res.poses]))
    pos_plain = forward_kinematics(sk, np.array([p.root for p in plain]),
                                   np.array([p.quats for p in plain]))
    truth = forward_kinematics(sk, roots, quats)
    assert np.linalg.norm(pos - truth, axis=-1).mean() < np.linalg.norm(pos_plain - truth,
                                                                        axis=-1).mean()


def test_bone_lengths_are_the_skeletons(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:10], roots[:10], quats[:10], 3.0, seed=2)
    res = constrained_solve(sk, rig, keys, analytic(rig, sk, keys))
    joints, tips = forward_kinematics(sk, np.array([p.root for p in res.poses]),
                                      np.array([p.quats for p in res.poses]), with_tips=True)
    got = np.linalg.norm(tips - joints, axis=-1)[:, sk.link_indices]
    want = np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1)
    assert np.abs(got - want).max() < 1e-12
    par = sk.parents[1:]
    bone = np.linalg.norm(joints[:, 1:] - joints[:, par], axis=-1)
    assert np.abs(bone - np.linalg.norm(sk.offsets[1:], axis=1)).max() < 1e-12


def test_hand_entered_twists_are_held_exactly(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:12], roots[:12], quats[:12], 3.0, seed=3)
    keys = [TraceKey(k.frame, k.segments, {**k.twist, "LeftArm": 25.0}, k.root) for k in keys]
    res = constrained_solve(sk, rig, keys, analytic(rig, sk, keys))
    tw = link_twists(sk, np.array([p.quats for p in res.poses]))
    assert keys[0].twist  # the twist links carry one (ideal_trace_key enters them)
    for k, key in enumerate(keys):
        for name, value in key.twist.items():
            assert tw[k, sk.index(name)] == pytest.approx(value, abs=1e-7), name
    assert (res.rms_px < res.rms_px_start).all()


def test_hand_set_joints_do_not_move(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:5], roots[:5], quats[:5], 3.0, seed=4)
    init = analytic(rig, sk, keys)
    i = sk.index("RightForeArm")
    init = [Pose(sk, p.frame, p.root, p.quats, {**p.provenance, "RightForeArm": HAND_SET})
            for p in init]
    res = constrained_solve(sk, rig, keys, init)
    for a, b in zip(init, res.poses, strict=True):
        assert np.allclose(a.quats[i], b.quats[i], atol=1e-12)
        assert b.provenance["RightForeArm"] == HAND_SET


def test_robust_loss_shrugs_off_a_misclick(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:15], roots[:15], quats[:15], 1.0, seed=5)
    bad = []
    for k in keys:  # the left knee clicked 60 px off in the front view
        front = dict(k.segments["front"])
        front["LeftLeg"] = front["LeftLeg"] + np.array([[60.0, -30.0], [0.0, 0.0]])
        bad.append(TraceKey(k.frame, {**k.segments, "front": front}, k.twist, k.root))
    init = analytic(rig, sk, bad)
    l2 = constrained_solve(sk, rig, bad, init, ConstrainedParams(loss="l2"))
    for loss in ("huber", "cauchy"):
        rob = constrained_solve(sk, rig, bad, init, ConstrainedParams(loss=loss))
        assert direction_errors(sk, rob.poses, quats[:15]).mean() < \
            direction_errors(sk, l2.poses, quats[:15]).mean()


def test_missing_view_and_link_still_solve(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:6], roots[:6], quats[:6], 1.0, seed=6)
    k0 = keys[2]
    side = {n: s for n, s in k0.segments["side"].items() if n != "LeftForeArm"}
    keys[2] = TraceKey(k0.frame, {**k0.segments, "side": side}, k0.twist, {})
    res = constrained_solve(sk, rig, keys, analytic(rig, sk, keys))
    assert all(np.isfinite(p.quats).all() and np.isfinite(p.root).all() for p in res.poses)
    assert direction_errors(sk, res.poses, quats[:6])[2].max() < 30.0


def test_rejects_keys_without_initial_pose(walk05) -> None:
    sk, frames, roots, quats = walk05
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:3], roots[:3], quats[:3], 0.0)
    with pytest.raises(ValueError, match="no initial pose"):
        constrained_solve(sk, rig, keys, analytic(rig, sk, keys[:2]))
    with pytest.raises(ValueError, match="unknown loss"):
        constrained_solve(sk, rig, keys, analytic(rig, sk, keys), ConstrainedParams(loss="x"))


def test_three_calibrated_views_with_lens_distortion(walk05) -> None:
    """Any calibrated rig: three cameras, one with barrel distortion (the fit runs on
    undistorted pixels)."""
    import cv2

    from nodes.anim.camera import Camera, orbit_camera
    from nodes.anim.rig import CameraRig

    sk, frames, roots, quats = walk05
    bent = orbit_camera("side", 90.0)
    bent = Camera(bent.name, bent.K, bent.R, bent.t, bent.size, np.array([-0.08, 0.01, 0, 0, 0]))
    rig = CameraRig("calibrated", (orbit_camera("front", 0.0), bent, orbit_camera("back", 200.0)))
    keys = []
    for f, r, q in zip(frames[:8], roots[:8], quats[:8], strict=True):
        k = ideal_trace_key(rig, sk, int(f), r, q)
        j, t = forward_kinematics(sk, r, q, with_tips=True)
        ends = np.stack([j[0, sk.link_indices], t[0, sk.link_indices]], axis=1).reshape(-1, 3)
        rvec = cv2.Rodrigues(bent.R)[0]
        px = cv2.projectPoints(ends, rvec, bent.t, bent.K, bent.dist)[0].reshape(-1, 2, 2)
        root = cv2.projectPoints(j[0, :1], rvec, bent.t, bent.K, bent.dist)[0].reshape(2)
        segs = {**k.segments, "side": dict(zip(sk.links, px, strict=True))}
        keys.append(TraceKey(k.frame, segs, k.twist, {**k.root, "side": root}))
    init = analytic(rig, sk, keys)
    res = constrained_solve(sk, rig, keys, init)
    assert direction_errors(sk, res.poses, quats[:8]).max() < 1e-4
    assert res.rms_px.max() < 1e-3


def test_figure_scale_of_a_bigger_actor() -> None:
    """The actor is 10% bigger than the skeleton: the scale is measured from the traced
    lengths and the bones of the fit are the skeleton's times it."""
    import dataclasses

    from nodes.anim.skeleton import Skeleton
    from nodes.rotoscope.constrained_fit import estimate_scale

    sk = humanoid17()
    big = Skeleton("big", tuple(dataclasses.replace(
        j, offset=tuple(1.1 * np.array(j.offset)),
        end_site=None if j.end_site is None else tuple(1.1 * np.array(j.end_site)))
        for j in sk.joints))
    rng = np.random.default_rng(8)
    quats = Rotation.from_euler("ZXY", rng.uniform(-30, 30, (5 * 17, 3)), degrees=True) \
        .as_quat().reshape(5, 17, 4)
    roots = np.tile([0.0, 1.0, 0.0], (5, 1))
    rig = two_view_rig("perspective")
    keys = noisy(rig, big, np.arange(5), roots, quats, 0.0)
    scale = estimate_scale(rig, sk, keys)
    assert scale == pytest.approx(1.1)
    init = analytic(rig, sk, keys)  # a skeleton-size figure at the traced joints: off
    res = constrained_solve(sk, rig, keys, init, ConstrainedParams(scale=scale))
    assert direction_errors(sk, res.poses, quats).max() < 1e-3
    assert res.rms_px.max() < 1e-3 < res.rms_px_start.min()
