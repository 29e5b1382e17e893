"""Without a rig the keypoint motion sync is the only witness of the views' offsets: a
wrong correlation peak must not pass in silence. Views placed only among themselves (no
chain of pairs to the reference) are unsynced, not put anywhere by least squares; a view
placed through one pair whose other pairs do not correlate there, or by peaks as high as
their next one, is doubtful and warned (with a rig, the epipolar check settles it: a note).
Real detections of the Pose2Sim demo, one view's start cut as a later start would cut it."""

from __future__ import annotations

import numpy as np
import pytest

from nodes.rotoscope.detections import Detections, ViewDetections
from nodes.rotoscope.keypoint_sync import (
    PEAK_APART,
    epipolar_offsets,
    keypoint_offsets,
    second_peak,
    unsynced_notes,
)


def _late(v: ViewDetections, frames: int) -> ViewDetections:
    keep = v.frames >= frames
    return ViewDetections(v.name, v.source, v.size, v.fps, v.frames[keep] - frames,
                          v.points[keep], v.conf[keep])


def _cut(dets: Detections, view: str, late: int) -> Detections:
    return Detections({**dets.views, view: _late(dets.views[view], late)})


def test_the_demo_as_shot_has_no_doubt(demo_detections):
    dets, _ = demo_detections
    for lag in (15, 60):
        off, rep = keypoint_offsets(dets, "cam01", lag)
        assert rep["doubtful"] == {}
        assert list(rep["unsynced"]) == ["cam02"]  # no peak with any view (as before)
        assert "no clear motion-correlation peak" in rep["unsynced"]["cam02"]
        # every pair says its next-best alignment and the margin over it
        for p in rep["pairs"].values():
            assert set(p) >= {"second_lag", "second_peak", "margin"}
        strong = rep["pairs"]["cam01-cam03"]  # None: no other alignment within ±15
        assert (lag == 15 and strong["margin"] is None) or (
            strong["margin"] > 0.5 and abs(strong["second_lag"]) >= PEAK_APART)
        warned, _ = unsynced_notes(rep, None, {n: round(o) for n, o in off.items()}, lag,
                                   60.0)
        assert not [w for w in warned if "doubtful" in w]


def test_views_placed_only_among_themselves_are_unsynced(demo_detections):
    """cam03 started 30 frames late: its one clear peak (with cam01, 0.76) lies at the
    search's edge, and cam02's weak 0.33 peak with cam03 alone placed the pair: least
    squares put them at -4.9 and +4.9 (truth +0.8 and -26.7), and nothing was said."""
    dets, _ = demo_detections
    off, rep = keypoint_offsets(_cut(dets, "cam03", 30), "cam01", 15)
    assert off["cam02"] == pytest.approx(0.0, abs=1e-9)
    assert off["cam03"] == pytest.approx(0.0, abs=1e-9)
    assert set(rep["unsynced"]) == {"cam02", "cam03"}
    assert "placed only against cam03" in rep["unsynced"]["cam02"]
    warned, _ = unsynced_notes(rep, None, {n: round(o) for n, o in off.items()}, 15, 60.0)
    assert {w.split("'")[1] for w in warned} == {"cam02", "cam03"}


@pytest.mark.parametrize("view, late", [("cam03", 10), ("cam04", 10), ("cam04", 25),
                                        ("cam01", 10)])
def test_a_view_placed_through_one_unconfirmed_pair_is_warned(demo_detections, view, late):
    """cam02 correlates with no view at the demo's true offsets (0.1); with another view
    cut, one of its pairs peaks (0.33-0.38) at a wrong lag and placed it 30-40 frames off,
    silently. Its pairs with the other placed views do not bear that out: warned."""
    dets, rig = demo_detections
    cut = _cut(dets, view, late)
    off, rep = keypoint_offsets(cut, "cam01", 60)
    assert list(rep["doubtful"]) == ["cam02"]
    d = rep["doubtful"]["cam02"]
    assert "unconfirmed" in d and len(d["unconfirmed"]["confirmed_by"]) <= 1
    offsets = {n: round(o) for n, o in off.items()}
    warned, _ = unsynced_notes(rep, None, offsets, 60, 60.0)
    said = [w for w in warned if "'cam02'" in w and "doubtful" in w]
    assert len(said) == 1 and "link the calibrated rig" in said[0]
    assert '"cam02": frames' in said[0]
    # with the rig the epipolar check places it: said in the report, not warned
    near, epi = epipolar_offsets(cut, rig, off, "cam01")
    warned, noted = unsynced_notes(rep, epi, {n: round(o) for n, o in near.items()}, 60,
                                   60.0)
    assert not [w for w in warned if "doubtful" in w]
    assert [n for n in noted if "'cam02'" in n and "the epipolar check placed it" in n]


def test_a_periodic_motion_is_ambiguous():
    """A pair whose second peak is as high as its first (a walk a stride apart) places a
    view by a coin toss: `ambiguous`, with both peaks in the warning."""
    rng = np.random.default_rng(3)
    t = np.arange(160)
    lag = np.arange(-40, 41)
    curve = 0.8 * np.cos(2 * np.pi * lag / 30.0) + 0.01 * rng.standard_normal(len(lag))
    s = second_peak(curve, 40)
    assert abs(abs(s["second_lag"]) - 30) <= 1 and s["margin"] < 0.05
    one = 0.8 * np.exp(-0.5 * (lag / 3.0) ** 2)  # one clear peak
    s1 = second_peak(one, 40)
    assert s1["second_peak"] is None or s1["margin"] > 0.7
    assert len(t)  # (the signal's length is the curve's reach)
    from nodes.rotoscope.keypoint_sync import doubt_text

    text = doubt_text("cam02", {"offset": 30.0, "ambiguous": {"cam01-cam02": s}},
                      {"cam01-cam02": {"peak": 0.8, "lag": 0.0}})
    assert "ambiguous" in text and f"at lag {s['second_lag']}" in text


def test_detect_pose_without_a_rig_warns_of_the_doubtful_view(tmp_path, detection_cache):
    """The node as a user runs it: cam03's file re-cut to start 10 frames late, no rig
    linked. Before, cam02 was put 39 frames off with no word."""
    from pathlib import Path

    from demo_footage import demo_with_a_late_view

    from nodegraph.document import graph_from_document

    pytest.importorskip("mediapipe")
    root = Path(__file__).resolve().parents[1]
    shoot = demo_with_a_late_view(tmp_path / "shoot", "cam03", 10)
    g = graph_from_document({"format": "rotograph.graph", "version": 1, "links": [],
                             "nodes": {"d": {"type": "rotoscope.detect_pose", "params": {
                                 "videos": str(shoot / "cam*.mp4"), "frames": "all",
                                 "max_lag": 60, "cache_dir": str(detection_cache)}}}}, root)
    g.evaluate("d.report")
    motion = g.outputs("d")["report"]["sync"]["motion"]
    said = [w for w in g.warnings("d") if "doubtful" in w]
    assert list(motion["doubtful"]) == ["cam02"] and len(said) == 1
    assert "view 'cam02'" in said[0] and "link the calibrated rig" in said[0]
