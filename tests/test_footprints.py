"""Footprints: contacts, penetrations, foot locking and the top-down plot (thesis §4.4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_path_map import circle
from test_path_walk import STRIDE, walk_clip

from nodes.anim import Clip
from nodes.anim.path import Path
from nodes.editing.footprint_plots import footprint_figure, plot_footprints
from nodes.editing.footprints import (
    find_footprints,
    lock_feet,
    planar_turn,
    plant_drift,
    planted_mask,
    stance_twist,
)
from nodes.editing.path_map import map_to_path

FEET = ("LeftFoot", "RightFoot")


def body_yaw(clip: Clip) -> np.ndarray:
    """Degrees the root joint's +Z is turned about +Y, unwrapped over the frames."""
    fwd = Rotation.from_quat(clip.quats[:, 0]).apply([0.0, 0.0, 1.0])
    return np.degrees(np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2])))


def test_straight_walk_footprints_alternate_at_the_stride_length():
    clip = walk_clip(4.0)
    prints = find_footprints(clip)
    sides = [p.side for p in prints.prints]
    assert len(prints.prints) >= 8
    assert all(a != b for a, b in zip(sides, sides[1:], strict=False))
    for foot in ("LeftFoot", "RightFoot"):
        z = np.array([p.position[1] for p in prints.of(foot)])
        np.testing.assert_allclose(np.diff(z), STRIDE, atol=1e-9)
        x = np.array([p.position[0] for p in prints.of(foot)])
        assert np.all(np.sign(x) == (1 if foot == "LeftFoot" else -1))
    left, right = prints.of("LeftFoot"), prints.of("RightFoot")
    assert abs(right[0].position[1] - left[0].position[1]) == pytest.approx(STRIDE / 2, abs=1e-9)
    assert all(abs(p.heading) < 1e-9 for p in prints.prints)
    # The swing foot lands and lifts with vertical speed, so the cubic in-betweens dip a
    # little under the floor next to touch-down and lift-off: only finer steps see it.
    assert prints.penetrations
    for pen in prints.penetrations:
        assert pen.between_frames and pen.depth < 0.005
        assert any(min(abs(p.start - pen.frame), abs(p.end - pen.frame)) < 1.0
                   for p in prints.of(pen.foot))


def test_footprints_follow_the_path_tangent():
    m = map_to_path(walk_clip(1.0), circle(), max_turn_rate=0)
    prints = find_footprints(m.clip, path=circle())
    for p in prints.prints:
        x, z = p.position
        # the heading is along the circle (centre (0, 3)): normal to the radius
        radial = np.array([x, z - 3.0])
        tangent = np.array([np.sin(np.radians(p.heading)), np.cos(np.radians(p.heading))])
        assert abs(radial @ tangent) / np.linalg.norm(radial) < 0.03


def test_penetration_between_frames_is_caught():
    clip = walk_clip(1.0)
    # Push the root down 2 cm for one frame: the feet go through the floor around it.
    root = clip.root.copy()
    root[10, 1] -= 0.02
    prints = find_footprints(clip.replace(root=root), substeps=8)
    assert prints.penetrations
    worst = max(prints.penetrations, key=lambda p: p.depth)
    assert abs(worst.frame - 10) < 1.0 and worst.depth == pytest.approx(0.02, abs=3e-3)
    assert worst.time == pytest.approx(worst.frame / 30.0)


@pytest.mark.parametrize("scale,path", [
    (1.3, Path(np.array([[0.0, 0.0], [0.0, 8.0]]))),
    (0.8, Path(np.array([[0.0, 0.0], [0.5, 3.0], [2.5, 5.5], [5.0, 6.5]]))),
])
def test_lock_feet_stops_sliding(scale, path):
    m = map_to_path(walk_clip(1.0), path, stride_scale=scale)
    prints = find_footprints(m.clip, path=path)
    before = plant_drift(m.clip, prints)
    assert before > 0.05  # the scaled stride makes the planted feet skate
    fixed = lock_feet(m.clip, prints)
    after = find_footprints(fixed, path=path)
    assert len(after.prints) == len(prints.prints)
    assert plant_drift(fixed, after) < 0.01
    # the correction is gentle: the root never jumps between frames
    step = np.linalg.norm(np.diff(fixed.root[:, [0, 2]], axis=0), axis=1)
    assert step.max() < 2.0 * np.linalg.norm(np.diff(m.clip.root[:, [0, 2]], axis=0),
                                             axis=1).max()


def test_straight_lock_is_a_pure_translation():
    path = Path(np.array([[0.0, 0.0], [0.0, 8.0]]))
    m = map_to_path(walk_clip(1.0), path, stride_scale=1.3)
    prints = find_footprints(m.clip, path=path)
    fixed = lock_feet(m.clip, prints)
    np.testing.assert_allclose(fixed.channels, m.clip.channels, atol=1e-9)  # no yaw needed
    np.testing.assert_allclose(fixed.root, lock_feet(m.clip, prints, turn=False).root,
                               atol=1e-12)


