"""Velocity and trajectory curves for a single-view figure (thesis §4.0, §4.3)."""

from __future__ import annotations

import numpy as np
import pytest
from test_path_walk import STANCE, planted, side_trace_key, walk_poses

from nodes.anim import PoseSet
from nodes.anim.velocity import Velocity, velocity_from_poses
from nodes.rotoscope.velocity_curve import (
    floor_heights,
    place_roots,
    velocity_from_arrows,
    velocity_from_trajectory,
)

KEYS = np.arange(0, 61, 3)
PX = 200.0  # pixels per metre of the synthetic drawings


def in_place(poses: dict) -> PoseSet:
    """Keyframe drawings carry no travel: the figure is drawn on the spot."""
    from nodes.anim import Pose

    return PoseSet({k: Pose(p.skeleton, k, p.root * [1.0, 1.0, 0.0], p.quats)
                    for k, p in poses.items()})


def test_velocity_from_the_poses_with_the_support_foot_fixed():
    truth = walk_poses(KEYS)
    vel = velocity_from_poses(in_place(truth))
    z = np.array([p.root[2] for p in truth.values()])
    np.testing.assert_allclose(vel.distance, z - z[0], atol=1e-9)
    np.testing.assert_allclose(vel.height, [p.root[1] for p in truth.values()], atol=1e-9)
    steps = np.diff(vel.distance)
    assert steps.max() / steps.min() > 1.1  # the speed is not constant (Fig. 4.6)
    assert set(vel.support) == {"LeftFoot", "RightFoot"}


def support_at(frame: int) -> str:
    """The foot planted over [frame, frame + 3]; at a double support the newer one."""
    ph = np.array([frame, frame + 3]) / 30.0
    right = planted(ph, 0.5).all()
    left = planted(ph, 0.0).all()
    if left and right:
        return "RightFoot" if (frame / 30.0 - 0.5) % 1.0 < (frame / 30.0) % 1.0 else "LeftFoot"
    return "LeftFoot" if left else "RightFoot"


def test_velocity_from_tracking_arrows_of_a_known_walk():
    truth = walk_poses(KEYS)
    skel = next(iter(truth.values())).skeleton
    feet = [support_at(int(k)) for k in KEYS]
    assert len(set(feet)) == 2  # the support changes hands along the way
    u, origin = [], []
    for k, foot in zip(KEYS, feet, strict=True):
        key = side_trace_key(truth[int(k)], px_per_m=PX)  # drawn centred on the page
        seg = key.segments["side"][foot]
        u.append(seg[0][0])  # the arrow points at the ankle
        origin.append(key.root["side"][0])
    vel = velocity_from_arrows(KEYS, np.array(u), feet, np.array(origin), 1 / PX, 1.0,
                               poses=in_place(truth))
    z = np.array([p.root[2] for p in truth.values()])
    np.testing.assert_allclose(vel.distance, z - z[0], atol=1e-9)
    assert skel.name == "humanoid17"
    with pytest.raises(ValueError, match="connect the poses"):
        velocity_from_arrows(KEYS, np.array(u), feet, np.array(origin), 1 / PX, 1.0)


def test_floor_line_gives_the_height():
    truth = walk_poses(KEYS)
    rows = [side_trace_key(p, px_per_m=PX).root["side"][1] for p in truth.values()]
    # world y = 0 projects to image row 360
    h = floor_heights(np.array(rows), 360.0, 1 / PX)
    np.testing.assert_allclose(h, [p.root[1] for p in truth.values()], atol=1e-9)


def test_trajectory_marks_at_uniform_intervals():
    truth = walk_poses(np.arange(0, 61))
    marks_at = np.arange(0, 61, 5)  # uniform, and not at every keyframe
    marks = np.array([side_trace_key(truth[int(f)], centred=False, px_per_m=PX).root["side"]
                      for f in marks_at])
    vel = velocity_from_trajectory(KEYS, marks_at, marks, 1 / PX, 1.0, floor_v=360.0)
    z = np.array([truth[int(k)].root[2] for k in KEYS])
    y = np.array([truth[int(k)].root[1] for k in KEYS])
    at_marks = np.isin(KEYS, marks_at)
    np.testing.assert_allclose(vel.distance[at_marks], (z - z[0])[at_marks], atol=1e-9)
    np.testing.assert_allclose(vel.height[at_marks], y[at_marks], atol=1e-9)
    # in between, the spline through marks 5 frames apart follows the 15-frame bob
    assert np.abs(vel.distance - (z - z[0])).max() < 6e-3
    assert np.abs(vel.height - y).max() < 6e-3


def test_velocity_value_and_placing_roots():
    vel = Velocity(np.array([0, 10, 20]), np.array([0.0, 0.4, 1.2]), 30.0,
                   np.array([0.9, 0.92, 0.9]))
    fine = vel.distance_at(np.linspace(0, 20, 81))
    assert np.all(np.diff(fine) >= -1e-12)  # monotone between keys
    assert vel.stride == pytest.approx(1.2)
    assert vel.speed_at(10.0) > 0
    poses = in_place(walk_poses(np.array([0, 10, 20])))
    placed = place_roots(poses, vel)
    np.testing.assert_allclose([p.root[2] for p in placed.values()], [0.0, 0.4, 1.2])
    np.testing.assert_allclose([p.root[1] for p in placed.values()], [0.9, 0.92, 0.9])
    with pytest.raises(ValueError, match="increase"):
        Velocity(np.array([0, 0]), np.array([0.0, 1.0]))
    assert STANCE == 0.6
