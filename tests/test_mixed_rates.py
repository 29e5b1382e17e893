"""Views filmed at different frame rates are paired by time (view_clock), not by frame
number: a 30 fps phone beside 60 fps ones. Real footage: the Pose2Sim demo with one view
re-encoded at 30 fps by ffmpeg's fps filter, as a user converts a clip."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nodegraph.document import graph_from_document
from nodes.rotoscope.view_clock import ViewClock, view_clock

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


def test_the_clock_is_the_reference_rate_and_maps_by_nearest_instant():
    c = view_clock({"cam01": 60.0, "cam02": 30.0, "cam03": 120.0, "cam04": 59.94}, "cam01")
    assert c.fps == 60.0 and set(c.scale) == {"cam02", "cam03"}  # 59.94 is the same clock
    assert c.source("cam02", np.arange(6)).tolist() == [0, 1, 1, 2, 2, 3]
    assert c.source("cam03", np.arange(4)).tolist() == [0, 2, 4, 6]
    assert c.source("cam01", np.arange(3)).tolist() == [0, 1, 2]
    # 50 frames at 30 fps last 99 clock frames (the 100th is nearer a 51st frame)
    assert c.length("cam02", 50) == 99 and c.length("cam01", 50) == 50
    assert c.length("cam03", 200) == 100
    assert c.to_clock("cam02", 3) == 6 and c.to_own("cam02", 6) == 3
    # the reference at 30: 60 fps views give every other frame
    c30 = view_clock({"cam01": 60.0, "cam02": 30.0}, "cam02")
    assert c30.fps == 30.0 and c30.source("cam01", np.arange(3)).tolist() == [0, 2, 4]
    # a rate that is only a guess (pictures) is not in the rates: such views keep theirs
    assert view_clock({}, "cam01") == ViewClock(0.0)


def _detect(folder: Path, cache: Path, rig: bool, sync: str = "keypoints",
            offsets: dict | None = None):
    nodes = {"d": {"type": "rotoscope.detect_pose", "params": {
        "videos": str(folder / "cam*.mp4"), "frames": "all", "sync": sync, "max_lag": 15,
        "offsets": offsets or {}, "cache_dir": str(cache)}}}
    links = []
    if rig:
        nodes["cameras"] = {"type": "rotoscope.camera_rig", "params": {
            "method": "calibrated", "file": str(DEMO / "Calib.qca.txt"), "up": "auto",
            "image_fit": "origin"}}
        links = [["cameras.rig", "d.rig"]]
    g = graph_from_document({"format": "rotograph.graph", "version": 1, "links": links,
                             "nodes": nodes}, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    g.evaluate("d.report")
    return g


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """The demo's folder with cam04 re-encoded at 30 fps (50 frames)."""
    if shutil.which("ffmpeg") is None:
        pytest.skip("needs ffmpeg")
    folder = tmp_path_factory.mktemp("mixed")
    for src in DEMO.glob("cam0[123].mp4"):
        (folder / src.name).symlink_to(src)
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-i", str(DEMO / "cam04.mp4"),
                    "-vf", "fps=30", "-c:v", "libx264", "-pix_fmt", "yuv420p",
                    str(folder / "cam04.mp4")], check=True)
    return folder


def test_a_30_fps_view_beside_60_fps_views_is_synced_as_at_60(mixed, detection_cache):
    pytest.importorskip("mediapipe")
    g = _detect(mixed, detection_cache, rig=True)
    rep = g.outputs("d")["report"]
    assert rep["fps"] == {"cam01": 60.0, "cam02": 60.0, "cam03": 60.0, "cam04": 30.0}
    assert rep["clock"]["resampled"] == {"cam04": {"fps": 30.0,
                                                  "frames_per_clock_frame": 0.5}}
    # cam04's 50 frames each detected once (the clock repeats them, the cache does not)
    assert rep["detected_now"]["cam04"] + rep["from_cache"]["cam04"] == 50
    warned = [w for w in g.warnings("d") if "frame rates" in w]
    assert len(warned) == 1 and "paired by time" in warned[0]
    # the demo at 60 fps throughout puts the views at cam02 +1, cam03 +3, cam04 0 (the
    # same node, tests/test_real_capture): by time, the 30 fps cam04 lands there too
    assert rep["sync"]["offsets"] == {"cam01": 0, "cam02": 1, "cam03": 3, "cam04": 0}
    # and its pairs agree with the epipolar geometry as well as at 60 (demo: 9.5, 6.2 and
    # 15.2 px with cam01, cam02, cam03)
    pairs = rep["sync"]["epipolar"]["pairs"]
    for other, at_60 in (("cam01", 9.53), ("cam02", 6.2), ("cam03", 15.15)):
        assert pairs[f"{other}-cam04"]["epipolar_px"] < 1.1 * at_60
    # on the clock, cam04's frame k (k/30 s) is clock frames 2k-1 and 2k (a half up)
    dets = g.outputs("d")["detections"].views["cam04"]
    assert dets.fps == 60.0 and dets.frames.tolist() == list(range(99))
    assert np.array_equal(dets.points[1], dets.points[2], equal_nan=True)
    assert not np.array_equal(dets.points[2], dets.points[3], equal_nan=True)


def test_the_view_alone_keeps_its_own_frames_and_the_sync_output_its_own_offsets(
        mixed, detection_cache, tmp_path):
    pytest.importorskip("mediapipe")
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "cam04.mp4").symlink_to(mixed / "cam04.mp4")
    mine = _detect(alone, detection_cache, rig=False, sync="none")
    v = mine.outputs("d")["detections"].views["cam04"]
    assert v.fps == 30.0 and v.frames.tolist() == list(range(50))
    assert not [w for w in mine.warnings("d") if "frame rates" in w]
    # beside the others: clock frames 2k are those same detections
    g = _detect(mixed, detection_cache, rig=False, sync="manual",
                offsets={"cam04": 2, "cam02": 1})  # typed in each view's own frames
    rep = g.outputs("d")["report"]
    assert rep["sync"]["offsets"] == {"cam01": 0, "cam02": 1, "cam03": 0, "cam04": 4}
    assert g.outputs("d")["sync"].offsets == {"cam01": 0, "cam02": 1, "cam03": 0,
                                               "cam04": 2}
    clocked = g.outputs("d")["detections"].views["cam04"]
    assert np.array_equal(clocked.points[0::2], v.points[:len(clocked.points[0::2])],
                          equal_nan=True)
