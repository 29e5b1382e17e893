"""Knees and elbows as hinges (nodes/rotoscope/hinge_twist.py): found by name on every
skeleton family, flexion axes from the rest pose, the world pose untouched, the true
hinge recovered where the rig flexes about that axis, held joints left alone."""

from __future__ import annotations

import numpy as np
import pytest
from motion_cases import all_cases
from scipy.spatial.transform import Rotation

from nodes.anim.motion import forward_kinematics, world_rotations
from nodes.anim.rotations import shortest_arc
from nodes.anim.skeleton import Skeleton
from nodes.rotoscope.hinge_twist import BENT_DEG, apply_hinges, fit_axis, hinges


@pytest.fixture(scope="module")
def cases():
    return {c.name: c for c in all_cases()}


def swing_only(sk: Skeleton, quats: np.ndarray) -> np.ndarray:
    """The same world directions with every non-twist link at zero twist about its own
    axis (the solves' convention), joint by joint from the root."""
    W = world_rotations(sk, quats)
    out = np.array(quats, copy=True)
    Wn = W.copy()
    for j in range(1, len(sk)):
        p = sk.parents[j]
        if j not in set(sk.link_indices) or sk.joints[j].twist_link:
            out[:, j] = (Rotation.from_quat(Wn[:, p]).inv() * Rotation.from_quat(W[:, j])).as_quat()
        else:
            r = sk.tip_offsets[j] / np.linalg.norm(sk.tip_offsets[j])
            d = (Rotation.from_quat(Wn[:, p]).inv() * Rotation.from_quat(W[:, j])).apply(r)
            out[:, j] = shortest_arc(np.tile(r, (len(d), 1)), d)
        Wn[:, j] = (Rotation.from_quat(Wn[:, p]) * Rotation.from_quat(out[:, j])).as_quat()
    return out


@pytest.mark.parametrize("name, want", [
    ("walk_05_01", {"LeftLeg", "RightLeg", "LeftForeArm", "RightForeArm"}),
    ("walk_05_01_kick_left_cmu31_asf", {"ltibia", "rtibia", "lradius", "rradius"}),
    ("walk_02_01", {"lShin", "rShin", "lForeArm", "rForeArm"}),
    ("kick_punch", {"LeftLeg", "RightLeg", "LeftForeArm", "RightForeArm"})])
def test_every_family_has_its_knees_and_elbows(cases, name, want):
    sk = cases[name].skeleton
    hs = hinges(sk)
    assert {h.name for h in hs} == want
    for h in hs:
        assert abs(h.axis @ h.r_parent) < 1e-12  # a twist of the parent turns the axis
        # flexion swings a shin backwards (-Z), a forearm forwards (+Z): the figure faces +Z
        bend = Rotation.from_rotvec(np.deg2rad(30) * h.axis).apply(h.r_child) - h.r_child
        knee = h.name.lower().endswith(("leg", "shin", "tibia"))
        assert np.sign(bend[2]) == (-1 if knee else 1), h.name


def test_the_true_hinges_come_back_from_the_swing_only_pose(cases):
    """humanoid17's knees and elbows flex about the rest-pose axes: from its world pose
    in the solves' convention, the hinge step gives back the true local rotations of
    every bent thigh, shin, upper arm and forearm, and the world pose does not move."""
    case = cases["kick_punch"]
    sk = case.skeleton
    flat = swing_only(sk, case.quats)
    got = apply_hinges(sk, flat, case.frames.astype(float), np.zeros(flat.shape[:2], bool))
    a = forward_kinematics(sk, case.roots, flat, with_tips=True)
    b = forward_kinematics(sk, case.roots, got.quats, with_tips=True)
    assert np.abs(a[0] - b[0]).max() < 1e-12 and np.abs(a[1] - b[1]).max() < 1e-12
    checked = 0
    for h in hinges(sk):
        bent = got.bent[h.name]
        if not bent.any():  # the standing leg never bends past BENT_DEG
            continue
        checked += 1
        for j in (h.parent, h.child):
            err = (Rotation.from_quat(got.quats[bent, j]).inv()
                   * Rotation.from_quat(case.quats[bent, j])).magnitude()
            assert np.rad2deg(err).max() < 1e-6, (h.name, sk.names[j])
        # the straight keys carry a twist from their bent neighbours, not zero
        if (~bent).any():
            assert np.isfinite(got.twist_deg[h.name]).all()
        # the swing-only pose had the knee / elbow turning sideways
        side = np.rad2deg(np.abs(Rotation.from_quat(flat[bent, h.child]).as_rotvec()
                                 @ np.cross(h.axis, h.r_child)))
        assert side.max() > 5.0 or h.name.endswith("Leg"), h.name
    assert checked == 3  # both elbows and the kicking knee