def test_planar_turn_recovers_a_rigid_yaw():
    rng = np.random.default_rng(3)
    for k in (2, 3, 5):
        a = rng.normal(size=(k, 2))
        psi = rng.uniform(-3.0, 3.0)
        turned = Rotation.from_rotvec([0.0, psi, 0.0]).apply(np.insert(a, 1, 0.0, axis=1))
        b = turned[:, [0, 2]] + rng.normal(size=2)
        assert planar_turn(a, b) == pytest.approx(psi, abs=1e-12)


def test_stance_twist_holds_the_landing_heading_and_returns_in_swing():
    heading = np.radians(np.arange(40) * 0.8)  # the body (and foot) turns steadily
    down = np.zeros(40, dtype=bool)
    down[0:18] = down[30:40] = True
    twist = stance_twist(heading, down)
    held = heading + twist
    np.testing.assert_allclose(held[0:18], heading[0], atol=1e-12)
    np.testing.assert_allclose(held[30:40], heading[30], atol=1e-12)
    swing = held[17:31]  # the foot turns on to its next heading without overshoot
    assert np.all(np.diff(swing) >= -1e-12) and swing.max() <= heading[30] + 1e-12


@pytest.mark.parametrize("scale", [1.0, 1.3])
def test_lock_feet_holds_both_feet_on_a_3m_circle(scale):
    path = circle(3.0)
    m = map_to_path(walk_clip(1.0), path, stride_scale=scale)
    prints = find_footprints(m.clip, path=path)
    assert plant_drift(m.clip, prints) > 0.02
    # the heading turns the two planted feet apart: a root translation cannot hold both
    assert plant_drift(lock_feet(m.clip, prints, turn=False), prints) > 0.015
    fixed = lock_feet(m.clip, prints)
    after = find_footprints(fixed, path=path)
    assert [(p.foot, p.start, p.end) for p in after.prints] == \
        [(p.foot, p.start, p.end) for p in prints.prints]
    assert plant_drift(fixed, after) < 0.01
    # the toes do not pivot either: each planted foot keeps the heading it landed with
    assert plant_drift(m.clip, prints, at="toe") > 0.04
    assert plant_drift(lock_feet(m.clip, prints, hold_heading=False), prints, at="toe") > 0.02
    assert plant_drift(fixed, after, at="toe") < 0.01
    # only the root joint turns, by a couple of degrees, and smoothly; the feet twist
    skel = fixed.skeleton
    moved = np.flatnonzero(np.abs(fixed.channels - m.clip.channels).max(axis=(0, 2)) > 1e-9)
    assert set(moved) == {0, skel.index("LeftFoot"), skel.index("RightFoot")}
    turn = body_yaw(fixed) - body_yaw(m.clip)
    assert 0.5 < np.abs(turn).max() < 3.0
    assert np.abs(np.diff(turn)).max() < 1.2
    # with both feet down the body holds its heading (the feet cannot turn under it)
    both = planted_mask(after, FEET, fixed.n_frames).all(axis=1)
    yaw_step = np.abs(np.diff(body_yaw(fixed)))
    assert yaw_step[both[1:] & both[:-1]].max() < 1e-6
    step = np.linalg.norm(np.diff(fixed.root[:, [0, 2]], axis=0), axis=1)
    assert step.max() < 1.5 * np.linalg.norm(np.diff(m.clip.root[:, [0, 2]], axis=0),
                                             axis=1).max()
    if scale == 1.0:  # a scaled stride drifts off the path: the locked feet set the pace
        radius = np.linalg.norm(fixed.root[:, [0, 2]] - [0.0, 3.0], axis=1)
        assert np.abs(radius - 3.0).max() < 0.05


def test_top_down_png(tmp_path):
    path = circle()
    m = map_to_path(walk_clip(1.0), path)
    prints = find_footprints(m.clip, path=path)
    out = plot_footprints(prints, tmp_path / "steps.png", path, m.clip)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp.png"))


def test_plot_has_a_left_right_legend_and_is_seen_from_above():
    import matplotlib.pyplot as plt

    path = Path(np.array([[0.0, 0.0], [0.0, 4.0]]))
    m = map_to_path(walk_clip(1.0), path)
    prints = find_footprints(m.clip, path=path)
    fig = footprint_figure(prints, path, m.clip)
    try:
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert {"left foot", "right foot", "path", "root track"} <= set(labels)
        ax = fig.axes[0]
        assert ax.xaxis_inverted()  # from above, +x is to the walker's left
        assert len(ax.patches) == len(prints.prints)
        left = [p for p in ax.patches if p.get_facecolor()[:3] == (0.12156862745098039,
                                                                    0.4666666666666667,
                                                                    0.7058823529411765)]
        assert len(left) == len(prints.of("LeftFoot"))
    finally:
        plt.close(fig)
