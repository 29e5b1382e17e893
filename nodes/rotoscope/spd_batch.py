"""Inverses of a batch of symmetric positive definite matrices, from their Cholesky factors.

The constrained fit inverts one damped Gauss-Newton matrix per keyframe (~60 x 60) to
precondition its whole-clip conjugate gradients and for its covariance. numpy's batched
`inv` is an LU factorisation and an LU inverse (~2n³ flops a matrix); the Cholesky factor
(n³/3, numpy's batched `cholesky`) and its triangular inverse (n³/3, LAPACK's trtri per
matrix: numpy has no batched triangular routine) give the same inverse as a product of
two triangles, L⁻ᵀ L⁻¹, in about half the time at 18-50 keys (measured: 0.63 against
1.25 ms at 18 keys of 59 unknowns). The product is seldom needed whole: applying it is
two triangular matrix-vector products, and its diagonal blocks are sums over L⁻¹'s
columns.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


def inverse_cholesky(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, n, n) symmetric positive definite (only the lower triangle is read) ->
    (Lt, Li), (K, n, n) each, with Lt @ Li = A⁻¹ per matrix: Li = L⁻¹ (lower
    triangular, A = L Lᵀ) and Lt = Li's transpose (a view). Where a matrix of the batch
    is not positive definite to rounding, the whole batch falls back to LU: Lt the
    identity and Li = A⁻¹ (so callers need no second path)."""
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return np.broadcast_to(np.eye(A.shape[-1]), A.shape), np.linalg.inv(A)
    trtri = lapack.dtrtri
    for k in range(len(L)):
        # L[k].T is L[k]'s memory in Fortran order: an upper triangle (Lᵀ), inverted in
        # place, leaves L⁻¹ in L[k] (its zero upper triangle untouched)
        _, info = trtri(L[k].T, lower=0, overwrite_c=1)
        if info != 0:  # pragma: no cover - a zero pivot after a successful Cholesky
            return np.broadcast_to(np.eye(A.shape[-1]), A.shape), np.linalg.inv(A)
    return L.transpose(0, 2, 1), L


def apply_inverse(factors: tuple[np.ndarray, np.ndarray], v: np.ndarray) -> np.ndarray:
    """A⁻¹ v for (K, n) vectors, from `inverse_cholesky`'s factors."""
    Lt, Li = factors
    return (Lt @ (Li @ v[..., None]))[..., 0]


def solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, n, n) symmetric positive definite (only the lower triangle is read), (K, n) ->
    x (K, n) with A x = b per matrix: LAPACK's Cholesky solve (posv) per matrix, ~0.6x
    numpy's batched LU `solve` at 18 keys of 59 unknowns (n³/3 flops, not 2n³/3, for a
    few us of call overhead per key). Where a matrix is not positive definite to
    rounding, the whole batch is solved by LU (so a key's answer does not depend on
    which others are in its batch more than the factorisation's rounding)."""
    posv = lapack.dposv
    out = np.empty(b.shape)
    for k in range(len(A)):
        _, x, info = posv(A[k], b[k], lower=1)
        if info != 0:
            return np.linalg.solve(A, b[..., None])[..., 0]
        out[k] = x
    return out
