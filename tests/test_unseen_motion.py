"""Issue 19: the solve on motion beyond the walks it was tuned on, with and without a
hand-entered twist, and against injected detector outliers (cases: tests/motion_cases.py,
traces and measures: tests/solve_runs.py). Small clips, so the file stays fast."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import solve_runs as sr
from motion_cases import (
    MotionCase,
    all_cases,
    exaggerated_kick,
    leg_joints,
    mirror_partners,
    mirrored,
    retimed,
    walk,
)
from scipy.spatial.transform import Rotation

from nodes.anim.motion import forward_kinematics
from nodes.anim.rotations import link_twists
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.hinge_twist import hinges
from nodes.rotoscope.limb_swaps import limbs

KEYS = 8  # keyframes per case in the noiseless tests: enough for the clip prior (8)
OUTLIER_KEYS = 20  # the outlier clips: 5% of their endpoints is a dozen or more


@pytest.fixture(scope="module")
def cases() -> dict[str, MotionCase]:
    return {c.name: c for c in all_cases()}


CASE_NAMES = [c.name for c in all_cases()]
CAMS = sr.rig(4.0)


def _solve(case: MotionCase, twist: bool, methods=sr.METHODS, sigma: float = 0.0,
           seed: int = 0) -> dict[str, sr.Run]:
    keys = sr.trace_keys(case, CAMS, sigma, seed, twist=twist)
    return sr.run_methods(case.skeleton, CAMS, keys, methods)


# --- the cases are what they say ---------------------------------------------------------

def test_cases_cover_every_family_and_kind(cases):
    assert {c.family for c in cases.values()} == {"cmu31", "cmu31_asf", "daz43", "humanoid17"}
    kinds = {c.kind for c in cases.values()}
    assert {"kick_punch", "mirrored", "retimed", "turn", "kick", "jump", "spin"} <= kinds
    assert sum(c.kind != "walk" for c in cases.values()) >= 6


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01"])
def test_mirroring_twice_is_the_original_and_swaps_the_legs(name):
    w = walk(name).head(8)
    back = mirrored(mirrored(w))
    assert np.allclose(np.abs((back.quats * w.quats).sum(-1)), 1.0, atol=1e-12)
    assert np.allclose(back.roots, w.roots)
    sk = w.skeleton
    part = mirror_partners(sk)
    assert (part != np.arange(len(sk))).sum() >= 8  # both legs and arms are paired
    # the mirrored left foot goes where the right foot went, reflected (skeletons are
    # nearly symmetric: CMU's feet differ by a few mm, so only roughly)
    m = mirrored(w)
    a, b = forward_kinematics(sk, w.roots, w.quats), forward_kinematics(sk, m.roots, m.quats)
    assert np.abs(b[:, part] * [-1, 1, 1] - a).max() < 0.03


def test_retiming_plays_the_whole_walk_faster():
    src, fast = walk("walk_02_01", step=1), retimed("walk_02_01", (1.75, 1.75), step=1)
    assert len(fast.frames) == pytest.approx(len(src.frames) / 1.75, abs=2)
    assert np.allclose(fast.roots[[0, -1]], src.roots[[0, -1]], atol=1e-3)
    # between source frames: slerped, so unit quaternions off the source's samples
    assert np.allclose(np.linalg.norm(fast.quats, axis=-1), 1.0)
    assert not np.isin(np.round(fast.roots[:, 2], 9), np.round(src.roots[:, 2], 9)).all()


def test_the_kick_lifts_the_foot_far_above_the_walk():
    w, k = walk("walk_05_01", step=1), exaggerated_kick("walk_05_01", side=-1.0, step=1)
    foot = w.skeleton.index("RightFoot")
    hw = forward_kinematics(w.skeleton, w.roots, w.quats)[:, foot, 1]
    hk = forward_kinematics(k.skeleton, k.roots, k.quats)[:, foot, 1]
    assert hk.max() > hw.max() + 0.2
    assert k.roots[:, 1].max() > w.roots[:, 1].max() + 0.05


def test_the_jump_leaves_the_ground(cases):
    for name in ("walk_05_01_jump", "walk_02_01_jump"):
        c = cases[name]
        assert np.ptp(c.roots[:, 1]) > 0.5
        bend = Rotation.from_quat(c.quats.reshape(-1, 4)).magnitude().max()
        assert np.rad2deg(bend) > 60  # knees really flex


# --- noiseless: exact ----------------------------------------------------------------------

@pytest.mark.parametrize("name", CASE_NAMES)
def test_noiseless_exact_with_twist_entered(cases, name):
    case = cases[name].head(KEYS)
    for m, run in _solve(case, twist=True).items():
        ang, mm = sr.direction_errors(case, run.poses)
        assert ang.max() <= 1e-6, (m, ang.max())
        assert mm.max() <= 1e-6, (m, mm.max())
        shown, hidden = sr.twist_links(case.skeleton)
        tw = sr.orientation_errors(case, run.poses, shown + hidden)
        assert tw.max() <= 1e-6, (m, tw.max())
        assert np.abs(sr.bone_length_errors(case, run.poses)).max() <= 1e-9


@pytest.mark.parametrize("name", CASE_NAMES)
def test_noiseless_without_twist_long_links_exact_and_shown_twist_exact(cases, name):
    case = cases[name].head(KEYS)
    long = sr.long_links(case.skeleton)
    shown, _ = sr.twist_links(case.skeleton)
    assert shown, "every family has a pelvis or chest the traces show the twist of"
    for m, run in _solve(case, twist=False).items():
        ang, _ = sr.direction_errors(case, run.poses)
        assert ang[:, long].max() <= 1e-6, (m, ang[:, long].max())
        assert sr.orientation_errors(case, run.poses, shown).max() <= 1.0, m
        assert np.abs(sr.bone_length_errors(case, run.poses)).max() <= 1e-9


@pytest.mark.xfail(strict=True, reason="issue 19 §1: unobservable, not unbuilt. A neck and "
                   "head over untraced eyes carry no traced point off their axes in any "
                   "keyframe, and nothing above them sums their twist: they follow the chest "
                   "(2-14° off on the walks). The spine between pelvis and chest shows only "
                   "its sum, shared evenly (spine_twist.py): 0.4° on CMU, 1.2° on Daz, whose "
                   "true split is 3:1. Only face landmarks show a head turn (detect_pose's "
                   "face_heading); these stick traces carry none")
@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01_jump", "walk_02_01"])
def test_noiseless_without_twist_every_twist_link_within_1deg(cases, name):
    case = cases[name].head(KEYS)
    shown, hidden = sr.twist_links(case.skeleton)
    run = _solve(case, twist=False, methods=("constrained+temporal",))["constrained+temporal"]
    assert sr.orientation_errors(case, run.poses, shown + hidden).max() <= 1.0


_ELBOW_AXIS_XFAIL = pytest.mark.xfail(strict=True, reason=(
    "issue 19 §2: unobservable, not unbuilt. CMU's mocap elbows (and the Daz walk "
    "retargeted from it) flex about the rest pose's axis turned 30° about the upper arm's "
    "own axis (measured: 30.0°, 0.0° out of that plane; Daz 30.1°, 3.4° out), the one "
    "turn no trace shows: with the upper arm's twist free, a hinge about either axis gives "
    "the same world pose, the upper arm's twist 30° apart. The forearm's directions in the "
    "upper arm's swing-only frame sweep no plane (its true twist varies 6-11° and averages "
    "-19..+17°: their best plane is 17-87° off the true axis), so fitting it from the traces "
    "would also break the kick-punch, whose rest axis is exact. Given the upper arms' "
    "twist at a few keys the axis is fitted (hinge_twist.fit_axis; the test below). "
    "Elbows 1-6° past the true range + 5°; walk_05_01's thumbs too (to 1.6°: the hands' "
    "twist is hidden)"))


@pytest.mark.parametrize("name", [pytest.param("walk_05_01", marks=_ELBOW_AXIS_XFAIL),
                                  pytest.param("walk_02_01", marks=_ELBOW_AXIS_XFAIL),
                                  "kick_punch"])
def test_noiseless_result_keeps_the_true_joint_limits(cases, name):
    case = cases[name].head(KEYS)
    run = _solve(case, twist=True, methods=("constrained+temporal",))["constrained+temporal"]
    # 5° of slack: a hinge prior may straighten the few degrees of side-play real knees have
    breaks = sr.limit_breaks(case, run.poses, margin_deg=5.0)
    assert not breaks, breaks[:5]


def _with_hinge_parents_twist(case: MotionCase, keys: list, every: int) -> list:
    """The keys with the true twist of every knee's and elbow's parent (thighs, upper
    arms) entered at every `every`-th key, as an animator would type it at a few."""
    sk = case.skeleton
    names = [sk.names[h.parent] for h in hinges(sk)]
    out = []
    for k, key in enumerate(keys):
        if k % every == 0:
            tw = link_twists(sk, case.quats[k:k + 1])[0]
            key = replace(key, twist={**key.twist, **{n: float(tw[sk.index(n)]) for n in names}})
        out.append(key)
    return out


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01", "kick_punch",
                                  "walk_05_01_kick_left_cmu31_asf", "walk_02_01_jump"])
def test_noiseless_hinges_keep_the_true_limits_given_their_parents_twist_at_a_few_keys(
        cases, name):
    """The twist of the thighs and upper arms entered at every third key: their frames
    show each hinge's axis (hinge_twist.fit_axis), so CMU's and Daz's elbows, which flex
    about an axis 30° off the rest pose's, hinge about theirs at the other keys too and
    the thighs, shins, upper arms and forearms keep the true clip's range (+5°): what
    _ELBOW_AXIS_XFAIL cannot have without an entry."""
    case = cases[name].head(KEYS)
    sk = case.skeleton
    keys = _with_hinge_parents_twist(case, sr.trace_keys(case, CAMS, 0.0, twist=True), 3)
    run = sr.run_methods(sk, CAMS, keys, ("constrained+temporal",))["constrained+temporal"]
    limbs = {sk.names[j] for h in hinges(sk) for j in (h.parent, h.child)}
    breaks = [b for b in sr.limit_breaks(case, run.poses, margin_deg=5.0) if b[1] in limbs]
    assert not breaks, breaks[:5]


def test_the_report_names_the_fitted_hinge_axes(cases):
    """CMU's elbows flex about the rest axis turned 30° about the upper arm (outwards on
    both sides, so -30° / +30° about the left / right upper arm's own axis), its knees
    about the rest axis (0.2°): what the keys with their parents' twist entered show."""
    case = cases["walk_05_01"].head(KEYS)
    keys = _with_hinge_parents_twist(case, sr.trace_keys(case, CAMS, 0.0, twist=True), 3)
    res = constrained_solve(case.skeleton, CAMS, keys, sr.analytic(case.skeleton, CAMS, keys),
                            ConstrainedParams(temporal=sr.TEMPORAL))
    turn = res.report()["hinge_axis_turn_deg"]
    assert turn == pytest.approx({"LeftForeArm": -30.0, "RightForeArm": 30.0,
                                  "LeftLeg": 0.2, "RightLeg": 0.2}, abs=0.05)
    assert "hinge_axis_turn_deg" not in constrained_solve(
        case.skeleton, CAMS, sr.trace_keys(case, CAMS, 0.0, twist=True),
        sr.analytic(case.skeleton, CAMS, keys), ConstrainedParams(temporal=sr.TEMPORAL)
    ).report()