def test_hand_set_joints_and_their_hinge_stay_as_they_are(cases):
    case = cases["walk_05_01"].head(6)
    sk = case.skeleton
    flat = swing_only(sk, case.quats)
    held = np.zeros(flat.shape[:2], bool)
    held[2, sk.index("LeftArm")] = True  # key 2's left upper arm was set by hand
    held[3, sk.index("LeftHand")] = True  # key 3's left hand (the forearm's child)
    got = apply_hinges(sk, flat, case.frames.astype(float), held)
    arm = [sk.index(n) for n in ("LeftArm", "LeftForeArm", "LeftHand")]
    for k in (2, 3):
        assert np.array_equal(got.quats[k, arm], flat[k, arm])
    assert np.isnan(got.twist_deg["LeftForeArm"][[2, 3]]).all()
    assert not np.allclose(got.quats[4, arm[0]], flat[4, arm[0]])  # the others hinge


def test_a_straight_limb_carries_the_twist_of_its_bent_neighbours():
    """A leg bent, straight, bent: the straight key's thigh twist is interpolated in time
    between the bent ones (its own bend shows no plane)."""
    from nodes.anim.skeleton import humanoid17
    sk = humanoid17()
    K, hip, knee = 3, sk.index("LeftUpLeg"), sk.index("LeftLeg")
    q = np.tile([0.0, 0.0, 0.0, 1.0], (K, len(sk), 1))
    twist = np.deg2rad([20.0, 0.0, 40.0])  # the true thigh twist (internal rotation)
    bend = np.deg2rad([50.0, 2.0, 60.0])
    q[:, hip] = Rotation.from_rotvec(twist[:, None] * [0.0, -1.0, 0.0]).as_quat()
    q[:, knee] = Rotation.from_rotvec(bend[:, None] * [1.0, 0.0, 0.0]).as_quat()
    flat = swing_only(sk, q)
    got = apply_hinges(sk, flat, np.array([0.0, 10.0, 30.0]), np.zeros((K, len(sk)), bool))
    t = got.twist_deg["LeftLeg"]
    assert got.bent["LeftLeg"].tolist() == [True, False, True]
    # about the thigh's own axis (rest: -Y), so +20° / +40°
    assert t[0] == pytest.approx(20.0, abs=1e-6) and t[2] == pytest.approx(40.0, abs=1e-6)
    assert t[1] == pytest.approx(20.0 + 20.0 * 10 / 30, abs=1e-6)  # 1/3 of the way
    assert np.rad2deg(bend[1]) < BENT_DEG


def test_without_carry_each_key_is_its_own(cases):
    """A per-key fit (no whole-clip stage): a straight key is left as it was and a bent
    key's result does not depend on the keys solved with it."""
    case = cases["walk_05_01"].head(8)
    sk = case.skeleton
    flat = swing_only(sk, case.quats)
    t = case.frames.astype(float)
    held = np.zeros(flat.shape[:2], bool)
    whole = apply_hinges(sk, flat, t, held, carry=False)
    for k in range(len(t)):
        one = apply_hinges(sk, flat[k:k + 1], t[k:k + 1], held[k:k + 1], carry=False)
        assert np.array_equal(one.quats[0], whole.quats[k]), k
    for h in hinges(sk):
        straight = ~whole.bent[h.name]
        assert np.array_equal(whole.quats[straight][:, [h.parent, h.child]],
                              flat[straight][:, [h.parent, h.child]])
    assert not all(b.all() for b in whole.bent.values())  # some limb is straight somewhere


def test_the_solve_reports_each_hinges_twist_and_bend(cases):
    import solve_runs as sr
    case = cases["kick_punch"].head(12)
    keys = sr.trace_keys(case, sr.rig(4.0), 0.0, twist=False)
    init = sr.analytic(case.skeleton, sr.rig(4.0), keys)
    from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
    rep = constrained_solve(case.skeleton, sr.rig(4.0), keys, init,
                            ConstrainedParams(temporal=1.0)).report()
    names = {h.name for h in hinges(case.skeleton)}
    assert set(rep["hinge_straight"]) == names
    for entry in rep["per_key"].values():
        assert set(entry["hinge_twist_deg"]) == names == set(entry["hinge_bend_deg"])
    bends = [e["hinge_bend_deg"]["LeftForeArm"] for e in rep["per_key"].values()]
    assert max(bends) > 60  # the guard's elbows are well bent


# --- the axis from keys whose parent's twist was entered ----------------------------------

