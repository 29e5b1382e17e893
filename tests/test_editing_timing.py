"""editing.timing_curve: the spacing chart's clock (thesis §5.1)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from test_editing_data import walk

from nodes.anim.timing import TimingControls, build_timing_curve, retime_clip
from nodes.editing.interpolate import interpolate_poses, keys_timing
from nodes.editing.timing_curve import preset_controls, timing_for_clip, weight_keys

FPS = 30.0
KEYS = np.arange(0, 101, 10) / FPS  # 11 keyframes, 10 intervals of 10 frames
D = 100 / FPS


def curve(slopes=(), offsets=(), eases=(), holds=(), n_frames=101, keys=KEYS):
    return build_timing_curve(keys, D, FPS, n_frames,
                              TimingControls(tuple(slopes), tuple(offsets), tuple(eases),
                                             tuple(holds)))


def test_identity_timing_leaves_the_clip_unchanged():
    clip = interpolate_poses(walk(n_frames=101, step=5))
    tm = keys_timing(np.arange(0, 101, 5), 30.0, 30.0, clip.n_frames)
    c = timing_for_clip(clip, TimingControls(()), tm)
    assert c.is_identity()
    out = retime_clip(clip, c)
    assert out.n_frames == clip.n_frames
    assert np.abs(out.channels - clip.channels).max() < 1e-9
    assert np.abs(out.root - clip.root).max() < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.05, 20.0), min_size=10, max_size=10),
       st.lists(st.floats(-0.95, 0.95), min_size=11, max_size=11),
       st.lists(st.floats(0.0, 0.95), min_size=11, max_size=11),
       st.integers(21, 300))
# found by hypothesis: a knot a rounding error off its key made repeated spline knots
@example([1.0] * 10, [0.0] * 6 + [-1.3125011946781222e-15] + [0.0] * 4, [0.0] * 11, 21)
def test_strictly_monotone_and_length_kept_for_random_controls(slopes, offsets, eases, frames):
    c = curve(slopes, offsets, eases, n_frames=frames)
    t = np.linspace(0.0, c.duration, 4000)
    u = c.evaluate(t)
    assert np.all(np.diff(u) > 0)
    assert u[0] == pytest.approx(0.0, abs=1e-12) and u[-1] == pytest.approx(D, abs=1e-12)
    assert np.all(c.velocity(t) > 0)


@pytest.mark.parametrize("k", [0, 1, 4, 8, 9])
def test_an_edit_stays_within_its_neighbouring_intervals(k):
    base = curve(slopes=[1.0, 1.3, 0.8, 1.0, 1.1, 0.9, 1.0, 1.2, 1.0, 0.7])
    slopes = list(base.slopes)
    slopes[k] *= 3.0
    edited = curve(slopes=slopes)
    t = base.times
    changed = np.nonzero(np.abs(edited.evaluate(t) - base.evaluate(t)) > 0)[0]
    lo = base.key_times[max(k - 1, 0)]
    hi = base.key_times[min(k + 2, 10)]
    assert len(changed)
    assert t[changed].min() > lo - 1e-12 and t[changed].max() < hi + 1e-12
    # the edited interval is faster: it takes less output time; the keys are in order
    d_base, d_edit = np.diff(base.key_times), np.diff(edited.key_times)
    assert d_edit[k] < d_base[k] and np.all(d_edit > 0)


def test_raising_and_lowering_a_slope():
    slow = curve(slopes=[1, 1, 0.5, 1, 1, 1, 1, 1, 1, 1])
    fast = curve(slopes=[1, 1, 2.0, 1, 1, 1, 1, 1, 1, 1])
    ident = curve()
    # interval 2 spans keys 20..30
    span = lambda c: c.key_times[3] - c.key_times[2]  # noqa: E731
    assert span(slow) > span(ident) > span(fast)
    assert slow.duration == fast.duration == ident.duration


def test_explicit_new_length():
    c = curve(slopes=[2, 1, 1, 1, 1, 1, 1, 1, 1, 1], n_frames=151)
    assert c.duration == pytest.approx(5.0)
    assert c.evaluate(c.duration) == pytest.approx(D)
    ident = curve(n_frames=151)
    assert np.allclose(ident.evaluate(ident.times), ident.times * D / 5.0, atol=1e-12)


@pytest.mark.parametrize("offset", [-0.6, 0.0, 0.6])
def test_knot_spacing_moves_the_acceleration_to_the_asked_place(offset):
    slopes = [1, 1, 0.4, 1, 1, 1, 1, 1, 1, 1]  # decelerate entering keyframe 20
    offsets = [0.0] * 11
    offsets[2] = offset
    c = curve(slopes, offsets)
    asked = (20 + offset * 5) / FPS  # motion clock of the knot
    assert c.knot_motion[2] == pytest.approx(asked)
    cell = np.linspace(15 / FPS, 25 / FPS, 4001)  # keyframe 20's share of the clock
    t_dec = cell[np.argmin(c.acceleration(cell))]
    dense = np.linspace(0, c.duration, 40001)
    t_asked = np.interp(asked, c.evaluate(dense), dense)
    assert abs(t_dec - t_asked) * FPS < 1.0
    assert abs(c.knot_times[2] - t_asked) * FPS < 1.0


@pytest.mark.parametrize("n", [1, 3, 6])
def test_hold_freezes_exactly_n_frames(n):
    holds = [0] * 11
    holds[4] = n
    c = curve(holds=holds)
    u = c.evaluate(c.times)
    held = np.nonzero(np.abs(u - KEYS[4]) < 1e-9)[0]
    assert len(held) == n and np.all(np.diff(held) == 1)
    assert np.all(np.diff(u) > -1e-12) and u[-1] == pytest.approx(D)
    clip = interpolate_poses(walk(n_frames=101, step=5))
    out = retime_clip(clip, c)
    same = np.all(np.abs(np.diff(out.channels, axis=0)) < 1e-12, axis=(1, 2))
    assert same.sum() == n - 1


def test_hold_that_cannot_fit_is_refused():
    holds = [0] * 11
    holds[4] = 40
    with pytest.raises(ValueError, match="does not fit"):
        curve(holds=holds)


def test_slow_in_slow_out_cushions_every_key():
    c = build_timing_curve(KEYS, D, FPS, 101, preset_controls("slow_in_out", 0.7, 11))
    v = c.velocity(c.key_times[1:-1])
    mid = c.velocity((c.key_times[1:-2] + c.key_times[2:-1]) / 2)
    assert np.all(v < 0.7) and np.all(mid > 1.5)  # slow at the keys, quick between


def test_weight_presets_linger_on_recoil_or_transfer():
    height = np.array([1.0, 0.9, 1.0, 1.1, 1.0, 0.9, 1.0, 1.1, 1.0, 0.9, 1.0])
    recoil = weight_keys(KEYS, height, "heavy")
    transfer = weight_keys(KEYS, height, "floating")
    assert recoil == [1, 5, 9] and transfer == [3, 7]
    heavy = build_timing_curve(KEYS, D, FPS, 101, preset_controls("heavy", 0.8, 11, recoil))
    # more output time is spent near the recoil keys than near the transfer keys
    near = lambda c, j: 1.0 / c.velocity(c.key_times[j])  # noqa: E731
    assert near(heavy, 5) > 1.5 * near(heavy, 3)


def test_clip_without_keys_uses_equal_intervals():
    clip = interpolate_poses(walk(n_frames=61, step=4))
    c = timing_for_clip(clip, TimingControls((1, 2, 1)), None, intervals=3)
    assert len(c.motion_keys) == 4 and c.n_frames == clip.n_frames
    assert np.allclose(c.motion_keys, np.linspace(0, clip.duration, 4))


def test_content_key_tracks_the_controls():
    assert curve().content_key() == curve().content_key()
    assert curve().content_key() != curve(slopes=[2]).content_key()


def test_two_timing_curves_compose():
    ps = walk(n_frames=61, step=6)
    clip = interpolate_poses(ps)
    tm = keys_timing(ps.frames, 30.0, 30.0, clip.n_frames)
    first = timing_for_clip(clip, TimingControls((1, 2.0, 1, 1, 0.5)), tm)
    once = retime_clip(clip, first)
    second = timing_for_clip(once, TimingControls((1, 1, 1, 3.0)), first)
    assert second.inner is first
    # the second curve's keys sit where the first put them
    assert np.allclose(second.motion_keys, first.key_times)
    t = second.times
    assert np.allclose(second.source_frames(t), first.source_frames(second.evaluate_own(t)))


def test_keys_timing_maps_output_frames_to_source_frames():
    ps = walk(n_frames=61, step=6)
    clip = interpolate_poses(ps, fps=24.0)
    tm = keys_timing(ps.frames, 30.0, 24.0, clip.n_frames)
    assert tm.is_identity() and tm.labels[0] == 0 and tm.labels[-1] == 60
    assert np.allclose(tm.source_frames(tm.times), np.arange(clip.n_frames) * 30.0 / 24.0)
