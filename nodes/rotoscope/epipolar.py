"""Epipolar geometry of a calibrated camera pair: the fundamental matrix, undistorted
pixels and the symmetric epipolar distance of matched points (the keypoint sync's
refinement and the rig's check that each video is the camera it is named for use them)."""

from __future__ import annotations

import numpy as np


def fundamental(a, b) -> np.ndarray:
    """F with x_b^T F x_a = 0 for undistorted pixels of cameras a, b."""
    R = b.R @ a.R.T
    t = b.t - R @ a.t
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.linalg.inv(b.K).T @ tx @ R @ np.linalg.inv(a.K)


def undistorted(cam, pts: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) with the camera's lens distortion taken out (NaN stays NaN)."""
    if cam.fisheye or cam.skewed:
        return cam.undistort(pts)
    if not np.any(cam.dist):
        return pts
    import cv2

    flat = pts.reshape(-1, 1, 2).astype(np.float64)
    ok = np.isfinite(flat).all(axis=-1).ravel()
    out = np.full_like(flat, np.nan)
    if ok.any():
        out[ok] = cv2.undistortPoints(flat[ok], cam.K, cam.dist, P=cam.K)
    return out.reshape(pts.shape)


def epipolar_px(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Symmetric epipolar distance, pixels, of matched points (..., 2)."""
    ha = np.concatenate([pa, np.ones(pa.shape[:-1] + (1,))], axis=-1)
    hb = np.concatenate([pb, np.ones(pb.shape[:-1] + (1,))], axis=-1)
    la = ha @ F.T  # lines in b
    lb = hb @ F  # lines in a
    num = np.abs(np.einsum("...i,...i->...", hb, la))
    return 0.5 * (num / np.hypot(la[..., 0], la[..., 1]) + num / np.hypot(lb[..., 0], lb[..., 1]))
