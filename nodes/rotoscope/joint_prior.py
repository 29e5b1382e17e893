"""Clip prior for the constrained solve: how each joint moves relative to its parent,
learned from the clip itself (empirical Bayes).

A hand or a finger drawn 15 px long under 3 px of tracing noise has a traced direction
that is off by ~10°, while its rotation relative to the forearm barely changes over a
shot. So every joint's local rotation gets a Gaussian prior: its clip mean, with the
spread the motion really has, i.e. the spread of the unregularised per-keyframe fits
minus the part the tracing noise explains (each fit's own covariance, σ² H⁻¹ from the
Levenberg-Marquardt normal equations). Where the motion spreads more than the noise
(a thigh in a walk, an elbow's hinge) the prior is weak; where the noise dominates (a
finger, the twist of a short neck link) the joint follows its parent. A hinge shows up
by itself as a covariance long along the flexion axis and thin across it.

In the fit's pixel units the prior's information is σ² Σ⁻¹ (σ: the tracing noise the
residuals show), so on clean traces it vanishes and the solve stays exact, and where a
joint's data is strong (long links, wide ray angles) it is negligible next to the
reprojection term. It is robust (Huber on the Mahalanobis distance): a kick's peak,
far out in the clip's distribution, costs only linearly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .temporal import quat_conj, quat_log, quat_mul

MIN_KEYS = 8  # fewer keyframes cannot tell motion spread from noise
FLOOR_DEG = 2.0  # smallest motion spread per axis believed: keeps the prior finite and modest
MAX_MEAS_DEG = 30.0  # a fit this uncertain (an untraced link) says nothing about spread


@dataclass(frozen=True, eq=False)
class JointPrior:
    mean: np.ndarray  # (N, 4) clip-mean local rotation of each joint (unit quaternion)
    cov: np.ndarray  # (N, 3, 3) motion covariance of the parent-frame rotation vector, rad²
    used: np.ndarray  # (N,) keyframes that informed each joint


def local_offsets(q: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """(K, N, 4) rotations, (N, 4) means (unit quaternions) -> (K, N, 3) rotation vectors
    of q·mean⁻¹ (the offset from the mean in the parent's frame, the fit's left
    perturbation)."""
    return quat_log(quat_mul(q, quat_conj(mean)[None]))


def estimate(R: np.ndarray, meas_cov: np.ndarray, usable: np.ndarray,
             floor_deg: float = FLOOR_DEG, orthonormal: bool = False) -> JointPrior | None:
    """Prior from per-keyframe fits R (K, N, 3, 3) with their covariances (K, N, 3, 3)
    (parent frame, rad²); `usable` (K, N) marks the fits that saw the joint. None when the
    clip is too short to tell motion from noise. `orthonormal`: R are rotations to the
    last bit (the constrained fit's): scipy's check and re-orthogonalisation skipped."""
    K, N = R.shape[:2]
    if K < MIN_KEYS:
        return None
    meas_tr = np.einsum("knii->kn", meas_cov)
    use = usable & np.isfinite(meas_tr) & (meas_tr < 3 * np.deg2rad(MAX_MEAS_DEG) ** 2)
    q = Rotation.from_matrix(R, assume_valid=orthonormal).as_quat()  # (K, N, 4)
    mean = np.tile([0.0, 0.0, 0.0, 1.0], (N, 1))
    enough = use.sum(axis=0) >= MIN_KEYS
    if enough.any():  # every joint's mean over its usable keyframes in one scipy call
        mean[enough] = Rotation.from_quat(q[:, enough]).mean(
            weights=use[:, enough].astype(float), axis=0).as_quat()
    rv = local_offsets(q, mean)
    w = use.astype(float)
    cnt = np.maximum(w.sum(axis=0), 1.0)
    spread = np.einsum("kn,kni,knj->nij", w, rv, rv) / cnt[:, None, None]
    noise = np.einsum("kn,knij->nij", w, np.where(use[..., None, None], meas_cov, 0.0)) \
        / cnt[:, None, None]
    # the spread is itself estimated from n keyframes (standard error ~ sqrt(2/n) of it):
    # believe the motion spreads one standard error more than the estimate says, so a
    # short clip leans on its prior less
    err = np.sqrt(2.0 / cnt)[:, None, None]
    motion = _floor_psd((1.0 + err) * spread - noise, np.deg2rad(floor_deg) ** 2)
    # too few usable keys: no belief at all (an infinitely wide prior)
    few = w.sum(axis=0) < MIN_KEYS
    motion[few] = np.eye(3) * 1e6
    return JointPrior(mean, motion, w.sum(axis=0).astype(np.int64))


def information(prior: JointPrior, noise_px: float, weight: float = 1.0) -> np.ndarray:
    """(N, 3, 3) the prior's information in the fit's pixel units: σ² Σ⁻¹ (0 at σ = 0)."""
    return weight * noise_px ** 2 * np.linalg.inv(prior.cov)


def _floor_psd(S: np.ndarray, floor: float) -> np.ndarray:
    """Symmetric (N, 3, 3) -> eigenvalues clipped to >= floor."""
    S = 0.5 * (S + S.transpose(0, 2, 1))
    ev, V = np.linalg.eigh(S)
    return (V * np.maximum(ev, floor)[:, None, :]) @ V.transpose(0, 2, 1)
