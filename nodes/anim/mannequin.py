"""The default figure's body: one skinned mannequin of capsules, shared by the glTF export
(what it draws) and the floor check (what must stay above the floor).

Every link is a capsule (a sphere swept from the joint to the tip), sized by its role,
read off the rest pose so any skeleton works:
- torso: links pointing up (within 30° of +Y) whose joint carries three or more leaves
  below it (pelvis, spine, chest): radius `TORSO` × height; a root that is no link gets a
  pelvis sphere of that radius;
- head: the last upward link of a chain: `HEAD` × height; neck: other upward links;
- limbs: a fifth of their length, between `LIMB_MIN` and `LIMB_MAX` × height;
- feet (the named foot joints and everything below them): capsules from the heel to the
  toe and along the toe links, raised by their radius so the body's sole is exactly the
  line heel -> toe tips: standing flat, the mesh's sole is on the floor.
Capsules overlap at the joints, and the vertices near a joint are skinned half to the
link and half to its neighbour, so elbows and knees bend as one surface.

A capsule's lowest point is min(y of its two end centres) − radius, exactly: that is how
`lowest_point` checks the feet against the floor for the BVH and the glTF alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .skeleton import Skeleton

TORSO, HEAD, NECK = 0.075, 0.058, 0.032
LIMB_MIN, LIMB_MAX = 0.014, 0.03
FOOT_MIN, FOOT_MAX = 0.010, 0.022
UP_COS = np.cos(np.deg2rad(30.0))
BLEND = 0.2  # fraction of a link, at each end, over which skin weights blend


@dataclass(frozen=True)
class Capsule:
    joint: int  # the joint whose frame holds it (skinned mostly to it)
    a: np.ndarray  # (3,) start centre, joint frame (rest offsets: world-aligned at rest)
    b: np.ndarray  # (3,) end centre
    radius: float
    parent: int = -1  # joint the start blends into (-1: none)
    child: int = -1  # joint the end blends into (-1: none)


def _leaves_below(sk: Skeleton) -> np.ndarray:
    n = np.array([0 if sk.child_lists[i] else 1 for i in range(len(sk))])
    for i in range(len(sk) - 1, 0, -1):
        if sk.parents[i] >= 0:
            n[sk.parents[i]] += n[i]
    return n


def foot_subtree(sk: Skeleton, feet: Sequence[str]) -> dict[int, int]:
    """joint -> the foot it belongs to, for every joint at or below a foot."""
    out: dict[int, int] = {}
    for name in feet:
        f = sk.index(name)
        stack = [f]
        while stack:
            j = stack.pop()
            out[j] = f
            stack.extend(sk.child_lists[j])
    return out


def capsules(sk: Skeleton, feet: Sequence[str] = ()) -> list[Capsule]:
    """The mannequin's capsules (see the module doc)."""
    H = max(sk.height(), 1e-6)
    tips = sk.tip_offsets
    length = np.linalg.norm(tips, axis=1)
    leaves = _leaves_below(sk)
    up = np.array([tips[i, 1] / length[i] > UP_COS if length[i] > 1e-9 else False
                   for i in range(len(sk))])
    in_foot = foot_subtree(sk, feet)
    out: list[Capsule] = []
    for i, j in enumerate(sk.joints):
        if i in in_foot or length[i] <= 1e-9:
            continue
        if up[i] and leaves[i] >= 3:
            r = TORSO * H
        elif up[i]:
            r = HEAD * H if not _has_up_descendant(sk, i, up) else NECK * H
        else:
            r = float(np.clip(0.2 * length[i], LIMB_MIN * H, LIMB_MAX * H))
        child = j.tip if j.tip is not None else -1
        out.append(Capsule(i, np.zeros(3), tips[i].copy(), r, int(sk.parents[i]), child))
    if length[0] <= 1e-9 and 0 not in in_foot:  # a zero-length root: a pelvis sphere
        out.append(Capsule(0, np.zeros(3), np.zeros(3), TORSO * H))
    for name in feet:
        out.extend(_foot_capsules(sk, sk.index(name), H))
    return out


def _has_up_descendant(sk: Skeleton, i: int, up: np.ndarray) -> bool:
    stack = list(sk.child_lists[i])
    while stack:
        k = stack.pop()
        if up[k]:
            return True
        stack.extend(sk.child_lists[k])
    return False


def foot_drop(sk: Skeleton, foot: int) -> float:
    """Rest height of the ankle above the lowest point of the foot's links."""
    sub = foot_subtree(sk, [sk.joints[foot].name])
    low = min(float(sk.rest_tips[j, 1]) for j in sub)
    return max(float(sk.rest_positions[foot, 1]) - low, 0.0)


def _foot_capsules(sk: Skeleton, foot: int, H: float) -> list[Capsule]:
    drop = foot_drop(sk, foot)
    r = float(np.clip(0.5 * drop, FOOT_MIN * H, FOOT_MAX * H))
    lift = np.array([0.0, r, 0.0])
    heel = np.array([0.0, -drop, 0.0])
    out = []
    tip = sk.tip_offsets[foot]
    toe = tip if np.linalg.norm(tip) > 1e-9 else heel + [0.0, 0.0, 2 * r]
    child = sk.joints[foot].tip if sk.joints[foot].tip is not None else -1
    # no blend at the heel: it is not at the joint, and the sole must stay rigid
    out.append(Capsule(foot, heel + lift, toe + lift, r, -1, child))
    stack = list(sk.child_lists[foot])
    while stack:  # toe links: along the link, raised the same way
        j = stack.pop()
        stack.extend(sk.child_lists[j])
        if np.linalg.norm(sk.tip_offsets[j]) > 1e-9:
            c = sk.joints[j].tip if sk.joints[j].tip is not None else -1
            out.append(Capsule(j, lift.copy(), sk.tip_offsets[j] + lift, r, int(sk.parents[j]),
                               c))
    return out


