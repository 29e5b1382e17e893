"""Temporal coherence for the constrained solve: a robust pull on joint acceleration
over the whole clip.

Each interior keyframe's joint rotations (local, relative to the parent) and root
position are compared with what its two neighbours predict by interpolation in time
(slerp / lerp at its own time: the second divided difference, i.e. the acceleration, of
unevenly spaced keys). Joint space rather than positions, because what stays smooth in
real motion is the angle at a joint: a hand barely turns on its forearm between keys
although it swings fast through space, and short links are exactly the ones whose
traced direction is the least certain. The pull is in pixel-equivalent units (angle
times a fixed 0.2 m lever times pixels per metre at the figure; a fixed lever rather than
the bone length, so a short link, whose traced direction is the least certain, leans on
its neighbours in time more), weighted by the tracing noise the residuals show (clean
traces are left alone), and robust (Huber): a residual acceleration of a few pixels is
smoothed like noise, a real fast move (a kick's peak) costs only linearly and the
reprojection term, much stiffer, keeps it.

The term is minimised jointly with the reprojection error over the whole clip
(`constrained_fit._Problem.solve_clip`): one Gauss-Newton system for all keys, whose
per-key blocks are coupled only through this term, solved by preconditioned conjugate
gradients. So a keyframe's data reaches the whole clip, not just a window of
neighbours held fixed. The linear maps below (`second_difference` and its transpose)
are that coupling.
"""

from __future__ import annotations

import numpy as np


