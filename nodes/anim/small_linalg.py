"""Closed forms for stacks of small matrices, on whole arrays.

LAPACK's batched routines (numpy.linalg.inv / solve) pay a fixed cost per matrix that,
on the ~1000 3x3 systems of a clip's triangulation or link uncertainty, is several
times the arithmetic; these do the arithmetic only (the same results to rounding).
"""

from __future__ import annotations

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of (..., 3) arrays (broadcast), the same products and differences without
    its axis handling, which costs several times the arithmetic on small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    first = a1 * b2  # its broadcast shape and type are the result's (np.broadcast_shapes
    # is Python, a few us a call: the fit makes ~60 of these products a solve)
    out = np.empty(first.shape + (3,), first.dtype)
    np.subtract(first, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def inverse_sym3(a: np.ndarray) -> np.ndarray:
    """(..., 3, 3) symmetric, invertible -> their inverses: the adjugate over the
    determinant (only the upper triangle of `a` is read)."""
    a00, a01, a02 = a[..., 0, 0], a[..., 0, 1], a[..., 0, 2]
    a11, a12, a22 = a[..., 1, 1], a[..., 1, 2], a[..., 2, 2]
    out = np.empty(a.shape)
    out[..., 0, 0] = a11 * a22 - a12 * a12
    out[..., 0, 1] = a02 * a12 - a01 * a22
    out[..., 0, 2] = a01 * a12 - a02 * a11
    out[..., 1, 1] = a00 * a22 - a02 * a02
    out[..., 1, 2] = a01 * a02 - a00 * a12
    out[..., 2, 2] = a00 * a11 - a01 * a01
    det = a00 * out[..., 0, 0] + a01 * out[..., 0, 1] + a02 * out[..., 0, 2]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = \
        out[..., 0, 1], out[..., 0, 2], out[..., 1, 2]
    return out / det[..., None, None]


def solve_sym3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) symmetric invertible a, (..., 3) b -> x with a x = b."""
    inv = inverse_sym3(a)
    return (inv[..., 0] * b[..., :1] + inv[..., 1] * b[..., 1:2]) + inv[..., 2] * b[..., 2:]
