"""`rotations.compose` is scipy's `p * q` bit for bit (the solvers' results stay the same)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from nodes.anim.rotations import compose


def _quats(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    return rng.normal(size=(n, 4)) * scale


@pytest.mark.parametrize("n, m", [(500, 500), (1, 300), (300, 1), (40, 40), (3, 3)])
@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_compose_equals_scipy_product_exactly(n: int, m: int, scale: float) -> None:
    rng = np.random.default_rng(n * 7 + m)
    p = Rotation.from_quat(_quats(rng, n, scale))
    q = Rotation.from_quat(_quats(rng, m, 1.0))
    assert np.array_equal(compose(p, q).as_quat(), (p * q).as_quat())
    assert np.array_equal(compose(p.inv(), q).as_quat(), (p.inv() * q).as_quat())


def test_compose_near_identity_and_single() -> None:
    rng = np.random.default_rng(3)
    small = Rotation.from_rotvec(rng.normal(size=(200, 3)) * 1e-9)
    eye = Rotation.identity(200)
    assert np.array_equal(compose(small, eye).as_quat(), (small * eye).as_quat())
    one = Rotation.from_rotvec([0.1, 0.2, 0.3])
    assert np.array_equal(compose(one, small).as_quat(), (one * small).as_quat())
    assert compose(one, one).single


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(32, 400))
def test_compose_random_batches(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    p, q = (Rotation.from_quat(_quats(rng, n, 1.0)) for _ in range(2))
    assert np.array_equal(compose(p, q).as_quat(), (p * q).as_quat())


def test_quat_multiply_and_matrices_match_scipy_and_any_batch() -> None:
    """The analytic solve's hand-written products equal scipy's to rounding, and a
    rotation comes out the same bits whatever batch it is computed in (a key's solve must
    not depend on which keys are solved with it)."""
    from nodes.anim.rotations import quat_matrices, quat_multiply

    a = Rotation.random(90, random_state=4)
    b = Rotation.random(90, random_state=5)
    assert np.allclose(quat_multiply(a.as_quat(), b.as_quat()), (a * b).as_quat(),
                       rtol=0, atol=1e-15)
    assert np.allclose(quat_matrices(a.as_quat()), a.as_matrix(), rtol=0, atol=1e-15)
    qa, qb = a.as_quat().reshape(18, 5, 4), b.as_quat().reshape(18, 5, 4)
    full, mats = quat_multiply(qa, qb), quat_matrices(qa)
    for k in (1, 2, 3, 7):
        for n in (1, 3, 5):
            assert np.array_equal(quat_multiply(qa[:k, :n], qb[:k, :n]), full[:k, :n])
            assert np.array_equal(quat_matrices(qa[:k, :n]), mats[:k, :n])
            assert np.array_equal(quat_multiply(qa[:k, n - 1], qb[:k, n - 1]), full[:k, n - 1])
            assert np.array_equal(quat_matrices(qa[:k, n - 1]), mats[:k, n - 1])
