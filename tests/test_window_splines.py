"""editing.window_splines: interpolate's batched windows give the per-key window's bits."""

import numpy as np
import pytest

from nodes.anim import Pose, humanoid17, quats_to_euler
from nodes.editing import window_splines
from nodes.editing.interpolate import interval_grid, sample_arrays, window_samples


def _poses(frames, rng, spread=1.0, zeros=(), nan_key=None):
    skel = humanoid17()
    J = len(skel)
    out = {}
    for i, f in enumerate(frames):
        q = rng.normal(size=(J, 4)) * spread + np.array([0, 0, 0, 1.0])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        q[list(zeros)] = [0, 0, 0, 1.0]  # joints at rest: Euler angles of exactly 0
        root = rng.normal(size=3)
        if i == nan_key:
            root[1] = np.nan
        out[int(f)] = Pose(skel, int(f), root, q)
    return skel, out


def _per_key(skel, poses, order, keys, method, rotation, src, fps, radius=3):
    """The per-key path as it was: each window's arrays, its own spline."""
    out = {}
    for k in keys:
        p = order.index(k)
        lo, hi = max(0, p - radius), min(len(order), p + radius + 1)
        fr = np.array(order[lo:hi], dtype=np.int64)
        roots = np.array([poses[f].root for f in fr]).reshape(-1, 3)
        quats = np.array([poses[f].quats for f in fr])
        at = interval_grid(fr, p - lo, src, fps)
        out[k] = sample_arrays(skel, fr, roots, quats, quats_to_euler(skel, quats), at,
                               method, rotation, src)
    return out


def _same_bits(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def _frames(rng, n, uneven):
    if not uneven:
        return list(range(3, 3 + 4 * n, 4))
    return np.cumsum(rng.integers(1, 9, size=n)).tolist()


@pytest.mark.parametrize("n", [1, 2, 3, 6, 7, 8, 13, 40])
@pytest.mark.parametrize("uneven", [False, True])
@pytest.mark.parametrize("rates", [(30.0, 30.0), (30.0, 24.0), (24.0, 60.0), (60.0, 30.0)])
def test_batched_windows_equal_the_per_key_windows_bit_for_bit(n, uneven, rates):
    rng = np.random.default_rng(n * 7 + uneven)
    order = _frames(rng, n, uneven)
    skel, poses = _poses(order, rng, spread=2.0, zeros=(0, 5, 9))  # wraps past ±180 too
    src, fps = rates
    got = window_samples(skel, poses, order, order, order.index, 3, "bspline", "euler",
                         src, fps)
    _same_bits(got, _per_key(skel, poses, order, order, "bspline", "euler", src, fps))


def test_a_few_dirty_keys_and_held_poses():
    rng = np.random.default_rng(3)
    order = list(range(0, 120, 3))
    skel, poses = _poses(order, rng)
    for f in order[10:16]:  # a hold: the same pose keyed six times
        poses[f] = Pose(skel, f, poses[order[10]].root, poses[order[10]].quats)
    keys = [order[i] for i in (0, 4, 5, 6, 12, 13, 20, 38, 39)]
    got = window_samples(skel, poses, order, keys, order.index, 3, "bspline", "euler",
                         30.0, 30.0)
    _same_bits(got, _per_key(skel, poses, order, keys, "bspline", "euler", 30.0, 30.0))


def _equal_to_per_key_with_a_nan(order: list[int], nan_key: int, seed: int) -> dict:
    """window_samples with a NaN in key `nan_key`, checked key by key against the per-key
    path (NaN where it has it); the samples."""
    skel, poses = _poses(order, np.random.default_rng(seed), nan_key=nan_key)
    got = window_samples(skel, poses, order, order, order.index, 3, "bspline", "euler",
                         30.0, 30.0)
    ref = _per_key(skel, poses, order, order, "bspline", "euler", 30.0, 30.0)
    for k in order:
        np.testing.assert_array_equal(got[k], ref[k])
    return got


def test_a_nan_in_a_window_takes_the_per_key_path():
    order = list(range(0, 60, 4))
    got = _equal_to_per_key_with_a_nan(order, 7, seed=5)
    assert np.isnan(got[order[7]]).any() and not np.isnan(got[order[0]]).any()


@pytest.mark.parametrize("method,rotation", [("catmull_rom", "euler"), ("linear", "euler"),
                                             ("bspline", "quaternion")])
def test_other_methods_stay_per_key(method, rotation):
    rng = np.random.default_rng(9)
    order = list(range(0, 48, 4))
    skel, poses = _poses(order, rng)
    got = window_samples(skel, poses, order, order, order.index, 3, method, rotation,
                         30.0, 30.0)
    _same_bits(got, _per_key(skel, poses, order, order, method, rotation, 30.0, 30.0))


def test_interval_instants_are_the_grid_of_each_interval():
    t = np.array([0.1, 0.1 + 1 / 30, 0.5, 0.51, 0.52, 2.0])
    at, counts = window_splines.interval_instants(t[:-1], t[1:], 30.0)
    from nodes.editing.interpolate import grid
    parts = [grid(a, b, 30.0, closed=False) for a, b in zip(t[:-1], t[1:], strict=True)]
    assert counts.tolist() == [len(p) for p in parts]
    assert at.tobytes() == np.concatenate(parts).tobytes()



@pytest.mark.parametrize("block", [1, 2, 3, 5, 8, 17])
def test_a_block_edge_changes_no_value(block):
    """Keys are sampled in blocks (memory bounded by the block, not the clip): any block
    size, edges falling anywhere, even inside a run of whole windows or next to a NaN
    window, gives every key the bits of one batch and of its own window."""
    rng = np.random.default_rng(block)
    order = _frames(rng, 40, uneven=True)
    skel, poses = _poses(order, rng, spread=2.0, zeros=(0, 5), nan_key=19)
    dirty = [order[i] for i in (0, 1, 2, 3, 4, 9, 10, 11, 12, 13, 14, 15, 18, 19, 20, 30, 39)]
    for keys in (order, dirty[::-1]):  # every key; a few, handed over out of order
        whole = window_samples(skel, poses, order, keys, order.index, 3, "bspline", "euler",
                               24.0, 60.0, block=10**6)
        got = window_samples(skel, poses, order, keys, order.index, 3, "bspline", "euler",
                             24.0, 60.0, block=block)
        ref = _per_key(skel, poses, order, keys, "bspline", "euler", 24.0, 60.0)
        assert got.keys() == whole.keys() == ref.keys()
        for k in keys:
            assert got[k].tobytes() == whole[k].tobytes() == ref[k].tobytes(), k


def test_every_whole_window_with_a_nan_takes_the_per_key_path():
    """Ten keys, a NaN in key 5: every whole window (keys 3-6) holds it, so none is
    batched (the batch once failed on the empty run)."""
    _equal_to_per_key_with_a_nan(list(range(0, 40, 4)), 5, seed=1)
