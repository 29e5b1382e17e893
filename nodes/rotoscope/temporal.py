"""Temporal coherence for the constrained solve: a light pull on joint acceleration.

Each interior keyframe's points are pulled towards the value its two neighbours predict
by linear interpolation in time (the second divided difference, i.e. acceleration, of
unevenly spaced keys). The pull is in pixel-equivalent units (3D distance times the
pixels per metre at the figure) and robust (Huber): a residual acceleration a few pixels
big is smoothed like noise, a real fast move (a kick's peak) costs only linearly and the
reprojection term, which is much stiffer, keeps it. The solve alternates: targets from
the current estimates, a couple of batched iterations, new targets (Jacobi sweeps), so
every keyframe stays one row of the batch.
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


def movement(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(K, P, 3) twice -> (K, 2): mean and max distance each keyframe's points moved."""
    d = np.linalg.norm(np.asarray(after) - np.asarray(before), axis=-1)
    return np.stack([d.mean(axis=1), d.max(axis=1)], axis=1) if d.size else np.zeros((0, 2))
