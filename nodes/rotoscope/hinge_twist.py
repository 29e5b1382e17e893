"""Knees and elbows as hinges: the twist of a thigh or upper arm from its limb's bend.

A traced link's twist about its own axis is invisible in its own segment, so the solves
keep every non-twist link at zero twist (swing only, see analytic_solve.py). For a
thigh or an upper arm that is wrong whenever the limb is bent: the knee or elbow below
then bends sideways in its local rotation to put the shin where it was traced (10-45°
on the walks), though the world pose is exact. Real knees and elbows are hinges, so the
bend plane *does* show the parent's twist: turn the thigh about its own axis until the
shin lies on the cone its hinge sweeps, bent the way the joint flexes (no
hyper-extension). The world pose does not change at all: only the parent's twist and the
child's local rotation are re-expressed, and the child's children keep their world
rotations.

The hinge axis comes from the skeleton's rest pose, never from the clip: perpendicular
to the parent's rest link and to the direction the joint flexes (a knee swings the shin
backwards, an elbow the forearm forwards; "forward" is the rest figure's facing, from
its left/right joints and +Y up). A twist offset the rig's own convention puts on the
flexion axis (a mocap fit's elbow axis tilted 30° off that, say) cannot be seen from
traces, whatever the method: only the sum of the parent's twist and such an offset is.

Where the user enters the parent's own twist at some keys (`TraceKey.twist` on an upper
arm or a thigh), the parent's frame is known there, and so is the plane the child sweeps
in it: the axis's turn about the parent link (the one part no trace shows) is then fitted
from those keys (`fit_axis`, least squares over every bent one) and the hinge uses it at
the others. A few entered keys carry a rig's convention (CMU's elbows) over the clip.

Where the limb is nearly straight the plane is undefined (its error grows as 1/sin of
the bend), so keys bent less than BENT_DEG carry the twist from the nearest bent
keyframes of the clip (interpolated in time between them, held beyond the ends), or,
for a per-key fit, keep the default (zero). Hand-set joints and hand-entered twists are
never touched.
"""

from __future__ import annotations

import re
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
from nodes.anim.small_linalg import cross3

from .landmark_map import landmark_for_joint

BENT_DEG = 15.0  # a limb bent less than this shows its plane too poorly: carried instead
MAX_REST_ANGLE_DEG = 45.0  # parent and child links this far apart at rest are no limb
# CMU's ASF names (ltibia, rradius) that the landmark map's name rules do not side
_ASF_HINGE = re.compile(r"^([lr])(tibia|radius)$")


@dataclass(frozen=True, eq=False)
class Hinge:
    name: str  # the child link (shin, forearm): the joint at the knee or elbow
    parent: int  # thigh / upper arm joint
    child: int  # shin / forearm joint
    axis: np.ndarray  # (3,) unit flexion axis in the parent's frame, perpendicular to r_p
    r_parent: np.ndarray  # (3,) the parent's rest link direction
    r_child: np.ndarray  # (3,) the child's rest link direction (parent frame at rest)


