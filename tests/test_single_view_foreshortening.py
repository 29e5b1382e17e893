"""Foreshortening: a turned character projected back into the picture plane (§4.2, app. C)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_path_walk import pose_points, side_trace_key, walk_poses

from nodes.anim.trace import TraceKey
from nodes.rotoscope.foreshortening import (
    brute_force_depth,
    correct_key,
    correction_matrix,
    cube_rotation,
    lost_depth,
    stack_rotation,
    trivial_correction,
    unforeshorten,
)
from nodes.rotoscope.single_view import solve_single_view

ANGLES = [(20.0, 35.0, 10.0), (-30.0, 25.0, -40.0), (45.0, -50.0, 90.0), (10.0, 60.0, 0.0)]


def foreshortened_key(pose, m: Rotation, px: float = 200.0, centre=(640.0, 360.0)) -> TraceKey:
    """What the camera sees of a side-on pose whose plane is turned by M.

    The character's plane coordinates are (a, b) = (world z, world y), v up."""
    skel = pose.skeleton
    pos, tips = pose_points(pose)

    def screen(p: np.ndarray) -> np.ndarray:
        rel = p - pose.root
        uvn = m.apply(np.array([rel[2], rel[1], rel[0]]))  # world x is the plane's depth
        return np.asarray(centre) + px * np.array([uvn[0], -uvn[1]])

    segs = {n: np.array([screen(pos[skel.index(n)]), screen(tips[skel.index(n)])])
            for n in skel.links}
    return TraceKey(frame=pose.frame, segments={"side": segs}, root={"side": np.array(centre)})


def vectors(key: TraceKey) -> dict[str, np.ndarray]:
    return {k: s[1] - s[0] for k, s in key.segments["side"].items()}


@pytest.mark.parametrize("lam,beta,alpha", ANGLES)
def test_known_pose_is_corrected_back_to_the_planar_pose(lam, beta, alpha):
    pose = walk_poses(np.array([6]))[6]
    m = cube_rotation(lam, beta, alpha)
    seen = foreshortened_key(pose, m)
    fixed = correct_key(seen, m)
    truth = side_trace_key(pose, centred=False)
    got, want = vectors(fixed), vectors(truth)
    for link in want:
        np.testing.assert_allclose(got[link], want[link], atol=1e-6)
    # and the single-view solve of the corrected trace is the pose again
    solved = solve_single_view(fixed, pose.skeleton, "side")
    err = (Rotation.from_quat(solved.pose.quats).inv() * Rotation.from_quat(pose.quats))
    assert err.magnitude().max() < 1e-6
    # the uncorrected trace would solve wrongly
    wrong = solve_single_view(seen, pose.skeleton, "side")
    bad = (Rotation.from_quat(wrong.pose.quats).inv() * Rotation.from_quat(pose.quats))
    assert bad.magnitude().max() > np.radians(1.0)


@pytest.mark.parametrize("lam,beta,alpha", ANGLES)
def test_closed_form_depth_matches_the_brute_force_search(lam, beta, alpha):
    m = cube_rotation(lam, beta, alpha)
    rng = np.random.default_rng(int(abs(lam * beta)))
    for _ in range(20):
        a, b = rng.normal(size=2)
        uvn = m.apply([a, b, 0.0])  # a segment in the character's plane, turned
        uv = uvn[:2]
        n = float(lost_depth(uv, m))
        assert n == pytest.approx(uvn[2], abs=1e-12)
        mag = float(np.hypot(*uv))
        if abs(n) / mag > 3.9:
            continue  # beyond the search range
        assert abs(brute_force_depth(uv, m) - n) <= 0.001 * mag / 2 + 1e-12
        np.testing.assert_allclose(unforeshorten(uv, m), [a, b], atol=1e-12)


@pytest.mark.parametrize("lam,beta,alpha", [(0.0, 40.0, 25.0), (35.0, 0.0, -60.0),
                                            (0.0, 0.0, 30.0)])
def test_trivial_case_is_the_general_case(lam, beta, alpha):
    m = cube_rotation(lam, beta, alpha)
    uv = np.random.default_rng(0).normal(size=(10, 2))
    np.testing.assert_allclose(trivial_correction(uv, lam, beta, alpha), unforeshorten(uv, m),
                               atol=1e-12)
    np.testing.assert_allclose(uv @ correction_matrix(m).T, unforeshorten(uv, m), atol=1e-12)
    with pytest.raises(ValueError, match="zero"):
        trivial_correction(uv, 10.0, 10.0, 0.0)


def test_the_stack_keeps_the_order_entered():
    a = stack_rotation([["v", 30.0], ["u", 20.0]])
    b = stack_rotation([["u", 20.0], ["v", 30.0]])
    assert (a.inv() * b).magnitude() > 1e-3  # order matters
    expect = Rotation.from_rotvec([np.radians(20.0), 0, 0]) * \
        Rotation.from_rotvec([0, np.radians(30.0), 0])
    assert (a.inv() * expect).magnitude() < 1e-12
    with pytest.raises(ValueError, match="axis"):
        stack_rotation([["w", 10.0]])
    with pytest.raises(ValueError, match="edge-on"):
        lost_depth(np.array([1.0, 0.0]), cube_rotation(0.0, 90.0, 0.0))
