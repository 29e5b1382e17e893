"""The real-capture template runs headless on the shipped demo (graphs/data/real/), and the
figure fit recovers a known actor's bones."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodegraph import Graph
from nodegraph.cli import main
from nodes.anim.bvh import read_bvh
from nodes.anim.motion import forward_kinematics
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.fit_figure import fit_lengths, mirror_name, scaled_skeleton

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "graphs" / "real_capture.graph.json"


def test_template_runs_headless_on_the_shipped_demo(tmp_path, detection_cache):
    out = tmp_path / "out"
    assert main(["run", str(TEMPLATE), "--out", str(out), "--quiet",
                 "--set", f"detect.cache_dir={detection_cache}"]) == 0
    sk, clip = read_bvh(out / "real_capture.bvh")
    assert clip.channels.shape[0] >= 95  # the demo's 100 frames (stride-2 keys interpolated)
    assert (out / "real_capture.glb").stat().st_size > 10_000
    cap = cv2.VideoCapture(str(out / "real_capture_over_cam01.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) >= 95
    assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 1080  # over the real cam01 footage
    # the reports say what was done
    g = Graph.load(TEMPLATE)
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.evaluate("detect.report", "fit.report", "refine.report")
    det, fit = g.outputs("detect")["report"], g.outputs("fit")["report"]
    assert det["detected_now"] == {f"cam0{i}": 0 for i in range(1, 5)}  # all cached now
    assert det["swaps"]["swaps_fixed"] > 0
    # the phones' offsets: cam03 runs 3 frames behind (the issue's leave-one-out error
    # drops most with cam03 shifted +3); refined from the motion sync by the epipolar test
    assert det["sync"]["offsets"] == {"cam01": 0, "cam02": 1, "cam03": 3, "cam04": 0}
    assert fit["fitted_m"]["LeftUpLeg"] == fit["fitted_m"]["RightUpLeg"]  # symmetric
    assert 0.3 < fit["fitted_m"]["LeftUpLeg"] < 0.5  # a real thigh, metres
    assert fit["bone_spread_pct"] < 10.0


def _segments_of(sk, frames: int = 20, noise: float = 0.0):
    """Triangulated-segment stand-ins: the skeleton's links posed over `frames` frames."""
    from nodes.anim.segments import Segments3D

    rng = np.random.default_rng(0)
    out = []
    for f in range(frames):
        quats = Rotation.from_rotvec(rng.normal(0, 0.3, (len(sk), 3))).as_quat()
        j, t = forward_kinematics(sk, np.array([0.0, 1.0, 0.0]), quats[None], with_tips=True)
        segs = {n: np.array([j[0, sk.index(n)], t[0, sk.index(n)]])
                + rng.normal(0, noise, (2, 3)) for n in sk.links}
        out.append(Segments3D(f, "m", segs, {}, None, {}))
    return out


def test_fit_recovers_a_known_actor():
    sk = humanoid17()
    want = {n: 1.1 * L for n, L in zip(sk.links, np.linalg.norm(
        sk.tip_offsets[sk.link_indices], axis=1), strict=True)}
    want["LeftUpLeg"] = want["RightUpLeg"] = 0.47
    actor = scaled_skeleton(sk, want, {"LeftArm|RightArm": 0.40})
    segs = _segments_of(actor, noise=0.002)
    lengths, widths, rep = fit_lengths(sk, segs)
    for n, L in want.items():
        assert lengths[n] == pytest.approx(L, abs=0.004), n
    assert widths["LeftArm|RightArm"] == pytest.approx(0.40, abs=0.004)
    fitted = scaled_skeleton(sk, lengths, widths)
    got = np.linalg.norm(fitted.tip_offsets[fitted.link_indices], axis=1)
    assert np.allclose(got, [lengths[n] for n in sk.links])
    assert rep["bone_spread_pct"] < 3.0


def test_fit_is_symmetric_and_robust_to_outliers():
    sk = humanoid17()
    segs = _segments_of(sk)
    bad = segs[3].segments["LeftLeg"].copy()
    bad[1] = bad[0] + 5 * (bad[1] - bad[0])  # a wild triangulation in one key
    segs[3].segments["LeftLeg"] = bad
    lengths, _, _ = fit_lengths(sk, segs)
    assert lengths["LeftLeg"] == lengths["RightLeg"]
    assert lengths["LeftLeg"] == pytest.approx(0.42, abs=1e-6)


def test_mirror_names():
    assert mirror_name("LeftArm") == "RightArm"
    assert mirror_name("rShldr") == "lShldr"
    assert mirror_name("upperarm.L") == "upperarm.R"
    assert mirror_name("Spine") is None


def test_the_template_on_the_users_cmu_rig_traces_the_spine(tmp_path, detection_cache):
    """Real footage on an imported skeleton: the spine and neck come from the rig's rest
    pose (torso and neck points), so they bend with the actor instead of staying at rest."""
    g = Graph.load(TEMPLATE)
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.set_param("figure", "source", "bvh")
    g.set_param("figure", "file", str(ROOT.parent / "shared" / "data" / "mocap" /
                                      "walk_05_01.bvh"))
    g.evaluate("detect.report", "refine.poses")
    untraced = g.outputs("detect")["report"]["untraced_links"]
    assert not {"LowerBack", "Spine", "Spine1", "Neck", "Neck1"} & set(untraced)
    assert "Head" in untraced
    poses = g.outputs("refine")["poses"]
    sk = next(iter(poses.values())).skeleton
    spine = [sk.index(n) for n in ("LowerBack", "Spine", "Spine1")]
    bend = [np.rad2deg(Rotation.from_quat(p.quats[spine]).magnitude()).max()
            for p in poses.values()]
    assert max(bend) > 5.0  # the actor leans over: the spine is not left at rest


def test_the_template_on_a_rig_under_a_reference_root_solves(tmp_path, detection_cache):
    """A MotionBuilder export's Reference root (zero offset, under the hips): the refine
    handed on zero quaternions for it and the hips, and interpolate failed ("Found zero
    norm quaternions"); the clip is made now."""
    from skeleton_files import reference_rooted, rest_bvh

    from nodes.anim import humanoid17

    p = tmp_path / "mobu.bvh"
    p.write_text(reference_rooted(rest_bvh(humanoid17())))
    g = Graph.load(TEMPLATE)
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.set_param("figure", "source", "bvh")
    g.set_param("figure", "file", str(p))
    g.evaluate("interpolate.clip")
    poses = g.outputs("refine")["poses"]
    q = np.array([pose.quats for pose in poses.values()])
    assert np.isfinite(q).all() and np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    assert np.isfinite(g.outputs("interpolate")["clip"].positions()).all()