def _role(name: str) -> tuple[str, str] | None:
    """(side, "knee" | "elbow") for a joint at a knee or elbow, by its name."""
    lm = landmark_for_joint(name)
    if lm and lm.endswith(("_knee", "_elbow")):
        side, kind = lm.split("_")
        return side, kind
    m = _ASF_HINGE.match(name.lower())
    if m:
        return ("left" if m.group(1) == "l" else "right",
                "knee" if m.group(2) == "tibia" else "elbow")
    return None


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@lru_cache(maxsize=32)
def hinges(sk: Skeleton) -> tuple[Hinge, ...]:
    """The skeleton's knees and elbows with their rest-pose flexion axes."""
    traced = set(int(i) for i in sk.link_indices)
    found = []
    for c in sorted(traced):
        role = _role(sk.names[c])
        p = int(sk.parents[c])
        if role is None or p not in traced or sk.joints[p].twist_link \
                or sk.joints[c].twist_link:
            continue
        tip = sk.tip_offsets[p]
        if not np.allclose(sk.offsets[c], tip, atol=1e-6 * sk.height()):
            continue  # the child must start at the parent's tip to hinge there
        r_p, r_c = _unit(tip), _unit(sk.tip_offsets[c])
        if np.degrees(np.arccos(np.clip(r_p @ r_c, -1, 1))) > MAX_REST_ANGLE_DEG:
            continue
        found.append((role, c, p, r_p, r_c))
    forward = _forward(sk, [(side, c) for (side, _), c, *_ in found])
    out = []
    for (_, kind), c, p, r_p, r_c in found:
        towards = -forward if kind == "knee" else forward  # where flexion swings the child
        axis = np.cross(r_p, towards)
        if np.linalg.norm(axis) < 0.3:  # the limb points along the facing: no plane to tell
            continue
        out.append(Hinge(sk.names[c], p, c, _unit(axis), r_p, r_c))
    return tuple(out)


def _forward(sk: Skeleton, sided: list[tuple[str, int]]) -> np.ndarray:
    """The rest figure's facing: (left - right) x up, from its paired joints (+Z, the
    project's convention, when there is no pair)."""
    rest = sk.rest_positions
    left = [rest[c] for s, c in sided if s == "left"]
    right = [rest[c] for s, c in sided if s == "right"]
    if left and right:
        lateral = np.mean(left, axis=0) - np.mean(right, axis=0)
        f = np.cross(lateral, [0.0, 1.0, 0.0])
        f[1] = 0.0
        if np.linalg.norm(f) > 1e-9:
            return _unit(f)
    return np.array([0.0, 0.0, 1.0])