def interior_targets(points: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(K, P, 3) points at sorted keyframe times (K,) -> (K, P, 3) the linear interpolation
    of each interior key's neighbours at its time; NaN for the first and last keys."""
    points = np.asarray(points, float)
    times = np.asarray(times, float)
    out = np.full_like(points, np.nan)
    if len(times) < 3:
        return out
    t0, t1, t2 = times[:-2], times[1:-1], times[2:]
    a = ((t1 - t0) / np.maximum(t2 - t0, 1e-12))[:, None, None]
    out[1:-1] = (1 - a) * points[:-2] + a * points[2:]
    return out


def interior_rotation_targets(R: np.ndarray, times: np.ndarray, orthonormal: bool = False
                              ) -> np.ndarray:
    """(K, N, 3, 3) rotations at sorted times (K,) -> (K, N, 3, 3) each interior key's
    neighbours slerped to its time; NaN for the first and last keys. `orthonormal`: R are
    rotations to the last bit (a fit's state): scipy's check skipped."""
    from scipy.spatial.transform import Rotation

    from nodes.anim.rotations import compose

    R = np.asarray(R, float)
    times = np.asarray(times, float)
    out = np.full_like(R, np.nan)
    if len(times) < 3:
        return out
    a = (times[1:-1] - times[:-2]) / np.maximum(times[2:] - times[:-2], 1e-12)
    n = R.shape[1]
    # every key's matrix converted once (scipy converts each on its own: the same bits
    # as converting the two overlapping runs apart)
    every = Rotation.from_matrix(R.reshape(-1, 3, 3), assume_valid=orthonormal)
    r0, r2 = every[:(len(R) - 2) * n], every[2 * n:]
    step = Rotation.from_rotvec(compose(r0.inv(), r2).as_rotvec() * np.repeat(a, n)[:, None])
    out[1:-1] = compose(r0, step).as_matrix().reshape(-1, n, 3, 3)
    return out


def movement(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(K, P, 3) twice -> (K, 2): mean and max distance each keyframe's points moved."""
    d = np.linalg.norm(np.asarray(after) - np.asarray(before), axis=-1)
    return np.stack([d.mean(axis=1), d.max(axis=1)], axis=1) if d.size else np.zeros((0, 2))


# --- the whole-clip acceleration term -------------------------------------------------
# Residual at each interior key k: x_k - ((1 - a_k) x_{k-1} + a_k x_{k+1}) with a_k its
# time fraction between its neighbours (the second divided difference up to a factor).
# The constrained solve minimises it jointly over the clip with the reprojection error,
# one Gauss-Newton step for all keys at once, so every key's data reaches the whole clip
# (not a window of neighbours held fixed).

def time_fractions(times: np.ndarray) -> np.ndarray:
    """(K,) sorted times -> (K - 2,) each interior key's fraction between its neighbours."""
    t = np.asarray(times, float)
    return (t[1:-1] - t[:-2]) / np.maximum(t[2:] - t[:-2], 1e-12)


def second_difference(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(K, ...) values -> (K - 2, ...) interior residuals x_k - lerp(x_{k-1}, x_{k+1}, a_k)."""
    a = a.reshape((-1,) + (1,) * (x.ndim - 1))
    return x[1:-1] - (1 - a) * x[:-2] - a * x[2:]


def second_difference_t(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The transpose of `second_difference`: (K - 2, ...) -> (K, ...)."""
    a = a.reshape((-1,) + (1,) * (b.ndim - 1))
    out = np.zeros((b.shape[0] + 2,) + b.shape[1:])
    out[1:-1] += b
    out[:-2] -= (1 - a) * b
    out[2:] -= a * b
    return out


def second_difference_diag(w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(K - 2, ...) residual weights -> (K, ...) the diagonal of Dᵀ diag(w) D."""
    a = a.reshape((-1,) + (1,) * (w.ndim - 1))
    out = np.zeros((w.shape[0] + 2,) + w.shape[1:])
    out[1:-1] += w
    out[:-2] += (1 - a) ** 2 * w
    out[2:] += a ** 2 * w
    return out


def rotation_residuals(q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(K, N, 4) unit quaternions (scipy's x, y, z, w) at sorted times -> (K - 2, N, 3)
    rotation vectors of each interior key's rotation relative to its neighbours' slerp
    at its time (left, parent frame): the rotational counterpart of `second_difference`,
    as `interior_rotation_targets` predicts."""
    a = time_fractions(times)[:, None, None]
    q0, q1, q2 = q[:-2], q[1:-1], q[2:]
    target = quat_mul(q0, quat_exp(a * quat_log(quat_mul(quat_conj(q0), q2))))
    return quat_log(quat_mul(q1, quat_conj(target)))


# Quaternion arithmetic by hand, batched over any leading shape: the solve evaluates these
# on every joint of every keyframe at every trial step, where building scipy Rotation
# objects (validity checks, copies) costs several times the arithmetic itself.

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) scalar-last quaternions: the rotation a·b."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    x = aw * bx + ax * bw + ay * bz - az * by  # its shape and type are the result's
    out = np.empty(x.shape + (4,), x.dtype)  # (np.broadcast_shapes is Python: slow)
    out[..., 0] = x
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def quat_conj(q: np.ndarray) -> np.ndarray:
    """The inverse rotation of a unit quaternion."""
    return q * _CONJ


_CONJ = np.array([-1.0, -1.0, -1.0, 1.0])
_CONJ.flags.writeable = False


def quat_log(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3) rotation vectors, angle in [0, π]."""
    # the shorter way round: q and -q are one rotation, so the sign of w goes into the
    # scale (the same bits as negating q first, in fewer whole-array operations: these
    # run on every joint and key at every trial of the temporal stage)
    v, w = q[..., :3], q[..., 3]
    aw = np.abs(w)
    n = np.sqrt(np.add.reduce(v * v, axis=-1))  # np.linalg.norm's arithmetic
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 2.0 * np.arctan2(n, aw) / n
    small = n < 1e-9
    if small.any():
        scale = np.where(small, 2.0 / np.maximum(aw, 1e-300), scale)
    return v * np.where(w < 0, -scale, scale)[..., None]


def quat_exp(r: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors -> (..., 4) unit quaternions."""
    th = np.sqrt(np.add.reduce(r * r, axis=-1))  # np.linalg.norm's arithmetic
    half = th / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sin(half) / th
    small = th < 1e-9
    if small.any():
        s = np.where(small, 0.5 - th ** 2 / 48, s)
    out = np.empty(r.shape[:-1] + (4,), np.result_type(r, 1.0))
    np.multiply(r, s[..., None], out=out[..., :3])
    np.cos(half, out=out[..., 3])
    return out
