"""The twist of a spine between the two frames the traces show: split evenly.

The pelvis's world twist is shown by the hips and the chest's by the shoulders, but the
segments between them (CMU's LowerBack and Spine, Daz's abdomen, humanoid17's Spine)
carry no traced point off their axes: the traces show only the sum of their twists
(one rotation of the chest relative to the pelvis), never how it is split. The fits
leave each of those segments at zero twist, so the chest takes all of it. A real spine
turns along its length, so the split is a prior, the least-squares one: every segment
of the chain takes an equal share of the twist (minimum Σ θᵢ²). The world pose does not
move: the chest keeps its world rotation exactly, every link keeps its direction, and
any other child of a middle segment keeps its world rotation.

What this cannot give: the true split (measured on the shared mocap, CMU's walk turns
its three segments about 1 : 1.4 : 0.6 and the Daz walk its two about 3 : 1, so an even
split is off by up to ~1.5° there), and the twist of a neck and head above the chest,
which nothing traced shows at all (no sum either): they keep following the chest.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nodes.anim.rotations import (
    axis_angle_quats,
    quat_inverse,
    quat_multiply,
    quat_rotate,
    shortest_arc,
    twist_angles,
)
from nodes.anim.skeleton import Skeleton


@dataclass(frozen=True)
class Chain:
    links: tuple[int, ...]  # hidden twist links from the base up, then the shown one


def twist_shown(sk: Skeleton, i: int) -> bool:
    """Whether a traced point held rigidly in link i's frame (through untraced joints)
    lies off its axis, so that its twist moves it."""
    traced = set(int(j) for j in sk.link_indices)
    axis = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
    tol = 1e-6 * sk.height()
    stack = [(c, sk.offsets[c]) for c in sk.child_lists[i]]
    while stack:
        j, pos = stack.pop()
        if j in traced:
            if np.linalg.norm(np.cross(pos, axis)) > tol:
                return True
        else:  # untraced: stays at rest, its children ride on i's frame
            stack.extend((c, pos + sk.offsets[c]) for c in sk.child_lists[j])
    return False


@lru_cache(maxsize=32)
def chains(sk: Skeleton) -> tuple[Chain, ...]:
    """Each shown twist link with the unbroken run of hidden twist links below it (at
    least one): the pelvis-to-chest segments whose twist only the sum of shows."""
    traced = set(int(j) for j in sk.link_indices)
    twisty = {j for j in traced if sk.joints[j].twist_link}
    shown = {j for j in twisty if twist_shown(sk, j)}
    out = []
    for top in sorted(shown):
        run, j = [], int(sk.parents[top])
        while j in twisty and j not in shown:
            run.append(j)
            j = int(sk.parents[j])
        if run:
            out.append(Chain(tuple(reversed(run)) + (top,)))
    return tuple(out)


@lru_cache(maxsize=32)
def _read_levels(sk: Skeleton) -> tuple[np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """What `split_spine_twist` reads of the world rotations: the chains' joints, their
    other children and their ancestors, as (roots, per tree depth (joints, parents))."""
    need: set[int] = set()
    for j in (j for ch in chains(sk) for i in ch.links for j in (i, *sk.child_lists[i])):
        while j >= 0 and j not in need:
            need.add(int(j))
            j = int(sk.parents[j])
    depth: dict[int, int] = {}
    for j in sorted(need):  # parents come before their children
        p = int(sk.parents[j])
        depth[j] = 0 if p < 0 else depth[p] + 1
    levels = tuple((np.array(js, np.int64), sk.parents[js].astype(np.int64))
                   for d in range(1, max(depth.values(), default=0) + 1)
                   if (js := [j for j in sorted(need) if depth[j] == d]))
    return np.array([j for j in sorted(need) if depth[j] == 0], np.int64), levels


def _world(sk: Skeleton, q: np.ndarray) -> np.ndarray:
    """(K, J, 4) local -> world rotations of the joints `_read_levels` names (NaN for the
    others), one product per tree depth (as `motion.world_rotations`, to rounding)."""
    roots, levels = _read_levels(sk)
    W = np.full(q.shape, np.nan)
    W[:, roots] = q[:, roots]
    for js, ps in levels:
        W[:, js] = quat_multiply(W[:, ps], q[:, js])
    return W


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def split_spine_twist(sk: Skeleton, quats: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Local rotations (K, J, 4) -> the same world pose with each chain's twist shared
    evenly by its segments (see the module doc). `held` (K, J): hand-set or hand-twisted
    joints; a chain with any of them held at a key is left as it is there."""
    q = np.array(quats, float, copy=True)
    cs = chains(sk)
    if not cs or not len(q):
        return q
    W = _world(sk, q)
    for ch in cs:
        others = [c for i in ch.links[:-1] for c in sk.child_lists[i]
                  if c not in ch.links]
        free = ~held[:, list(ch.links) + others].any(axis=1)
        k = np.flatnonzero(free)
        if not len(k):
            continue
        rest = [sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i]) for i in ch.links]
        total = sum(twist_angles(q[k, i], r) for i, r in zip(ch.links, rest, strict=True))
        share = np.deg2rad(total / len(ch.links))
        # the rotations as arrays (rotations.py), not scipy `Rotation` objects: their
        # per-call validation was most of this step (docs/solve.md, fifth pass)
        below = int(sk.parents[ch.links[0]])
        # a chain from the root (a floor or reference bone under the hips: MotionBuilder's
        # Reference) stands on the world's frame: parents[root] is -1, not a joint
        base = _unit(W[k, below]) if below >= 0 else np.tile([0.0, 0.0, 0.0, 1.0], (len(k), 1))
        new_world = {}
        for i, r in zip(ch.links[:-1], rest[:-1], strict=True):
            d = quat_rotate(quat_inverse(base), quat_rotate(_unit(W[k, i]), r))  # parent frame
            S = shortest_arc(np.tile(r, (len(k), 1)), d)
            Q = quat_multiply(S, axis_angle_quats(r, share))
            q[k, i] = Q
            base = new_world[i] = quat_multiply(base, Q)  # this segment's new world frame
        top = ch.links[-1]
        q[k, top] = quat_multiply(quat_inverse(base), _unit(W[k, top]))
        for c in others:  # other children of a middle segment keep their world rotation
            wp = new_world[sk.parents[c]]
            q[k, c] = quat_multiply(quat_inverse(wp), _unit(W[k, c]))
    return q
