"""The face's heading from detected ears and nose (nodes/rotoscope/face_heading.py): the
twist of the link that ends at the ears, which no traced point shows."""

from __future__ import annotations

import numpy as np
import pytest
from test_detect_swaps import F, _detections, _landmarks_3d, _rig

from nodes.anim.trace import TraceKey
from nodes.rotoscope.detections import merge_suggestions
from nodes.rotoscope.face_heading import face_heading, face_headings, fill_gaps


@pytest.mark.parametrize("deg", [0.0, 35.0, 90.0, 179.0, -120.0])
def test_a_face_looking_some_way_has_that_heading(deg):
    r = np.radians(deg)
    fwd, left = np.array([np.sin(r), 0, np.cos(r)]), np.array([np.cos(r), 0, -np.sin(r)])
    head = np.array([0.2, 1.6, -0.4])
    ears = np.array([head + 0.075 * left]), np.array([head - 0.075 * left])
    eyes = (np.array([head + 0.08 * fwd + 0.03 * left]),
            np.array([head + 0.08 * fwd - 0.03 * left]))
    nose = head + 0.1 * fwd - [0, 0.02, 0]
    for lefts, rights in (ears, (np.vstack([ears[0], eyes[0]]), np.vstack([ears[1], eyes[1]]))):
        h = face_heading(nose, lefts, rights)
        assert h == pytest.approx(((deg + 180) % 360) - 180, abs=1e-9)
    # ears swapped in the labels: the nose sits behind them, so no heading is guessed
    assert face_heading(nose, ears[1], ears[0]) is None
    assert face_heading(nose, head + 0.02 * left, head - 0.02 * left) is None


def test_the_heading_of_a_turning_walker_from_four_cameras():
    rig = _rig()
    got = face_headings(_detections(rig, _landmarks_3d()), rig, range(F), 0.5)
    assert sorted(got) == list(range(F))
    truth = np.degrees(0.4 * np.arange(F) / 10.0)  # the fixture's face turns 0.4 rad/s
    err = np.abs(np.array([got[f] for f in range(F)]) - truth)
    assert err.mean() < 2.0 and err.max() < 4.0, (err.mean(), err.max())  # 1 px of noise


def test_gaps_are_interpolated_across_the_back_and_long_ones_left_open():
    frames = list(range(0, 40, 2))
    seen = {0: 170.0, 6: -170.0, 38: 10.0}
    out = fill_gaps(frames, seen, max_gap=5)
    assert out[2] == pytest.approx(176.67, abs=0.01) and out[4] == pytest.approx(-176.67,
                                                                                 abs=0.01)
    assert all(f not in out for f in range(8, 38, 2))  # 15 keys apart: the actor turned away
    assert fill_gaps(frames, {4: 3.0}) == {4: 3.0}


def test_a_traced_heading_wins_over_the_detected_one():
    seg = {"front": {"Neck": np.array([[1.0, 2.0], [3.0, 4.0]])}}
    mine = TraceKey(0, seg, heading={"Neck": 10.0})
    detected = TraceKey(0, {"front": {"Chest": np.array([[1.0, 0.0], [3.0, 1.0]])}},
                        confidence={"front": {"Chest": (0.9, 0.9)}},
                        heading={"Neck": 50.0, "Head": 5.0})
    merged, _ = merge_suggestions({0: mine}, {0: detected})
    assert merged[0].heading == {"Neck": 10.0, "Head": 5.0}


def test_the_detect_node_hands_the_face_heading_to_the_neck(detection_cache):
    from pathlib import Path

    from nodegraph import Graph

    template = Path(__file__).resolve().parents[1] / "graphs" / "real_capture.graph.json"
    g = Graph.load(template)
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.evaluate("detect.report")
    assert g.outputs("detect")["report"]["face_heading"]["why_none"] == "off"  # the default
    assert not any(k.heading for k in g.outputs("detect")["trace"].values())
    g.set_param("detect", "face_heading", True)
    g.evaluate("detect.report", "solve.poses")
    rep = g.outputs("detect")["report"]["face_heading"]
    assert rep["link"] == "Neck" and rep["keys"] >= 0.8 * rep["of"]
    trace = g.outputs("detect")["trace"]
    with_heading = [f for f, k in trace.items() if "Neck" in k.heading]
    assert len(with_heading) == rep["keys"]
    # the analytic solve turns the neck to it exactly (the head follows the neck)
    from scipy.spatial.transform import Rotation

    poses = g.outputs("solve")["poses"]
    sk = next(iter(poses.values())).skeleton
    chain = []
    j = sk.index("Neck")
    while j >= 0:
        chain.append(j)
        j = sk.parents[j]
    for f in with_heading[:10]:
        R = Rotation.identity()
        for j in reversed(chain):
            R = R * Rotation.from_quat(poses[f].quats[j])
        z = R.apply([0.0, 0.0, 1.0])
        got = np.degrees(np.arctan2(z[0], z[2]))
        assert abs((got - trace[f].heading["Neck"] + 180) % 360 - 180) < 0.5