LEG_CASES = ["walk_05_01", "walk_02_01", "kick_punch", "walk_05_01_kick_left_cmu31_asf"]


@pytest.mark.parametrize("twist", [True, False])
@pytest.mark.parametrize("name", LEG_CASES)
def test_noiseless_knees_hinge_within_the_true_limits_on_every_family(cases, name, twist):
    """The knee flexes about the axis the rest pose implies on every family (CMU, its ASF
    names, Daz, humanoid17): the thigh, shin and foot keep the true clip's range (they
    broke it by up to 4° with the thigh at zero twist), entered twist or not."""
    case = cases[name].head(KEYS)
    run = _solve(case, twist=twist, methods=("constrained+temporal",))["constrained+temporal"]
    legs = {case.skeleton.names[j] for side in (1.0, -1.0) for j in leg_joints(case.skeleton,
                                                                              side)}
    breaks = [b for b in sr.limit_breaks(case, run.poses, margin_deg=5.0) if b[1] in legs]
    assert not breaks, breaks[:5]


# --- peaks -----------------------------------------------------------------------------------

def _ankle_height(case: MotionCase, roots: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """(K,) height of the kicking leg's ankle (the side whose ankle rises most)."""
    sk = case.skeleton
    pos = forward_kinematics(sk, roots, quats)
    ankles = [leg_joints(sk, side)[2] for side in (1.0, -1.0)]
    a = max(ankles, key=lambda j: np.ptp(forward_kinematics(
        sk, case.roots, case.quats)[:, j, 1]))
    return pos[:, a, 1]


def _around_peak(case: MotionCase, half: int = 6) -> MotionCase:
    """The keyframes within `half` of the kick's highest ankle (a short clip, the peak inside)."""
    k = int(np.argmax(_ankle_height(case, case.roots, case.quats)))
    lo, hi = max(k - half, 0), k + half + 1
    return replace(case, frames=case.frames[lo:hi], roots=case.roots[lo:hi],
                   quats=case.quats[lo:hi])


@pytest.mark.parametrize("sigma", [0.0, 3.0])
@pytest.mark.parametrize("name", ["kick_punch", "walk_05_01_kick_right", "walk_02_01_kick_left"])
def test_the_kicks_peak_stays_within_2pct_after_temporal(cases, name, sigma):
    case = _around_peak(cases[name])
    run = _solve(case, twist=False, methods=("constrained+temporal",), sigma=sigma,
                 seed=11)["constrained+temporal"]
    true = _ankle_height(case, case.roots, case.quats)
    got = _ankle_height(case, np.array([p.root for p in run.poses]),
                        np.array([p.quats for p in run.poses]))
    k = int(np.argmax(true))
    assert 0 < k < len(true) - 1  # the peak is inside the clip, where the pull acts
    assert 100.0 * (true[k] - got[k]) / np.ptp(true) <= 2.0
    if sigma == 0:
        assert sr.peak_flattening(case, run.poses) <= 1e-6


# --- outliers --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["walk_05_01", "walk_05_01_jump", "kick_punch",
                                  "walk_02_01_turn180", "walk_02_01"])
