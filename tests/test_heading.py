"""Twist entered as a world heading: converted exactly to the local twist, both ways."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation
from skeleton_files import noiseless_segments, random_quats

from nodes.anim import world_rotations
from nodes.anim.heading import heading_of, twist_for_heading
from nodes.anim.rotations import link_twists
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey
from nodes.rotoscope.analytic_solve import solve_keys

TWIST_LINKS = ("Hips", "Spine", "Chest", "Neck", "Head")


def test_heading_conventions() -> None:
    assert np.allclose(heading_of(Rotation.identity(1).as_quat()), 0.0)
    left = Rotation.from_euler("Y", [90.0], degrees=True).as_quat()  # front +Z -> +X
    assert np.allclose(heading_of(left), 90.0)


def test_heading_twist_round_trip_through_the_solve() -> None:
    sk = humanoid17()
    K = 20
    quats = random_quats(sk, K, seed=7, deg=35.0)
    roots = np.tile(sk.rest_positions[0], (K, 1))
    world = world_rotations(sk, quats)
    segs = noiseless_segments(sk, roots, quats)
    idx = [sk.index(n) for n in TWIST_LINKS]
    for k, s in enumerate(segs):  # the animator's reading: headings only, no local twist
        s.heading.update({n: float(heading_of(world[k, i])[0]) for n, i in
                          zip(TWIST_LINKS, idx, strict=True)})
    for aim in ("segment", "tip"):
        poses = solve_keys(sk, segs, aim=aim)
        q = np.array([p.quats for p in poses])
        got = link_twists(sk, q)[:, idx]
        want = link_twists(sk, quats)[:, idx]
        assert np.abs((got - want + 180) % 360 - 180).max() < 1e-6  # local twist recovered
        w = world_rotations(sk, q)
        h = np.array([[heading_of(w[k, i])[0] for i in idx] for k in range(K)])
        hw = np.array([[heading_of(world[k, i])[0] for i in idx] for k in range(K)])
        assert np.abs((h - hw + 180) % 360 - 180).max() < 1e-6


def test_heading_inverse_is_exact_on_random_links() -> None:
    rng = np.random.default_rng(3)
    N = 500
    parent = Rotation.from_rotvec(rng.normal(0, 0.4, (N, 3)))
    swing = Rotation.from_rotvec(rng.normal(0, 0.3, (N, 3))).as_quat()
    axis = np.array([0.0, 1.0, 0.0])
    want = rng.uniform(-180, 180, N)
    theta, exact = twist_for_heading(parent, swing, axis, want)
    assert exact.all()
    world = parent * Rotation.from_quat(swing) * Rotation.from_rotvec(
        np.deg2rad(theta)[:, None] * axis)
    got = heading_of(world.as_quat())
    assert np.abs((got - want + 180) % 360 - 180).max() < 1e-9


def test_trace_format_keeps_heading() -> None:
    key = TraceKey(3, {"front": {"Chest": [[0, 0], [0, -10]]}}, heading={"Chest": 30.0})
    back = TraceKey.from_dict(key.to_dict())
    assert back.heading == {"Chest": 30.0} and back == key
    assert TraceKey(3, key.segments) != key
