"""Path map: a gait cycle walked along ground paths by arclength (thesis §4.4)."""

from __future__ import annotations

import numpy as np
import pytest
from test_path_walk import STRIDE, walk_clip

from nodes.anim.path import BSPLINE, CATMULL_ROM, CHORD, FORWARD, ArclengthMap, Path
from nodes.anim.velocity import velocity_from_clip
from nodes.editing.path_map import limit_turn_rate, map_to_path


def circle(radius: float = 3.0, n: int = 64) -> Path:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Path(np.stack([radius * np.sin(a), radius - radius * np.cos(a)], axis=1),
                CATMULL_ROM, closed=True)


def test_straight_path_reproduces_the_straight_walk():
    cycle = walk_clip(1.0)
    path = Path(np.array([[0.0, 0.0], [0.0, 2.0], [0.0, 6.0]]))  # uneven control spacing
    m = map_to_path(cycle, path)
    straight = walk_clip(5.0)
    assert m.clip.n_frames == straight.n_frames
    np.testing.assert_allclose(m.clip.root, straight.root, atol=1e-6)
    np.testing.assert_allclose(m.clip.positions(), straight.positions(), atol=1e-6)


def test_circle_root_on_circle_and_arclength_equals_travel():
    cycle = walk_clip(1.0)
    path = circle()
    m = map_to_path(cycle, path)
    xz = m.clip.root[:, [0, 2]] - [0.0, 3.0]
    radius = np.linalg.norm(xz, axis=1)
    assert np.abs(radius - 3.0).max() < 1e-3
    # Arclength actually covered (angle round the centre times radius) versus V(t).
    angle = np.unwrap(np.arctan2(xz[:, 0], -xz[:, 1]))
    covered = 3.0 * (angle - angle[0])
    travel = velocity_from_clip(cycle).distance
    expected = m.cycle * STRIDE + travel[m.phase]
    assert m.cycle.max() >= 14  # 2π·3 m / 1.2 m: fifteen cycles and a bit
    far = expected > 1.0
    assert np.abs(covered[far] / expected[far] - 1.0).max() < 1e-3
    assert abs(m.distance[-1] - 2 * np.pi * 3.0) < STRIDE


def test_bspline_circle_is_within_a_millimetre_with_dense_control_points():
    a = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    path = Path(np.stack([3 * np.sin(a), 3 - 3 * np.cos(a)], axis=1), BSPLINE, closed=True)
    m = map_to_path(walk_clip(1.0), path)
    radius = np.linalg.norm(m.clip.root[:, [0, 2]] - [0.0, 3.0], axis=1)
    assert np.abs(radius - 3.0).max() < 1e-3


def test_cycles_line_up_across_the_seam():
    """One cycle repeated maps exactly like a two-cycle clip: the seam is invisible."""
    path = circle()
    one = map_to_path(walk_clip(1.0), path, max_turn_rate=0)
    two = map_to_path(walk_clip(2.0), path, max_turn_rate=0)
    n = min(one.clip.n_frames, two.clip.n_frames)
    skel = one.clip.skeleton
    feet = [skel.index("LeftFoot"), skel.index("RightFoot")]
    a, b = one.clip.positions()[:n, feet], two.clip.positions()[:n, feet]
    assert np.linalg.norm(a - b, axis=-1).max() < 1e-3


def test_support_foot_stays_put_across_the_seam_on_a_straight_path():
    cycle = walk_clip(1.0)
    m = map_to_path(cycle, Path(np.array([[0.0, 0.0], [0.0, 5.0]])))
    right = m.clip.positions()[:, cycle.skeleton.index("RightFoot")]
    for seam in (30, 60, 90):  # the right foot is planted from phase 0.5 to 1.1
        assert np.linalg.norm(right[seam + 2] - right[seam - 2]) < 1e-3


def test_stride_scale_and_fit_cycles():
    cycle = walk_clip(1.0)
    path = Path(np.array([[0.0, 0.0], [0.0, 10.0]]))
    m = map_to_path(cycle, path, stride_scale=1.5)
    assert m.stride == pytest.approx(1.5 * STRIDE)
    ends = m.distance[m.phase == 0]
    np.testing.assert_allclose(np.diff(ends), 1.5 * STRIDE, atol=1e-9)
    fit = map_to_path(cycle, path, stride_scale=1.5, fit_cycles=True)
    cycles = 10.0 / fit.stride
    assert abs(cycles - round(cycles)) < 1e-9
    assert fit.distance[-1] == pytest.approx(10.0)