def test_injected_outliers_cost_under_half_a_degree_on_long_links(cases, name):
    case = cases[name].head(OUTLIER_KEYS)
    keys = sr.trace_keys(case, CAMS, 0.0, twist=False)
    bad, what = sr.with_outliers(keys, case.skeleton, seed=3, fraction=0.05, px=30.0)
    assert len(what.moved) > 10
    long = sr.long_links(case.skeleton)
    for m, run in sr.run_methods(case.skeleton, CAMS, bad, ("constrained",
                                                             "constrained+temporal")).items():
        ang, _ = sr.direction_errors(case, run.poses)
        assert ang[:, long].mean() < 0.5, (m, ang[:, long].mean())


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01", "kick_punch"])
def test_left_right_swaps_do_not_pull_the_rest_of_the_figure(cases, name):
    """A detector's L/R swap of a limb pair in one view (10% of the keys): the long links
    none of whose own segments were swapped stay within 0.5° of the truth (noiseless)."""
    case = cases[name].head(OUTLIER_KEYS)
    keys = sr.trace_keys(case, CAMS, 0.0, twist=False)
    bad, what = sr.with_outliers(keys, case.skeleton, seed=3, fraction=0.0, swap_keys=0.1)
    assert what.swapped
    rest = ~sr.touched(what, case.frames, case.skeleton) & sr.long_links(case.skeleton)[None]
    for m, run in sr.run_methods(case.skeleton, CAMS, bad, ("constrained",
                                                             "constrained+temporal")).items():
        ang, _ = sr.direction_errors(case, run.poses)
        assert ang[rest].mean() < 0.5, (m, ang[rest].mean())


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01", "kick_punch",
                                  "walk_02_01_turn180"])
