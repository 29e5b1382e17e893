"""The closed-form 3x3 inverse and solve equal LAPACK's to rounding."""

import numpy as np

from nodes.anim.small_linalg import inverse_sym3, solve_sym3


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