def test_heading_follows_the_tangent_and_the_turn_rate_limit_holds():
    cycle = walk_clip(1.0)
    corner = Path(np.array([[0.0, 0.0], [0.0, 3.0], [0.05, 3.05], [3.0, 3.1]]), CATMULL_ROM)
    free = map_to_path(cycle, corner, max_turn_rate=0)
    limited = map_to_path(cycle, corner, max_turn_rate=90.0)
    assert np.abs(np.diff(limited.heading)).max() <= 90.0 / 30.0 + 1e-9
    assert np.abs(np.diff(free.heading)).max() > 90.0 / 30.0
    # The figure's facing (Hips yaw) is the heading: the rest +Z axis turns onto it.
    from scipy.spatial.transform import Rotation

    hips = Rotation.from_quat(free.clip.quats[:, 0])
    fwd = hips.apply([0.0, 0.0, 1.0])
    yaw = np.degrees(np.arctan2(fwd[:, 0], fwd[:, 2]))
    own = np.degrees(np.arctan2(*Rotation.from_quat(cycle.quats[free.phase, 0])
                                .apply([0.0, 0.0, 1.0])[:, [0, 2]].T))
    np.testing.assert_allclose(np.unwrap(np.radians(yaw - own)),
                               np.radians(free.heading - free.heading[0]) +
                               np.radians(free.heading[0]), atol=1e-6)


def test_limit_turn_rate_catches_up():
    target = np.concatenate([np.zeros(5), np.full(20, 90.0)])
    out = limit_turn_rate(target, 10.0)
    assert np.abs(np.diff(out)).max() <= 10.0 + 1e-12
    assert out[-1] == pytest.approx(90.0)


@pytest.mark.parametrize("kind", [BSPLINE, CATMULL_ROM])
def test_forward_differencing_agrees_with_chord_length(kind):
    pts = np.array([[0, 0], [1, 2], [3, 2.5], [4, 5], [2, 7], [0, 6]], float)
    path = Path(pts, kind)
    fwd, chord = ArclengthMap(path, FORWARD, 20000), ArclengthMap(path, CHORD, 2048)
    assert chord.length == pytest.approx(fwd.length, rel=1e-5)
    s = np.linspace(0, fwd.length, 500)
    pf, tf = fwd.at(s)
    pc, tc = chord.at(s)
    assert np.linalg.norm(pf - pc, axis=1).max() < 1e-3
    assert np.abs(np.einsum("ij,ij->i", tf, tc)).min() > 0.999
    # Equal steps in s are equal steps along the curve.
    steps = np.linalg.norm(np.diff(pc, axis=0), axis=1)
    assert steps.max() / steps.min() < 1.001


def test_catmull_rom_passes_through_its_points_and_bspline_ends_clamped():
    pts = np.array([[0, 0], [1, 2], [3, 2.5], [4, 5]], float)
    cr = Path(pts, CATMULL_ROM)
    np.testing.assert_allclose(cr.evaluate(np.linspace(0, 1, 4)), pts, atol=1e-12)
    bs = Path(pts, BSPLINE)
    np.testing.assert_allclose(bs.evaluate([0.0, 1.0]), pts[[0, -1]], atol=1e-12)


def test_path_from_json_and_bad_points():
    p = Path.from_json([[0, 0], [1, 1], [2, 0]], CATMULL_ROM, closed=False)
    assert p.to_json()["points"] == [[0, 0], [1, 1], [2, 0]]
    with pytest.raises(ValueError, match="x, z"):
        Path.from_json([1, 2, 3])
    with pytest.raises(ValueError, match="at least 2"):
        Path(np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="does not travel"):
        still = walk_clip(1.0)
        still = still.replace(root=np.tile(still.root[:1], (still.n_frames, 1)),
                              channels=np.tile(still.channels[:1], (still.n_frames, 1, 1)))
        map_to_path(still, p)


def test_in_place_cycle_travels_by_its_support_foot():
    """A cycle animated on the spot (2D rotoscoping) gets V(t) from its planted feet."""
    cycle = walk_clip(1.0)
    in_place = cycle.replace(root=cycle.root * [1.0, 1.0, 0.0])
    v = velocity_from_clip(in_place)
    np.testing.assert_allclose(v.distance, cycle.root[:, 2] - cycle.root[0, 2], atol=1e-9)
    a = map_to_path(in_place, Path(np.array([[0.0, 0.0], [0.0, 3.0]])))
    b = map_to_path(cycle, Path(np.array([[0.0, 0.0], [0.0, 3.0]])))
    np.testing.assert_allclose(a.clip.root, b.clip.root, atol=1e-9)