def lowest_point(caps: Sequence[Capsule], pos: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(F,) lowest point of the given capsules per frame; pos (F, J, 3) joint positions,
    world (F, J, 4) world rotations."""
    low = np.full(pos.shape[0], np.inf)
    for c in caps:
        rot = Rotation.from_quat(world[:, c.joint])
        ya = pos[:, c.joint, 1] + rot.apply(c.a)[:, 1]
        yb = pos[:, c.joint, 1] + rot.apply(c.b)[:, 1]
        low = np.minimum(low, np.minimum(ya, yb) - c.radius)
    return low


def ankle_capsules(sk: Skeleton, feet: Sequence[str]) -> list[Capsule]:
    """The capsules a floor check must watch: the feet's, and the legs' ending at them."""
    caps = capsules(sk, feet)
    sub = foot_subtree(sk, feet)
    feet_i = {sk.index(f) for f in feet}
    return [c for c in caps if c.joint in sub or c.child in feet_i]


def guess_feet(sk: Skeleton) -> list[str]:
    """Foot joints by name: LeftFoot/RightFoot, else joints named *foot*/*ankle* (the
    highest of each chain), else the parents of the two lowest leaves."""
    if "LeftFoot" in sk and "RightFoot" in sk:
        return ["LeftFoot", "RightFoot"]
    named = {i for i, j in enumerate(sk.joints)
             if any(w in j.name.lower() for w in ("foot", "ankle"))}
    top = [i for i in sorted(named) if not set(sk.path_to_root(i)[1:]) & named]
    if top:
        return [sk.joints[i].name for i in top]
    y = sk.rest_tips[:, 1]
    leaves = [i for i in range(len(sk)) if not sk.child_lists[i]]
    low = sorted(leaves, key=lambda i: y[i])[:2]
    return [sk.joints[max(int(sk.parents[i]), 0)].name for i in low]


# --- the mesh ------------------------------------------------------------------------

def _capsule_mesh(c: Capsule, origin: np.ndarray, around: int = 24, cap_rings: int = 6,
                  body_rings: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray]:
    """Rest-pose (positions, normals, s along the axis, triangle indices) of a capsule."""
    a, b = origin + c.a, origin + c.b
    axis = b - a
    L = float(np.linalg.norm(axis))
    d = axis / L if L > 1e-12 else np.array([0.0, 1.0, 0.0])
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[1]) > 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    theta = np.linspace(0, 2 * np.pi, around, endpoint=False)
    ring_dirs = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    rings = []  # (centre, phi) from the start pole to the end pole, poles excluded
    for k in range(1, cap_rings + 1):
        rings.append((a, -np.pi / 2 + k * (np.pi / 2) / cap_rings))
    for k in range(1, body_rings):
        rings.append((a + axis * k / body_rings, 0.0))
    for k in range(0 if L > 1e-12 else 1, cap_rings):  # a sphere has one equator
        rings.append((b, k * (np.pi / 2) / cap_rings))
    pos, nrm = [a - c.radius * d], [-d]
    for centre, phi in rings:
        n = np.cos(phi) * ring_dirs + np.sin(phi) * d
        pos.extend(centre + c.radius * n)
        nrm.extend(n)
    pos.append(b + c.radius * d)
    nrm.append(d)
    pos_a, nrm_a = np.array(pos), np.array(nrm)
    idx = []
    R = len(rings)
    first, last = 1, 1 + (R - 1) * around
    for k in range(around):  # fans at the poles; rings joined by quads
        k2 = (k + 1) % around
        idx += [0, first + k2, first + k]
        idx += [len(pos_a) - 1, last + k, last + k2]
    for r in range(R - 1):
        s0, s1 = 1 + r * around, 1 + (r + 1) * around
        for k in range(around):
            k2 = (k + 1) % around
            idx += [s0 + k, s0 + k2, s1 + k2, s0 + k, s1 + k2, s1 + k]
    s = ((pos_a - a) @ d) / L if L > 1e-12 else np.full(len(pos_a), 0.5)
    return pos_a, nrm_a, s, np.array(idx, np.int64)


def mannequin_mesh(sk: Skeleton, feet: Sequence[str] = ()
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest-pose mesh: positions (N, 3), normals (N, 3), joints (N, 3) and weights (N, 3)
    (own joint, the one its start blends into, the one its end blends into), triangles."""
    rest = sk.rest_positions
    P, Nn, Jn, Wn, I = [], [], [], [], []
    count = 0
    for c in capsules(sk, feet):
        p, n, s, idx = _capsule_mesh(c, rest[c.joint])
        wp = 0.5 * np.clip(1.0 - s / BLEND, 0.0, 1.0) if c.parent >= 0 else np.zeros(len(s))
        wc = 0.5 * np.clip((s - (1.0 - BLEND)) / BLEND, 0.0, 1.0) if c.child >= 0 \
            else np.zeros(len(s))
        w = np.stack([1.0 - wp - wc, wp, wc], axis=1)
        j = np.tile([c.joint, max(c.parent, 0), max(c.child, 0)], (len(s), 1))
        P.append(p)
        Nn.append(n)
        Jn.append(j)
        Wn.append(w)
        I.append(idx + count)
        count += len(p)
    return (np.concatenate(P), np.concatenate(Nn), np.concatenate(Jn), np.concatenate(Wn),
            np.concatenate(I))
