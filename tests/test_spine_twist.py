"""A spine's twist between the pelvis and chest the traces show, shared evenly by its
segments (nodes/rotoscope/spine_twist.py): the chains on every family, the world pose
untouched, held joints left alone, and the hidden segments' error through the solve."""

from __future__ import annotations

import numpy as np
import pytest
import solve_runs as sr
from motion_cases import all_cases
from scipy.spatial.transform import Rotation

from nodes.anim.motion import forward_kinematics, world_rotations
from nodes.anim.rotations import twist_angles
from nodes.rotoscope.spine_twist import chains, split_spine_twist


@pytest.fixture(scope="module")
def cases():
    return {c.name: c for c in all_cases()}


@pytest.mark.parametrize("name, want", [
    ("walk_05_01", [("LowerBack", "Spine", "Spine1")]),
    ("walk_05_01_kick_left_cmu31_asf", [("lowerback", "upperback", "thorax")]),
    ("walk_02_01", [("abdomen", "chest")]),
    ("kick_punch", [("Spine", "Chest")])])
def test_every_family_has_its_spine_chain(cases, name, want):
    sk = cases[name].skeleton
    got = [tuple(sk.names[i] for i in ch.links) for ch in chains(sk)]
    assert got == want
    shown, hidden = sr.twist_links(sk)  # the tests' own reading of what the traces show
    for ch in chains(sk):
        assert ch.links[-1] in shown and set(ch.links[:-1]) <= set(hidden)


def _all_in_the_top(sk, quats):
    """The fits' convention: the chain's middle segments at zero twist, the top link
    taking the rest (same world pose)."""
    q = quats.copy()
    W = world_rotations(sk, q)
    for ch in chains(sk):
        for i in ch.links[:-1]:
            r = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
            t = twist_angles(q[:, i], r)
            q[:, i] = (Rotation.from_quat(q[:, i]) * Rotation.from_rotvec(
                -np.deg2rad(t)[:, None] * r)).as_quat()
            Wn = world_rotations(sk, q)
            for c in sk.child_lists[i]:
                q[:, c] = (Rotation.from_quat(Wn[:, i]).inv()
                           * Rotation.from_quat(W[:, c])).as_quat()
    return q


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01"])
def test_the_share_is_even_and_the_world_pose_stays(cases, name):
    case = cases[name].head(10)
    sk = case.skeleton
    top = _all_in_the_top(sk, case.quats)
    got = split_spine_twist(sk, top, np.zeros(top.shape[:2], bool))
    a = forward_kinematics(sk, case.roots, top, with_tips=True)
    b = forward_kinematics(sk, case.roots, got, with_tips=True)
    assert np.abs(a[0] - b[0]).max() < 1e-12 and np.abs(a[1] - b[1]).max() < 1e-12
    wa, wb = world_rotations(sk, top), world_rotations(sk, got)
    for ch in chains(sk):
        tip = ch.links[-1]  # the shown link keeps its world rotation, twist and all
        err = (Rotation.from_quat(wa[:, tip]).inv() * Rotation.from_quat(wb[:, tip])).magnitude()
        assert err.max() < 1e-9
        tw = [twist_angles(got[:, i], sk.tip_offsets[i]) for i in ch.links]
        for t in tw[1:-1]:
            assert np.allclose(t, tw[0], atol=1e-9)
        assert np.abs(tw[0]).max() > 0.5  # the clip does turn its spine
        assert np.allclose(tw[-1], tw[0], atol=0.5)  # the top takes about its share too


def test_held_joints_keep_their_chain(cases):
    case = cases["walk_05_01"].head(4)
    sk = case.skeleton
    top = _all_in_the_top(sk, case.quats)
    held = np.zeros(top.shape[:2], bool)
    held[1, sk.index("Spine1")] = True  # a twist entered on the chest at key 1
    got = split_spine_twist(sk, top, held)
    assert np.array_equal(got[1], top[1])
    assert not np.allclose(got[2, sk.index("LowerBack")], top[2, sk.index("LowerBack")])


@pytest.mark.parametrize("name, tol", [("walk_05_01", 0.6), ("walk_02_01", 1.5)])
def test_noiseless_solve_shares_the_hidden_spine_twist(cases, name, tol):
    """No twist entered: the middle segments' world orientation comes within `tol` of the
    truth (they were 1-3.5° off on average with the chest taking all the twist: CMU's
    Spine 2.7°, Daz's abdomen 3.5°); the true split is not even, so not exact."""
    case = cases[name].head(8)
    keys = sr.trace_keys(case, sr.rig(4.0), 0.0, twist=False)
    run = sr.run_methods(case.skeleton, sr.rig(4.0), keys,
                         ("constrained+temporal",))["constrained+temporal"]
    middle = [i for ch in chains(case.skeleton) for i in ch.links[:-1]]
    assert sr.orientation_errors(case, run.poses, middle).mean(axis=0).max() <= tol


def test_a_chain_from_a_reference_root_keeps_the_pose(tmp_path):
    """MotionBuilder's Reference (a zero-offset root under the hips): the hidden twist run
    began at the root, whose parent (-1) was read as the last joint's frame (NaN), and the
    constrained solve handed on zero quaternions for the root and the hips ("interpolate:
    Found zero norm quaternions"). The root's chain stands on the world's frame."""
    from skeleton_files import reference_rooted, rest_bvh

    from nodes.anim import humanoid17
    from nodes.rotoscope.skeleton import load_skeleton

    p = tmp_path / "mobu.bvh"
    p.write_text(reference_rooted(rest_bvh(humanoid17())))
    sk, _ = load_skeleton("bvh", str(p))
    assert sk.names[:2] == ["reference", "Hips"] and chains(sk)[0].links[0] == 0
    rng = np.random.default_rng(2)
    q = Rotation.from_rotvec(rng.normal(0, 0.4, (6 * len(sk), 3))).as_quat().reshape(6, -1, 4)
    got = split_spine_twist(sk, q, np.zeros(q.shape[:2], bool))
    assert np.isfinite(got).all() and np.allclose(np.linalg.norm(got, axis=-1), 1.0)
    roots = rng.normal(0, 1, (6, 3))
    a = forward_kinematics(sk, roots, q, with_tips=True)
    b = forward_kinematics(sk, roots, got, with_tips=True)
    assert np.abs(a[0] - b[0]).max() < 1e-9 and np.abs(a[1] - b[1]).max() < 1e-9
