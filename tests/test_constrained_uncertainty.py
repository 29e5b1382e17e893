"""Direction uncertainty per link and keyframe: it tracks the real error of noisy traces
and grows with short segments, narrow ray angles and large residuals."""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr
from test_constrained_solve import analytic, direction_errors, load, noisy

from nodes.anim.camera import orbit_camera
from nodes.anim.rig import CameraRig, ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey
from nodes.rotoscope.uncertainty import link_uncertainty

SK = humanoid17()
REST = np.tile([0, 0, 0, 1.0], (17, 1))


def test_uncertainty_tracks_the_real_error() -> None:
    sk, frames, roots, quats = load("walk_05_01")
    rig = two_view_rig("perspective")
    keys = noisy(rig, sk, frames, roots, quats, 3.0, seed=41)
    err = direction_errors(sk, analytic(rig, sk, keys), quats)
    u = link_uncertainty(rig, sk, keys, prior_sigma_px=3.0)
    per_link_rms = np.sqrt((err ** 2).mean(axis=0))
    assert spearmanr(np.nanmean(u.deg, axis=0), per_link_rms)[0] > 0.8
    ratio = np.sqrt(np.nanmean(u.deg ** 2)) / np.sqrt((err ** 2).mean())
    assert 0.5 < ratio < 2.0
    worst = u.worst(3)
    assert [w[2] for w in worst] == sorted([w[2] for w in worst], reverse=True)
    assert u.report()["per_key"][int(frames[0])]["LeftUpLeg"]["length_px"] > 50


def test_short_narrow_and_noisy_links_are_less_certain() -> None:
    wide = two_view_rig("perspective")
    u = link_uncertainty(wide, SK, [ideal_trace_key(wide, SK, 0, SK.rest_positions[0], REST)])
    c = {n: i for i, n in enumerate(SK.links)}
    assert u.deg[0, c["LeftHand"]] > u.deg[0, c["LeftArm"]]  # 18 cm vs 28 cm
    assert np.allclose(u.ray_angle_deg[0], 90.0, atol=20.0)  # hands reach out: ~75°
    narrow = CameraRig("calibrated", (orbit_camera("front", 0.0), orbit_camera("side", 20.0)))
    un = link_uncertainty(narrow, SK, [ideal_trace_key(narrow, SK, 0, SK.rest_positions[0],
                                                       REST)])
    assert un.deg[0, c["LeftUpLeg"]] > 2 * u.deg[0, c["LeftUpLeg"]]
    key = ideal_trace_key(wide, SK, 0, SK.rest_positions[0], REST)
    front = dict(key.segments["front"])
    front["LeftArm"] = front["LeftArm"] + [[0.0, 8.0], [0.0, -8.0]]
    off = TraceKey(0, {**key.segments, "front": front}, key.twist, key.root)
    uo = link_uncertainty(wide, SK, [off])
    assert uo.residual_px[0, c["LeftArm"]] > 1.0
    assert uo.deg[0, c["LeftArm"]] > 2 * u.deg[0, c["LeftArm"]]


def test_untraced_link_has_no_estimate() -> None:
    rig = two_view_rig("perspective")
    key = ideal_trace_key(rig, SK, 0, SK.rest_positions[0], REST)
    side = {n: s for n, s in key.segments["side"].items() if n != "Neck"}
    u = link_uncertainty(rig, SK, [TraceKey(0, {**key.segments, "side": side})])
    assert np.isnan(u.deg[0, SK.links.index("Neck")])
    assert np.isfinite(np.delete(u.deg[0], SK.links.index("Neck"))).all()
