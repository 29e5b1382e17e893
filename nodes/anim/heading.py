"""Twist given as a world heading: which way a link's front faces, seen from above.

What an animator reads off footage is the heading ("the chest faces 30° left of the front
camera"), not the swing-twist angle about the link's own axis. A link's *front* is its
joint's rest +Z (the rest figure faces +Z, the world's forward axis, the thesis's front
camera); its *heading* is the angle of the front about world +Y, right-handed:

    heading = atan2(front_x, front_z)   (0 = facing +Z, +90 = facing +X)

Given the link's world direction (fixed by its traced segment), turning the link about
its own axis by twist θ sweeps the front round a circle; `twist_for_heading` finds the θ
at which the front lies in the vertical half-plane of the wanted heading, exactly (two
solutions of A cos θ + B sin θ = C; the one facing that way). It exists whenever the link
is not too close to horizontal along that heading; otherwise the twist whose front comes
closest is used and flagged. `heading_of` is the inverse, so heading -> twist -> heading
round-trips.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

FRONT = np.array([0.0, 0.0, 1.0])


def heading_of(world: np.ndarray) -> np.ndarray:
    """(N, 4) world rotations of joints -> (N,) heading of each joint's front, degrees."""
    f = Rotation.from_quat(np.asarray(world, float).reshape(-1, 4)).apply(FRONT)
    return np.rad2deg(np.arctan2(f[:, 0], f[:, 2]))


def twist_for_heading(parent: Rotation, swing: np.ndarray, axis: np.ndarray,
                      heading_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local twist θ (degrees) about the link's rest `axis` so that the joint's world
    rotation parent · swing · T(θ) has the given heading; and whether it was exact.

    parent: N world rotations of the parent; swing (N, 4) local swing quaternions; axis
    (3,) the link's rest direction in the joint frame; heading_deg (N,)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    base = parent * Rotation.from_quat(swing)  # the link with zero twist, world
    a = base.apply(axis)  # world link direction
    g = base.apply(np.tile(FRONT, (len(a), 1)))  # front at zero twist
    h = np.deg2rad(np.asarray(heading_deg, float))
    t = np.stack([np.sin(h), np.zeros_like(h), np.cos(h)], axis=1)  # wanted facing
    n = np.stack([np.cos(h), np.zeros_like(h), -np.sin(h)], axis=1)  # normal of its plane
    # front(θ) = c + u cos θ + v sin θ  (Rodrigues about a)
    c = np.einsum("ni,ni->n", g, a)[:, None] * a
    u = g - c
    v = np.cross(a, g)
    A, B, C = (np.einsum("ni,ni->n", n, x) for x in (u, v, c))
    R = np.hypot(A, B)
    phi = np.arctan2(B, A)
    ratio = np.where(R > 1e-12, -C / np.where(R > 1e-12, R, 1.0), 2.0)
    exact = np.abs(ratio) <= 1.0
    delta = np.arccos(np.clip(ratio, -1.0, 1.0))
    best = np.empty(len(h))
    score = np.full(len(h), -np.inf)
    for cand in (phi + delta, phi - delta):
        front = c + u * np.cos(cand)[:, None] + v * np.sin(cand)[:, None]
        s = np.einsum("ni,ni->n", front, t)
        s = np.where(exact, s, s - np.abs(np.einsum("ni,ni->n", front, n)))
        take = s > score
        best[take], score[take] = cand[take], s[take]
    # not reachable: the twist whose front points most nearly along the wanted facing
    closest = np.arctan2(np.einsum("ni,ni->n", v, t), np.einsum("ni,ni->n", u, t))
    theta = np.where(exact, best, closest)
    exact &= score > 0
    return np.rad2deg((theta + np.pi) % (2 * np.pi) - np.pi), exact
