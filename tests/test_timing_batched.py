"""nodes.anim.timing: the batched cell polylines and key times equal the per-cell ones."""

import numpy as np
import pytest

from nodes.anim import timing as T
from nodes.anim.timing import TimingControls, build_timing_curve


def _controls(rng, n, holds=False):
    slopes = rng.uniform(0.3, 3.0, n).tolist()
    offsets = rng.uniform(-0.9, 0.9, n + 1) * (rng.random(n + 1) < 0.5)
    eases = rng.uniform(0, 0.9, n + 1) * (rng.random(n + 1) < 0.5)
    h = [0] * (n + 1)
    if holds and n > 3:
        h[n // 2] = 3
    return TimingControls(tuple(slopes), tuple(offsets.tolist()), tuple(eases.tolist()),
                          tuple(h))


def _cells(rng, n, holds):
    keys = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.4, n))])
    ctl = _controls(rng, n, holds)
    return T._build_cells(keys, 1.3, ctl, list(range(n + 1)))


@pytest.mark.parametrize("n", [1, 2, 3, 9, 60])
@pytest.mark.parametrize("holds", [False, True])
def test_polylines_of_all_cells_are_each_cells_own(n, holds):
    rng = np.random.default_rng(n + 100 * holds)
    cells = _cells(rng, n, holds)
    got = T._polylines(cells, 60.0)
    want = [T._cell_polyline(c, 60.0) for c in cells]
    for (t, m, h), (t2, m2, h2) in zip(got, want, strict=True):
        assert np.array(t).tobytes() == np.array(t2, float).tobytes()
        assert m == list(m2) and h == h2


def _key_times_per_key(tb, ub, keys):
    out = np.empty(len(keys))
    for i, k in enumerate(keys):
        j = min(max(int(np.searchsorted(ub, k, side="left")), 1), len(ub) - 1)
        if ub[j - 1] == k or ub[j] == ub[j - 1]:
            out[i] = tb[j - 1]
        else:
            out[i] = tb[j - 1] + (k - ub[j - 1]) * (tb[j] - tb[j - 1]) / (ub[j] - ub[j - 1])
    return out


def test_key_times_equal_the_per_key_search():
    rng = np.random.default_rng(7)
    tb = np.cumsum(rng.uniform(0.01, 0.2, 50))
    ub = np.cumsum(rng.uniform(0.0, 0.2, 50) * (rng.random(50) < 0.8))  # flat runs: holds
    keys = np.concatenate([ub[::3], rng.uniform(ub[0], ub[-1], 20), [ub[0], ub[-1]]])
    assert T._key_times(tb, ub, keys).tobytes() == _key_times_per_key(tb, ub, keys).tobytes()


def test_a_curve_with_holds_and_eases_keeps_its_shape():
    rng = np.random.default_rng(2)
    n = 12
    keys = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 0.5, n))])
    fps = 30.0
    frames = int(keys[-1] * fps) + 20
    c = build_timing_curve(keys, keys[-1], fps, frames, _controls(rng, n, holds=True))
    u = c.evaluate_own(c.times)
    assert np.all(np.diff(u) >= -1e-12)  # monotone
    assert u[0] == pytest.approx(0.0) and u[-1] == pytest.approx(keys[-1])
    assert len(c.holds_out) == 1
