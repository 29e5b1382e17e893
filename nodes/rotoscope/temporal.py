"""Temporal coherence for the constrained solve: a light pull on joint acceleration.

Each interior keyframe's joint rotations (local, relative to the parent) and root
position are pulled towards what its two neighbours predict by interpolation in time
(slerp / lerp at its own time: the second divided difference, i.e. the acceleration, of
unevenly spaced keys). Joint space rather than positions, because what stays smooth in
real motion is the angle at a joint: a hand barely turns on its forearm between keys
although it swings fast through space, and short links are exactly the ones whose
traced direction is the least certain. The pull is in pixel-equivalent units (angle
times a fixed 0.2 m lever times pixels per metre at the figure; a fixed lever rather than
the bone length, so a short link, whose traced direction is the least certain, leans on
its neighbours in time more), weighted by the tracing noise the residuals show (clean
traces are left alone), and robust (Huber): a residual
acceleration of a few pixels is smoothed like noise, a real fast move (a kick's peak)
costs only linearly and the reprojection term, much stiffer, keeps it. The solve
alternates: targets from the current estimates, a couple of batched iterations, new
targets (Jacobi sweeps), so every keyframe stays one row of the batch.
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


def interior_rotation_targets(R: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(K, N, 3, 3) rotations at sorted times (K,) -> (K, N, 3, 3) each interior key's
    neighbours slerped to its time; NaN for the first and last keys."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, float)
    times = np.asarray(times, float)
    out = np.full_like(R, np.nan)
    if len(times) < 3:
        return out
    a = (times[1:-1] - times[:-2]) / np.maximum(times[2:] - times[:-2], 1e-12)
    n = R.shape[1]
    r0 = Rotation.from_matrix(R[:-2].reshape(-1, 3, 3))
    r2 = Rotation.from_matrix(R[2:].reshape(-1, 3, 3))
    step = Rotation.from_rotvec((r0.inv() * r2).as_rotvec() * np.repeat(a, n)[:, None])
    out[1:-1] = (r0 * step).as_matrix().reshape(-1, n, 3, 3)
    return out


def movement(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(K, P, 3) twice -> (K, 2): mean and max distance each keyframe's points moved."""
    d = np.linalg.norm(np.asarray(after) - np.asarray(before), axis=-1)
    return np.stack([d.mean(axis=1), d.max(axis=1)], axis=1) if d.size else np.zeros((0, 2))