def fit_axis(h: Hinge, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """The hinge's axis from the child's directions x (N, 3) in the parent's *known* frame
    (keys where the parent's twist was entered): the rest axis turned about the parent
    link by the angle that best puts every x on its cone (least squares on a·(x - r_c),
    zero for every direction a hinge about a reaches from r_c). Only keys bent BENT_DEG or
    more count (a nearly straight one shows no plane); with none, (rest axis, False).
    Its sign is the one the data flex positively about, so noise cannot flip it."""
    x = np.asarray(x, float).reshape(-1, 3)
    bent = np.degrees(np.arccos(np.clip(x @ h.r_child, -1.0, 1.0))) >= BENT_DEG
    if not bent.any():
        return h.axis, False
    e = np.stack([h.axis, np.cross(h.r_parent, h.axis)])  # (2, 3): the axes ⊥ r_p
    c = (x[bent] - h.r_child) @ e.T  # (n, 2) each chord in that plane's basis
    _, vecs = np.linalg.eigh(c.T @ c)
    a = vecs[:, 0] @ e  # the direction least along any chord
    flex = np.cross(h.r_child, x[bent]) @ a
    return (a if flex.sum() >= 0 else -a), True


@dataclass(frozen=True, eq=False)
class HingeTwist:
    quats: np.ndarray  # (K, J, 4) local rotations with the hinges' twist applied
    twist_deg: dict[str, np.ndarray]  # per hinge (child name): (K,) parent twist, NaN: held
    bent: dict[str, np.ndarray]  # per hinge: (K,) True where the key's own bend set it
    # per hinge: (K,) the flexion, degrees (NaN: no twist puts the child on the hinge's
    # cone). The twist is known to about σ / sin(bend), σ the child's direction error
    bend_deg: dict[str, np.ndarray] | None = None
    # per hinge whose axis was fitted from keys with the parent's twist entered: its turn
    # about the parent link from the rest-pose axis, degrees (`fit_axis`)
    axis_turn_deg: dict[str, float] | None = None


def _cone_twist(a: np.ndarray, r_p: np.ndarray, r_c: np.ndarray, d_s: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per row (N): hinge axis a, parent and child rest directions r_p, r_c, child
    direction d_s in the parent's swing-only frame -> the parent's twist ψ about r_p
    (radians) putting the child on the hinge's cone {x : a·x = a·r_c}, of the two the one
    flexing the positive way, and that flexion φ (radians; NaN where no twist reaches the
    cone: a nearly straight limb whose rest pose is bent off the hinge plane)."""
    dot = lambda u, v: np.einsum("ni,ni->n", u, v)  # noqa: E731
    b = cross3(r_p, a)  # T(ψ) a = a cos ψ + b sin ψ
    A, B, C = dot(d_s, a), dot(d_s, b), dot(a, r_c)
    R = np.hypot(A, B)
    beta = np.arctan2(B, A)
    gap = np.arccos(np.clip(C / np.maximum(R, 1e-12), -1.0, 1.0))
    rc_perp = r_c - C[:, None] * a
    best_psi, best_phi = np.zeros(len(d_s)), np.full(len(d_s), -np.inf)
    for sign in (1.0, -1.0):
        psi = beta + sign * gap
        x = quat_rotate(axis_angle_quats(r_p, -psi), d_s)  # the child in the parent's frame
        x_perp = x - dot(x, a)[:, None] * a
        phi = np.arctan2(dot(cross3(rc_perp, x_perp), a), dot(x_perp, rc_perp))
        take = phi > best_phi
        best_psi[take], best_phi[take] = psi[take], phi[take]
    best_phi[R < np.abs(C)] = np.nan
    return best_psi, best_phi


def _carry(times: np.ndarray, psi: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(K,) ψ where `ok`, elsewhere interpolated in time between the ok keys (unwrapped,
    so the shorter way round), held beyond the ends."""
    t, v = times[ok], np.unwrap(psi[ok])
    return np.where(ok, psi, np.interp(times, t, v))


def apply_hinges(sk: Skeleton, quats: np.ndarray, times: np.ndarray, held: np.ndarray,
                 carry: bool = True) -> HingeTwist:
    """Re-express local rotations (K, J, 4) so every knee and elbow hinges: the parent
    link twisted about its own axis to put the child on its hinge, the child hinging
    about the rest-pose flexion axis (or the one `fit_axis` finds from keys whose parent
    is held: its twist entered, its frame known), the child's children keeping their world
    rotations. The world pose is the same (to rounding).

    Keys bent less than BENT_DEG: with `carry`, the twist is interpolated in time
    (`times`) from the bent keys of the same call (the child then takes the shortest
    swing to its direction); without, they are left as they are, so each key's result
    is its own (a per-key fit). `held` (K, J): joints not to change (hand-set or
    hand-twisted); a hinge whose parent, child or child's children are held at a key is
    left as it is there."""
    q = np.array(quats, float, copy=True)
    hs = hinges(sk)
    K, H = len(q), len(hs)
    if not K or not H:
        return HingeTwist(q, {}, {}, {})
    par = np.array([h.parent for h in hs])
    chi = np.array([h.child for h in hs])
    axes, axis_turn = _axes(hs, q, held)
    a = np.tile(axes, (K, 1))  # (K*H, 3), key-major
    r_p = np.tile(np.array([h.r_parent for h in hs]), (K, 1))
    r_c = np.tile(np.array([h.r_child for h in hs]), (K, 1))
    kids = [list(sk.child_lists[c]) for c in chi]
    free = np.stack([~held[:, [h.parent, h.child] + g].any(axis=1)
                     for h, g in zip(hs, kids, strict=True)], axis=1)  # (K, H)
    # the rotations as arrays (rotations.py): scipy's per-call validation on these ~70
    # rotations was most of the step (docs/solve.md, fifth pass)
    Qp = q[:, par].reshape(-1, 4)
    Qp = Qp / np.linalg.norm(Qp, axis=1, keepdims=True)
    M_old = quat_multiply(Qp, q[:, chi].reshape(-1, 4))
    u, d = quat_rotate(Qp, r_p), quat_rotate(M_old, r_c)  # both links, grandparent's frame
    S = shortest_arc(r_p, u)
    d_s = quat_rotate(quat_inverse(S), d)
    psi, phi = _cone_twist(a, r_p, r_c, d_s)
    psi, phi = psi.reshape(K, H), phi.reshape(K, H)
    ok = free & np.isfinite(phi) & (phi >= np.deg2rad(BENT_DEG))
    change = ok.copy()
    for i in range(H):
        if carry and ok[:, i].any():
            psi[:, i] = _carry(np.asarray(times, float), psi[:, i], ok[:, i])
            change[:, i] = free[:, i]
    psi = psi.reshape(-1)
    Qp_new = quat_multiply(S, axis_angle_quats(r_p, psi))
    x = quat_rotate(axis_angle_quats(r_p, -psi), d_s)
    # on the cone (bent keys): the hinge itself; else the shortest swing to the child
    hinge = axis_angle_quats(a, np.nan_to_num(phi.reshape(-1)))
    swing = shortest_arc(r_c, x)
    Qc_new = np.where(ok.reshape(-1, 1), hinge, swing)
    # the child's children keep their world rotations: M_new⁻¹ M_old Q_g
    turn = quat_multiply(quat_inverse(quat_multiply(Qp_new, Qc_new)), M_old).reshape(K, H, 4)
    new_p = Qp_new.reshape(K, H, 4)
    new_c = Qc_new.reshape(K, H, 4)
    twist, bent, bend = {}, {}, {}
    moved = [c for ks in kids for c in ks]
    alone = len(set(moved)) == len(moved) and not set(moved) & {*par, *chi}
    rows: list[tuple[np.ndarray, int, int]] = []
    for i, h in enumerate(hs):
        k = np.flatnonzero(change[:, i])
        q[k, h.parent], q[k, h.child] = new_p[k, i], new_c[k, i]
        for g in kids[i]:
            if alone:  # no hinge moves another's joints: all children turned at once
                rows.append((k, i, g))
            else:
                q[k, g] = quat_multiply(turn[k, i], q[k, g])
        twist[h.name] = np.where(free[:, i], twist_angles(q[:, h.parent], h.r_parent), np.nan)
        bent[h.name] = ok[:, i]
        bend[h.name] = np.rad2deg(phi[:, i])
    if rows and sum(len(r[0]) for r in rows):
        k = np.concatenate([r[0] for r in rows])
        i = np.concatenate([np.full(len(r[0]), r[1]) for r in rows])
        g = np.concatenate([np.full(len(r[0]), r[2]) for r in rows])
        q[k, g] = quat_multiply(turn[k, i], q[k, g])
    return HingeTwist(q, twist, bent, bend, axis_turn)


def _axes(hs: tuple[Hinge, ...], q: np.ndarray, held: np.ndarray
          ) -> tuple[np.ndarray, dict[str, float]]:
    """(H, 3) each hinge's axis: fitted (`fit_axis`) from the keys whose parent is held
    and child free (the parent's frame is the user's there), else its rest axis; and the
    fitted ones' turn about the parent link, degrees."""
    axes = np.array([h.axis for h in hs])
    turn: dict[str, float] = {}
    known = held[:, [h.parent for h in hs]] & ~held[:, [h.child for h in hs]]  # (K, H)
    for i in np.flatnonzero(known.any(axis=0)):  # none, unless a parent's twist is entered
        h, k = hs[i], np.flatnonzero(known[:, i])
        x = quat_rotate(q[k, h.child], np.broadcast_to(h.r_child, (len(k), 3)))
        a, fitted = fit_axis(h, x / np.linalg.norm(x, axis=1, keepdims=True))
        if fitted:
            axes[i] = a
            turn[h.name] = float(np.degrees(np.arctan2(np.cross(h.axis, a) @ h.r_parent,
                                                       h.axis @ a)))
    return axes, turn
