"""editing.fine_tune: control points re-solved so the curve passes through chosen keys."""

import numpy as np
import pytest
from test_editing_data import PUNCH_JOINT, PUNCH_KEYS, PUNCH_VALUES, punch, walk

from nodes.anim.timing import TimingControls, retime_clip
from nodes.editing.fine_tune import fine_tune_clip, peak_keys
from nodes.editing.interpolate import (
    bspline_design,
    interpolate_poses,
    keys_timing,
    pose_values,
)
from nodes.editing.timing_curve import timing_for_clip


def _setup(poses, fps=30.0):
    clip = interpolate_poses(poses, fps=fps)
    return clip, keys_timing(poses.frames, 30.0, fps, clip.n_frames)


def _col(poses, joint, axis):
    return 3 + 3 * poses.skeleton.index(joint) + axis


def test_passes_through_the_chosen_keys():
    ps = walk(n_frames=61, step=4)
    clip, tm = _setup(ps)
    res = fine_tune_clip(clip, ps, tm, "keyframes", keys=[12, 28, 40])
    t = ps.frames / 30.0
    M = bspline_design(t, t)
    at = M @ res.controls
    idx = np.searchsorted(ps.frames, [12, 28, 40])
    assert np.abs(at[idx] - pose_values(ps)[idx]).max() < 1e-9
    # and the sampled clip, on those frames, shows the keyed pose
    flat = np.concatenate([res.clip.root, res.clip.channels.reshape(res.clip.n_frames, -1)], 1)
    assert np.abs(flat[[12, 28, 40]] - pose_values(ps)[idx]).max() < 1e-9
    # the other keys stay approximating (not re-solved)
    others = np.setdiff1d(np.arange(len(ps)), idx)
    assert np.allclose(res.controls[others], pose_values(ps)[others])


def test_restores_the_punch():
    ps = punch()
    clip, tm = _setup(ps)
    res = fine_tune_clip(clip, ps, tm, "peaks")
    col = _col(ps, PUNCH_JOINT, 1)
    keyed = np.ptp(PUNCH_VALUES)
    lost_before = keyed - np.ptp(clip.channels[:, ps.skeleton.index(PUNCH_JOINT), 1])
    lost_after = keyed - np.ptp(res.clip.channels[:, ps.skeleton.index(PUNCH_JOINT), 1])
    assert lost_before > 25.0  # the plain B-spline flattens the jab
    assert 1.0 - max(lost_after, 0.0) / lost_before >= 0.95
    peak = int(PUNCH_KEYS[np.argmax(PUNCH_VALUES)])
    assert res.clip.channels[peak, ps.skeleton.index(PUNCH_JOINT), 1] == pytest.approx(85.0,
                                                                                    abs=1e-9)
    rows = {r["channel"]: r for r in res.report["channels"]}
    row = rows[f"{PUNCH_JOINT}.X"]
    assert row["keys"] == [peak] and row["lost_before"] > 30 and row["lost_after"] < 1e-9
    assert res.report["restored"] > 0.999
    assert col in res.chosen


def test_peaks_are_the_local_extrema_the_spline_misses():
    v = np.array([0.0, 5.0, 0.0, 0.0, -3.0, 0.0, 0.1, 0.0])
    miss = np.array([0.0, 2.0, 0.0, 0.0, -1.0, 0.0, 0.01, 0.0])
    assert peak_keys(v, miss, 0.5).tolist() == [1, 4]


def test_fine_tune_after_retiming_still_hits_the_keys():
    ps = punch()
    clip, tm = _setup(ps)
    slopes = [1, 1, 1, 2.0, 1, 1, 1, 1]
    curve = timing_for_clip(clip, TimingControls(tuple(slopes)), tm)
    retimed = retime_clip(clip, curve)
    res = fine_tune_clip(retimed, ps, curve, "peaks")
    # where the output clock shows source frame 18, the arm is at the keyed 85 degrees
    src = curve.source_frames(curve.times)
    j = ps.skeleton.index(PUNCH_JOINT)
    i = int(np.argmin(np.abs(src - 18)))
    near = res.clip.channels[i, j, 1]
    assert abs(src[i] - 18) < 0.5 and near > 80.0


def test_rejects_a_timing_curve_of_another_clip():
    ps = punch()
    clip, tm = _setup(ps)
    other = keys_timing(ps.frames, 30.0, 24.0, 29)
    with pytest.raises(ValueError, match="does not belong"):
        fine_tune_clip(clip, ps, other)
