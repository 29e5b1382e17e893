"""forward_kinematics(only=...): the joints asked for (and their ancestors) bit for bit."""

import numpy as np
import pytest

from nodes.anim import Clip, forward_kinematics, humanoid17, world_rotations
from nodes.anim.mannequin import ankle_capsules, guess_feet, lowest_point
from nodes.editing.floor_contact import sole_heights
from nodes.rotoscope.footholds import default_feet, foot_points


def _motion(F, seed=0):
    sk = humanoid17()
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(F, len(sk), 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return sk, rng.normal(size=(F, 3)), q


def _with_ancestors(sk, only: list[int]) -> list[int]:
    """The joints in `only` and every ancestor of theirs, in index order."""
    need: set[int] = set()
    for j in only:
        while j >= 0:
            need.add(j)
            j = int(sk.parents[j])
    return sorted(need)


@pytest.mark.parametrize("F", [1, 2, 57])
@pytest.mark.parametrize("only", [[0], [13, 16], [16], [4, 7, 10], list(range(17))])
def test_only_places_the_joints_and_ancestors_as_the_whole_skeleton_does(F, only):
    sk, root, q = _motion(F, F)
    pos, tips = forward_kinematics(sk, root, q, with_tips=True)
    got_pos, got_tips = forward_kinematics(sk, root, q, with_tips=True, only=only)
    need = _with_ancestors(sk, only)
    assert got_pos[:, need].tobytes() == pos[:, need].tobytes()
    assert got_tips[:, only].tobytes() == tips[:, only].tobytes()
    rest = [j for j in range(len(sk)) if j not in need]
    assert np.isnan(got_pos[:, rest]).all()
    world = world_rotations(sk, q, only)
    assert forward_kinematics(sk, root, q, world=world, only=only)[:, need].tobytes() \
        == pos[:, need].tobytes()


def test_sole_heights_and_foot_points_are_the_whole_skeletons():
    sk, root, q = _motion(40, 3)
    rng = np.random.default_rng(4)
    clip = Clip(sk, 30.0, root, rng.uniform(-170, 170, size=(40, len(sk), 3)))
    feet = guess_feet(sk)
    pos = forward_kinematics(sk, clip.root, clip.quats)
    world = world_rotations(sk, clip.quats)
    want = np.stack([lowest_point(ankle_capsules(sk, [f]), pos, world) for f in feet], 1)
    assert sole_heights(clip, feet).tobytes() == want.tobytes()
    ft = default_feet(sk)
    joints, tips = forward_kinematics(sk, root, q, with_tips=True)
    idx = [sk.index(f) for f in ft]
    want = np.stack([joints[:, idx], tips[:, idx]], axis=2)
    assert foot_points(sk, root, q, ft).tobytes() == want.tobytes()


@pytest.mark.parametrize("only", [[13, 16], [0], [9]])
def test_quats_of_a_few_joints_are_the_whole_clips(only):
    sk, root, _ = _motion(30, 8)
    rng = np.random.default_rng(8)
    ch = rng.uniform(-200, 200, size=(30, len(sk), 3))
    part = Clip(sk, 30.0, root, ch).quats_of(only)
    whole = Clip(sk, 30.0, root, ch).quats
    need = _with_ancestors(sk, only)
    assert part[:, need].tobytes() == whole[:, need].tobytes()
    assert np.isnan(part[:, [j for j in range(len(sk)) if j not in need]]).all()
    made = Clip(sk, 30.0, root, ch)
    q = made.quats  # made already: those are given
    assert made.quats_of(only) is q


def _plant_offsets_loop(points, support):
    """footholds.plant_offsets as a loop over the keys."""
    from nodes.rotoscope import footholds
    K = points.shape[0]
    pivot, _ = footholds._pivots(points, support)
    offset = np.zeros((K, 3))
    acc = np.zeros(3)
    for k in range(1, K):
        f, p = support[k], pivot[k]
        if support[k - 1] == f:
            acc = acc - (points[k, f, p] - points[k - 1, f, p]) * footholds.HORIZONTAL
        offset[k] = acc
    return offset


@pytest.mark.parametrize("K", [0, 1, 2, 3, 50])
def test_plant_offsets_are_the_running_loops(K):
    from nodes.rotoscope.footholds import plant_offsets, support_feet
    rng = np.random.default_rng(K)
    pts = rng.normal(size=(K, 2, 2, 3)) * 0.1
    pts[::4] = 0.0  # zeros: signs of zero kept as the loop's
    support = support_feet(pts, 0.02) if K else np.zeros(0, int)
    got = plant_offsets(pts, support)
    assert got.shape == (K, 3)
    assert got.tobytes() == _plant_offsets_loop(pts, support).tobytes()


@pytest.mark.parametrize("F", [2, 7, 476])
def test_a_frame_placed_alone_is_the_same_frame_placed_with_its_clip(F):
    """A chunk of a split shot places its poses with other poses than the whole shot
    does: each frame's joints and tips must not depend on what is placed beside it."""
    sk, root, q = _motion(F, 11)
    pos, tips = forward_kinematics(sk, root, q, with_tips=True)
    for f in (0, F // 2, F - 1):
        one_pos, one_tips = forward_kinematics(sk, root[f], q[f], with_tips=True)
        assert one_pos[0].tobytes() == pos[f].tobytes()
        assert one_tips[0].tobytes() == tips[f].tobytes()
    half = forward_kinematics(sk, root[F // 2:], q[F // 2:])
    assert half.tobytes() == pos[F // 2:].tobytes()


def test_bounding_volume_scale_places_its_poses_as_one_at_a_time():
    from nodes.anim.motion import Pose
    from nodes.rotoscope.bounding_volume_scale import pose_figure, pose_figures
    sk, root, q = _motion(30, 5)
    poses = [Pose(sk, f, root[f], q[f]) for f in range(30)]
    for got, pose in zip(pose_figures(poses), poses, strict=True):
        want = pose_figure(pose)
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
