"""Feet on the floor (editing.floor_contact) and the mannequin they are measured on."""

from __future__ import annotations

import numpy as np

from nodes.anim import Clip, humanoid17
from nodes.anim.mannequin import capsules, guess_feet, mannequin_mesh
from nodes.editing.floor_contact import ground_clip, ground_shift, sole_heights

FEET = ["LeftFoot", "RightFoot"]


def _walkish(depth: float) -> Clip:
    sk = humanoid17()
    F = 60
    t = np.arange(F) / 30
    ch = np.zeros((F, len(sk), 3))
    ch[:, sk.index("LeftUpLeg"), 1] = 25 * np.sin(2 * np.pi * t)  # X rotation (ZXY order)
    ch[:, sk.index("RightUpLeg"), 1] = -25 * np.sin(2 * np.pi * t)
    ch[:, sk.index("LeftLeg"), 1] = 20 * (1 + np.sin(2 * np.pi * t))
    root = np.tile(sk.rest_positions[0], (F, 1))
    root[:, 1] -= depth  # the whole figure sunk into the floor
    return Clip(sk, 30.0, root, ch)


def test_sunk_figure_is_lifted_and_stance_foot_sits_on_the_floor() -> None:
    clip = _walkish(0.03)
    assert sole_heights(clip, FEET).min() < -0.02
    out, report = ground_clip(clip, FEET, contact_tol=0.01)
    h = sole_heights(out, FEET)
    low = h.min(axis=1)
    assert low.min() > -1e-9 and report["max_depth_before_mm"] > 20
    assert report["max_depth_after_mm"] == 0
    down = low < 0.01
    assert down.any() and np.abs(low[down]).max() < 1e-9
    assert np.allclose(out.channels, clip.channels)  # shape untouched, only the root moves
    assert np.allclose(out.root[:, [0, 2]], clip.root[:, [0, 2]])


def test_shift_fades_out_as_the_foot_lifts() -> None:
    gap = np.linspace(-0.02, 0.05, 701)
    s = ground_shift(gap, 0.0, 0.01)
    assert np.allclose(s[gap < 0.01], -gap[gap < 0.01])
    assert np.all(s[gap >= 0.02] == 0)
    assert np.abs(np.diff(s)).max() < 2e-4  # continuous


def test_mannequin_is_one_connected_body_with_blended_joints() -> None:
    sk = humanoid17()
    caps = capsules(sk, guess_feet(sk))
    rest = sk.rest_positions
    seg = [(rest[c.joint] + c.a, rest[c.joint] + c.b, c.radius) for c in caps]

    def dist(s1, s2) -> float:  # closest distance between two segments, by sampling
        t = np.linspace(0, 1, 41)
        p = s1[0] + t[:, None] * (s1[1] - s1[0])
        q = s2[0] + t[:, None] * (s2[1] - s2[0])
        return float(np.linalg.norm(p[:, None] - q[None], axis=-1).min())

    n = len(seg)
    reach = {0}
    frontier = [0]
    while frontier:  # capsules that overlap are connected
        i = frontier.pop()
        for k in range(n):
            if k not in reach and dist(seg[i], seg[k]) < seg[i][2] + seg[k][2]:
                reach.add(k)
                frontier.append(k)
    assert len(reach) == n
    pos, nrm, jnt, w, idx = mannequin_mesh(sk, guess_feet(sk))
    assert np.allclose(w.sum(axis=1), 1)
    elbow = sk.index("LeftForeArm")
    blended = (jnt[:, 0] == elbow) & (w[:, 1] > 0.25)
    assert blended.any() and set(jnt[blended, 1]) == {sk.index("LeftArm")}
    assert abs(pos[:, 1].min()) < 1e-9  # standing, the soles are on the floor
    head = [c for c in caps if c.joint == sk.index("Head")][0]
    torso = [c for c in caps if c.joint == sk.index("Chest")][0]
    arm = [c for c in caps if c.joint == sk.index("LeftArm")][0]
    assert torso.radius > head.radius > arm.radius


def test_feet_are_found_by_name_on_other_rigs() -> None:
    import warnings

    from mocap_walks import CLIPS, MOCAP

    from nodes.anim.bvh import read_bvh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk, _ = read_bvh(MOCAP / "walk_02_01.bvh", scale=CLIPS["walk_02_01"])
    assert sorted(guess_feet(sk)) == ["lFoot", "rFoot"]