def test_one_view_left_right_swaps_are_undone_and_the_limb_recovered(cases, name):
    """A detector's L/R swap of a limb in one view (10% of the keys), noiseless: the solve
    finds each swap (key and view), lists it in its report, and the swapped limb itself
    comes back within 1° (limb_swaps.py), with and without the temporal stage."""
    case = cases[name].head(OUTLIER_KEYS)
    keys = sr.trace_keys(case, CAMS, 0.0, twist=False)
    bad, what = sr.with_outliers(keys, case.skeleton, seed=3, fraction=0.0, swap_keys=0.1)
    injected = {(int(case.frames[k]), v) for k, v, _, _ in what.swapped}
    assert len(injected) == 2
    swapped = sr.touched(what, case.frames, case.skeleton)
    init = sr.analytic(case.skeleton, CAMS, bad)
    for temporal in (0.0, sr.TEMPORAL):
        res = constrained_solve(case.skeleton, CAMS, bad, init,
                                ConstrainedParams(temporal=temporal))
        assert {(f, v) for f, v, _ in res.swaps} == injected
        report = res.report()
        assert report["swaps_fixed"] == len(injected)
        for f, v in injected:
            assert [s["view"] for s in report["per_key"][f]["swaps_fixed"]] == [v]
        ang, _ = sr.direction_errors(case, res.poses)
        assert ang[swapped].max() <= 1.0, (temporal, ang[swapped].max())


