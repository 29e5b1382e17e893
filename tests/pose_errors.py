"""How far solved poses are from the truth, per link: shared by tests and benchmarks."""

from __future__ import annotations

import numpy as np

from nodes.anim.motion import forward_kinematics


def link_errors(sk, roots, quats, true_roots, true_quats) -> tuple[np.ndarray, np.ndarray]:
    """(K, L) direction error in degrees, (K, 2L) joint/tip position error in mm."""
    ja, ta = forward_kinematics(sk, roots, quats, with_tips=True)
    jb, tb = forward_kinematics(sk, true_roots, true_quats, with_tips=True)
    li = sk.link_indices
    a, b = (ta - ja)[:, li], (tb - jb)[:, li]
    ang = np.rad2deg(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                np.einsum("kli,kli->kl", a, b)))
    pos = np.concatenate([ja[:, li] - jb[:, li], ta[:, li] - tb[:, li]], axis=1)
    return ang, 1000.0 * np.linalg.norm(pos, axis=-1)
