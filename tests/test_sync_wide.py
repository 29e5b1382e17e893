"""Phones started by hand far apart: a view beyond the motion sync's `max_lag` is found by
the calibrated rig's epipolar geometry over every lag the clips allow
(`keypoint_sync.wide_epipolar_offsets`), not left at a wrong peak or at 0. Real detections
of the Pose2Sim demo (the session's detection cache), each view's start cut as a later
start would cut it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from demo_footage import demo_with_a_late_view

from nodegraph import Graph
from nodes.rotoscope.detections import Detections, ViewDetections
from nodes.rotoscope.keypoint_sync import (
    epipolar_offsets,
    keypoint_offsets,
    unsynced_notes,
    wide_epipolar_offsets,
)

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


def _late(v: ViewDetections, frames: int) -> ViewDetections:
    keep = v.frames >= frames  # the clip starts `frames` later: renumbered from 0
    return ViewDetections(v.name, v.source, v.size, v.fps, v.frames[keep] - frames,
                          v.points[keep], v.conf[keep],
                          None if v.swapped is None else v.swapped[keep])


def _sync(dets: Detections, rig, max_lag: int = 15):
    motion, rep = keypoint_offsets(dets, "cam01", max_lag)
    near, _ = epipolar_offsets(dets, rig, motion, "cam01")
    wide, wide_rep = wide_epipolar_offsets(dets, rig, near, "cam01")
    if not wide_rep["moved"]:
        return near, near, rep, wide_rep
    final, _ = epipolar_offsets(dets, rig, wide, "cam01")
    return near, final, rep, wide_rep


def test_the_demo_as_shot_is_not_moved(demo_detections):
    dets, rig = demo_detections
    near, final, _, wide = _sync(dets, rig)
    assert wide["moved"] == {} and final == near
    assert all(lo < -40 and hi > 40 for lo, hi in wide["lags"].values())  # searched wide


@pytest.mark.parametrize("view, late", [("cam02", 30), ("cam03", 30), ("cam04", 20),
                                        ("cam02", 40), ("cam01", 30), ("cam03", 10)])
def test_a_view_started_beyond_the_search_is_found(demo_detections, view, late):
    """Whether the motion finds no peak within ±15 frames (cam02 30 late), or a wrong one
    (cam03 30 late: +4.9 where the truth is -26.7; cam02 40 late: +6.1), or the late view is
    the reference (every other view then 30 frames off): each view ends within a frame of
    where the uncut demo puts it, less the cut. A cut the refinement reaches (10) moves
    nothing far."""
    dets, rig = demo_detections
    _, base, _, _ = _sync(dets, rig)
    cut = Detections({**dets.views, view: _late(dets.views[view], late)})
    near, final, motion, wide = _sync(cut, rig)
    truth = {n: o - (late if n == view else 0) for n, o in base.items()}
    truth = {n: o - truth["cam01"] for n, o in truth.items()}
    for n in truth:
        assert final[n] == pytest.approx(truth[n], abs=1.0), (n, near, final, wide)
    if late > 15:
        assert list(wide["moved"]) == [view]
        assert abs(near[view] - truth[view]) > 6 or view == "cam01"  # wrong without it
    else:
        assert wide["moved"] == {}


def test_a_moved_view_is_said_in_the_report_and_a_poor_fit_warned():
    """A view the motion placed wrong and the wide search moved is a note when its pairs
    then fit as well as the others', a warning naming the search's reach otherwise."""
    motion = {"max_lag": 15, "unsynced": {}, "reference": "cam01"}
    pairs = {"cam01-cam02": 9.0, "cam01-cam03": 10.0, "cam01-cam04": 9.5,
             "cam02-cam03": 8.0, "cam02-cam04": 12.0, "cam03-cam04": 9.8}
    epi = {"pairs": {k: {"lag": 0.0, "epipolar_px": v} for k, v in pairs.items()}}
    wide = {"moved": {"cam03": {"from": 3.72, "to": -27, "epipolar_px_from": 44.74,
                                "epipolar_px_to": 15.17}},
            "lags": {"cam01-cam03": [-54, 24], "cam03-cam04": [-24, 54]}}
    offsets = {"cam01": 0, "cam02": 1, "cam03": -27, "cam04": 0}
    warned, (note,) = unsynced_notes(motion, epi, offsets, 15, 60.0, wide)
    assert warned == []
    assert note == ("keypoint sync: view 'cam03' was placed at offset 4 by its motion, "
                           "where its median epipolar distance to the other views is "
                           "44.74 px; the epipolar search over every lag the clips allow "
                           "placed it at offset -27 (median 8.0–10.0 px against the other views, "
                           "within the 9.0–12.0 px of the views the motion synced)")
    worse = {"pairs": {k: {"lag": 0.0, "epipolar_px": v + (20 if "cam03" in k else 0)}
                       for k, v in pairs.items()}}
    (warning,), noted = unsynced_notes(motion, worse, offsets, 15, 60.0, wide)
    assert noted == []
    assert "its offset -27 is the wide epipolar search's alone" in warning
    assert "reached ±54 frames" in warning and "sync_frames" in warning
    # the reference moved: the others shifted to it, said so
    ref = {"moved": {"cam01": {"from": 0.0, "to": -29, "epipolar_px_from": 39.1,
                               "epipolar_px_to": 10.2}}, "lags": {}}
    _, (note,) = unsynced_notes(motion, epi, {"cam01": 0, "cam02": 30, "cam03": 33,
                                              "cam04": 30}, 15, 60.0, ref)
    assert "placed it -29 frames from there (the reference: the other views' offsets " \
        "shifted to match)" in note


def test_a_phone_started_half_a_second_late_syncs_in_the_template(tmp_path, detection_cache):
    """The shipped real-capture graph (max_lag 15) on the demo with cam02 re-cut to start 30
    frames late: cam02 is placed 30 frames earlier than in the uncut demo, the report says
    how, no warning (before: offset -4, 19-27 px, warned, half its keys dropped)."""
    pytest.importorskip("mediapipe")
    shoot = demo_with_a_late_view(tmp_path / "shoot", "cam02", 30)
    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("detect", "videos", str(shoot / "cam*.mp4"))
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.evaluate("detect.report")
    assert not [w for w in g.warnings("detect") if w.startswith("keypoint sync:")]
    sync = g.outputs("detect")["report"]["sync"]
    # the uncut demo's 1 (test_real_capture), less 30; re-encoded, cam02's detections move
    # its pairs' minima by a frame or two (the demo's pair lags disagree by up to 3.7
    # frames anyway: docs/detection.md)
    assert abs(sync["offsets"]["cam02"] - (1 - 30)) <= 2
    assert list(sync["wide"]["moved"]) == ["cam02"]
    assert any("view 'cam02'" in n and "every lag the clips allow" in n for n in sync["notes"])
    trace = g.outputs("detect")["trace"]
    with_cam02 = [f for f, k in trace.items() if "cam02" in k.segments]
    assert len(with_cam02) >= 0.9 * len([f for f in trace if f < 70])
    assert np.isfinite(sync["offsets_subframe"]["cam02"])