@pytest.mark.parametrize("name", ["walk_05_01", "walk_02_01_jump", "kick_punch_mirrored",
                                  "walk_05_01_kick_left_cmu31_asf"])
def test_clean_traces_have_no_swap_found(cases, name):
    case = cases[name].head(OUTLIER_KEYS)
    keys = sr.trace_keys(case, CAMS, 3.0, seed=7, twist=False)
    res = constrained_solve(case.skeleton, CAMS, keys, sr.analytic(case.skeleton, CAMS, keys),
                            ConstrainedParams(temporal=sr.TEMPORAL))
    assert res.swaps == () and res.report()["swaps_fixed"] == 0


def test_every_family_has_two_limbs_of_left_right_pairs(cases):
    for family in ("cmu31", "cmu31_asf", "daz43", "humanoid17"):
        sk = next(c for c in cases.values() if c.family == family).skeleton
        found = limbs(sk)
        assert len(found) == 2, (family, found)
        for _, pairs in found:
            assert len(pairs) >= 3
            for left, right in pairs:  # the left link on the skeleton's +x side at rest
                i, j = sk.index(sk.links[left]), sk.index(sk.links[right])
                assert sk.rest_tips[i, 0] > 0 > sk.rest_tips[j, 0]


def test_injected_outliers_are_what_they_claim():
    case = walk("walk_02_01").head(20)
    keys = sr.trace_keys(case, CAMS, 0.0, twist=False)
    bad, what = sr.with_outliers(keys, case.skeleton, seed=1, fraction=0.05, px=30.0,
                                 swap_keys=0.2)
    n_ends = sum(2 * len(links) for k in keys for links in k.segments.values())
    assert len(what.moved) == round(0.05 * n_ends)
    for k, v, link, e in what.moved:
        if not any(s[0] == k and s[1] == v and link in s[2:] for s in what.swapped):
            d = np.linalg.norm(bad[k].segments[v][link][e] - keys[k].segments[v][link][e])
            assert d == pytest.approx(30.0)
    assert what.swapped and all(np.array_equal(bad[k].segments[v][left],
                                               keys[k].segments[v][right])
                                for k, v, left, right in what.swapped
                                if not any(m[:3] in ((k, v, left), (k, v, right))
                                           for m in what.moved))
