"""Batched SPD inverses from Cholesky factors and the per-matrix Cholesky solve
(nodes/rotoscope/spd_batch.py): the same inverse and solution as LU on random matrices,
on matrices with the skeleton's tree pattern and on the constrained fit's own damped
normal equations."""

from __future__ import annotations

import numpy as np
import pytest
from test_constrained_solve import analytic, load, noisy

from nodes.anim.rig import two_view_rig
from nodes.rotoscope import constrained_fit
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.spd_batch import apply_inverse, inverse_cholesky, solve_spd


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def _check(A: np.ndarray, tol: float = 1e-10) -> None:
    ref = np.linalg.inv(A)
    Lt, Li = inverse_cholesky(A)
    assert np.array_equal(Li, np.tril(Li))  # lower triangular
    assert np.array_equal(Lt, Li.transpose(0, 2, 1))
    assert _relative(Lt @ Li, ref) < tol
    v = np.random.default_rng(1).normal(size=A.shape[:2])
    assert _relative(apply_inverse((Lt, Li), v), np.linalg.solve(A, v[..., None])[..., 0]) \
        < tol
    assert _relative(solve_spd(A, v), np.linalg.solve(A, v[..., None])[..., 0]) < tol


def test_random_spd_batches() -> None:
    rng = np.random.default_rng(0)
    for K, n in ((1, 1), (3, 7), (18, 59)):
        X = rng.normal(size=(K, n, 2 * n))
        _check(X @ X.transpose(0, 2, 1) + 1e-3 * np.eye(n))


def tree_spd(rng: np.random.Generator, K: int, parents: list[int]) -> np.ndarray:
    """SPD matrices with 3x3 blocks nonzero only between a joint and its ancestors (the
    pattern of the fit's H): a sum over points of J_pᵀ J_p, a point moving only with the
    joints of its chain."""
    m = len(parents)
    n = 3 * m
    A = np.zeros((K, n, n))
    for j in range(m):
        chain = []
        a = j
        while a >= 0:
            chain.append(a)
            a = parents[a]
        cols = np.concatenate([np.arange(3 * c, 3 * c + 3) for c in chain])
        J = np.zeros((K, 3, n))
        J[:, :, cols] = rng.normal(size=(K, 3, len(cols)))
        A += J.transpose(0, 2, 1) @ J
    return A + 1e-3 * np.eye(n)


def test_tree_patterned_matrices() -> None:
    rng = np.random.default_rng(2)
    parents = [-1, 0, 1, 2, 3, 0, 5, 6, 0, 8, 9, 10, 9, 12, 9, 14, 15, 16, 17]
    A = tree_spd(rng, 18, parents)
    assert (A[:, 3:6, 15:18] == 0).all()  # joints 1 and 5: neither the other's ancestor
    _check(A)


def test_not_positive_definite_falls_back_to_lu() -> None:
    A = np.stack([np.eye(4), np.diag([1.0, -2.0, 3.0, 4.0])])
    Lt, Li = inverse_cholesky(A)
    assert np.allclose(Lt @ Li, np.linalg.inv(A))
    b = np.arange(8.0).reshape(2, 4) + 1
    assert np.allclose(solve_spd(A, b), np.linalg.solve(A, b[..., None])[..., 0])


def test_solve_spd_reads_the_lower_triangle_and_keeps_its_inputs() -> None:
    rng = np.random.default_rng(4)
    X = rng.normal(size=(5, 6, 12))
    A = X @ X.transpose(0, 2, 1) + np.eye(6)
    b = rng.normal(size=(5, 6))
    want = np.linalg.solve(A, b[..., None])[..., 0]
    A0, b0 = A.copy(), b.copy()
    lower = np.tril(A) + np.triu(np.full_like(A, 7.0), 1)  # junk above the diagonal
    assert _relative(solve_spd(lower, b), want) < 1e-12
    assert _relative(solve_spd(A, b), want) < 1e-12
    assert np.array_equal(A, A0) and np.array_equal(b, b0)
    assert solve_spd(A[:0], b[:0]).shape == (0, 6)


def test_the_fits_own_matrices(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every matrix the constrained fit inverts (the whole-clip preconditioner and the
    covariance) on a noisy walk: the same inverse as LU."""
    seen: list[np.ndarray] = []

    def spy(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seen.append(A.copy())
        return inverse_cholesky(A)

    monkeypatch.setattr(constrained_fit, "inverse_cholesky", spy)
    sk, frames, roots, quats = load("walk_05_01")
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames[:12], roots[:12], quats[:12], 3.0, seed=5)
    constrained_solve(sk, rig, keys, analytic(rig, sk, keys), ConstrainedParams(temporal=1.0))
    assert len(seen) >= 2
    for A in seen:
        ref = np.linalg.inv(A)
        Lt, Li = inverse_cholesky(A)
        assert _relative(Lt @ Li, ref) < 1e-10
