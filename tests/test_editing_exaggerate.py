"""editing.exaggerate: scale channels about a centre (thesis §5.3)."""

import numpy as np
import pytest
from test_editing_data import walk

from nodes.editing.exaggerate import channel_mask, exaggerate_clip, factor_over_time
from nodes.editing.interpolate import interpolate_poses


@pytest.fixture(scope="module")
def clip():
    return interpolate_poses(walk(n_frames=61, step=4))


def test_factor_one_is_identity(clip):
    out = exaggerate_clip(clip, 1.0, "all", "", "mean", include_root=True)
    assert np.abs(out.channels - clip.channels).max() < 1e-9
    assert np.abs(out.root - clip.root).max() < 1e-12


@pytest.mark.parametrize("centre", ["mean", "zero", "rest"])
def test_factor_two_doubles_the_deviation_about_the_centre(clip, centre):
    out = exaggerate_clip(clip, 2.0, "z", "Hips", centre)
    j = clip.skeleton.index("Hips")
    a = clip.skeleton.joints[j].order.upper().index("Z")
    v = clip.channels[:, j, a]
    c = v.mean() if centre == "mean" else 0.0
    assert np.allclose(out.channels[:, j, a] - c, 2.0 * (v - c), atol=1e-9)
    # every other channel untouched
    mask = np.zeros(clip.channels.shape[1:], bool)
    mask[j, a] = True
    assert np.array_equal(out.channels[:, ~mask], clip.channels[:, ~mask])


def test_mean_centre_widens_without_drifting(clip):
    out = exaggerate_clip(clip, 3.0, "x", "*UpLeg", "mean")
    for name in ("LeftUpLeg", "RightUpLeg"):
        j = clip.skeleton.index(name)
        assert out.channels[:, j, 1].mean() == pytest.approx(clip.channels[:, j, 1].mean())
        assert np.ptp(out.channels[:, j, 1]) == pytest.approx(3 * np.ptp(clip.channels[:, j, 1]))


def test_root_about_rest_and_axis_per_joint_order(clip):
    out = exaggerate_clip(clip, 2.0, "x", "Hips", "rest", include_root=True)
    rest_x = clip.skeleton.rest_positions[0, 0]
    assert np.allclose(out.root[:, 0] - rest_x, 2 * (clip.root[:, 0] - rest_x))
    assert np.array_equal(out.root[:, 1:], clip.root[:, 1:])
    m = channel_mask(clip, "y", "")
    assert m.sum() == len(clip.skeleton) and np.all(m[:, 2])  # ZXY: Y is the third column


def test_factor_curve_over_time(clip):
    k = factor_over_time(clip.n_frames, 9.0, [[0.0, 1.0], [1.0, 3.0]])
    assert k[0] == pytest.approx(1.0) and k[-1] == pytest.approx(3.0)
    assert np.all(np.diff(k) >= 0)  # PCHIP: no overshoot between monotone points
    out = exaggerate_clip(clip, k, "z", "Hips", "zero")
    j = clip.skeleton.index("Hips")
    assert np.allclose(out.channels[:, j, 0], k * clip.channels[:, j, 0])
    frames = factor_over_time(clip.n_frames, 1.0, [[10, 2.0]], "frames")
    assert np.all(frames == 2.0)


def test_unknown_joint_is_reported(clip):
    with pytest.raises(ValueError, match="no joint matches"):
        exaggerate_clip(clip, 2.0, "z", "Tail")