def _tilted_arm(turn_deg: float, bends_deg, twists_deg):
    """humanoid17's left arm: the upper arm twisted, the elbow flexing about the rest axis
    turned `turn_deg` about the upper arm (a rig's convention, as CMU's 30°). Returns the
    skeleton, its elbow hinge, the true local rotations and the true axis."""
    from nodes.anim.skeleton import humanoid17
    sk = humanoid17()
    h = next(h for h in hinges(sk) if h.name == "LeftForeArm")
    axis = Rotation.from_rotvec(np.deg2rad(turn_deg) * h.r_parent).apply(h.axis)
    K = len(bends_deg)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (K, len(sk), 1))
    q[:, h.parent] = Rotation.from_rotvec(np.deg2rad(twists_deg)[:, None] * h.r_parent).as_quat()
    q[:, h.child] = Rotation.from_rotvec(np.deg2rad(bends_deg)[:, None] * axis).as_quat()
    return sk, h, q, axis


def _in_parent(h, q):
    return Rotation.from_quat(q[:, h.child]).apply(h.r_child)


def test_a_tilted_hinge_axis_comes_back_from_the_known_parent_frames():
    sk, h, q, axis = _tilted_arm(30.0, [20.0, 45.0, 70.0, 35.0], [0.0, -10.0, 15.0, 5.0])
    a, fitted = fit_axis(h, _in_parent(h, q))
    assert fitted and np.degrees(np.arccos(min(a @ axis, 1.0))) < 1e-6
    one, fitted = fit_axis(h, _in_parent(h, q)[:1])  # one bent key fixes the turn
    assert fitted and np.degrees(np.arccos(min(one @ axis, 1.0))) < 1e-6


def test_entered_parent_twist_at_a_few_keys_gives_the_hinge_its_axis_everywhere():
    """The upper arm's twist entered at keys 0 and 3 (held): their frames show the elbow's
    axis; every other key then hinges about it, so its upper arm twist and elbow come back
    exactly (about the rest axis they are off by the 30° turn), the world pose unmoved."""
    twists = [5.0, -10.0, 15.0, 0.0, 20.0, -5.0]
    sk, h, q, axis = _tilted_arm(30.0, [30.0, 45.0, 60.0, 25.0, 50.0, 40.0], twists)
    flat = swing_only(sk, q)
    held = np.zeros(flat.shape[:2], bool)
    held[[0, 3], h.parent] = True
    flat[[0, 3]] = q[[0, 3]]  # what the solve gives there: the entered twist
    t = np.arange(6, dtype=float)
    got = apply_hinges(sk, flat, t, held)
    assert got.axis_turn_deg == {"LeftForeArm": pytest.approx(30.0, abs=1e-6)}
    free = [1, 2, 4, 5]
    for j in (h.parent, h.child):
        err = (Rotation.from_quat(got.quats[free, j]).inv()
               * Rotation.from_quat(q[free, j])).magnitude()
        assert np.rad2deg(err).max() < 1e-6, sk.names[j]
    a = forward_kinematics(sk, np.zeros((6, 3)), flat, with_tips=True)
    b = forward_kinematics(sk, np.zeros((6, 3)), got.quats, with_tips=True)
    assert np.abs(a[1] - b[1]).max() < 1e-12
    rest = apply_hinges(sk, flat, t, np.zeros_like(held))  # nothing entered: rest axis
    assert not rest.axis_turn_deg
    assert rest.twist_deg["LeftForeArm"][free] == pytest.approx(
        np.array(twists)[free] + 30.0, abs=1e-6)  # the turn no trace shows


def test_a_barely_bent_elbow_keeps_the_rest_axis():
    sk, h, q, _ = _tilted_arm(30.0, [3.0, 8.0, BENT_DEG - 1.0], [0.0, 10.0, -5.0])
    a, fitted = fit_axis(h, _in_parent(h, q))
    assert not fitted and np.array_equal(a, h.axis)
    held = np.zeros(q.shape[:2], bool)
    held[:, h.parent] = True
    held[2, h.parent] = False
    assert not apply_hinges(sk, q, np.arange(3.0), held).axis_turn_deg


@pytest.mark.parametrize("turn", [-30.0, 0.0, 30.0])
def test_noise_moves_the_fitted_axis_a_little_and_never_flips_it(turn):
    """2° of direction noise on the forearm at 8 keys (15-40° bends, some near the guard):
    the axis stays within a few degrees of the truth, flexing the same way."""
    rng = np.random.default_rng(5)
    bends = rng.uniform(BENT_DEG, 40.0, 8)
    sk, h, q, axis = _tilted_arm(turn, bends, rng.uniform(-20, 20, 8))
    for _ in range(20):
        x = _in_parent(h, q)
        x = Rotation.from_rotvec(rng.normal(0, np.deg2rad(2.0), (8, 3))).apply(x)
        a, fitted = fit_axis(h, x)
        assert fitted
        assert np.degrees(np.arccos(np.clip(a @ axis, -1, 1))) < 8.0
