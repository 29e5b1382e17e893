"""The closed-form 3x3 inverse and solve equal LAPACK's to rounding; cross3 is np.cross."""

import numpy as np
import pytest

from nodes.anim.small_linalg import cross3, inverse_sym3, solve_sym3


def _spd(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    m = rng.normal(size=shape + (3, 3))
    return m @ np.swapaxes(m, -1, -2) + 0.1 * np.eye(3)


def test_inverse_sym3_equals_lapack() -> None:
    rng = np.random.default_rng(0)
    a = _spd(rng, (7, 11, 2))
    want = np.linalg.inv(a)
    assert np.allclose(inverse_sym3(a), want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
    assert np.allclose(inverse_sym3(np.eye(3)[None]), np.eye(3)[None])


def test_solve_sym3_equals_lapack() -> None:
    rng = np.random.default_rng(1)
    a, b = _spd(rng, (300,)), rng.normal(size=(300, 3))
    want = np.linalg.solve(a, b[..., None])[..., 0]
    assert np.allclose(solve_sym3(a, b), want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("sa, sb", [((90, 3), (90, 3)), ((3,), (5, 3)), ((4, 1, 3), (4, 6, 3)),
                                    ((2, 7, 1, 1, 3), (2, 7, 2, 2, 3)), ((6, 3), (3,))])
def test_cross3_is_np_cross_bit_for_bit(sa: tuple[int, ...], sb: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(sa) * 10 + len(sb))
    a, b = rng.normal(size=sa), rng.normal(size=sb)
    got = cross3(a, b)
    assert got.shape == np.broadcast_shapes(sa, sb) and got.dtype == np.float64
    assert np.array_equal(got, np.cross(a, b))
    # strided views and integer arrays, as np.cross takes them
    t = rng.normal(size=(5, 3, 3))
    assert np.array_equal(cross3(t[:, 0][:, None], t.transpose(0, 2, 1)),
                          np.cross(t[:, 0][:, None], t.transpose(0, 2, 1)))
    i, j = rng.integers(-9, 9, (4, 3)), rng.integers(-9, 9, (4, 3))
    assert cross3(i, j).dtype == np.cross(i, j).dtype
    assert np.array_equal(cross3(i, j), np.cross(i, j))
