"""Calibration of the sample board clips recovers the known rig; a board-less clip is refused."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodegraph import Graph
from nodes.anim.camera import Camera
from nodes.rotoscope.calibrate import board_main

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TRUTH = json.loads((DATA / "sample_truth.json").read_text())


def _graph(front: str, side: str | None = None, **params):
    g = Graph()
    c = g.add_node("rotoscope.calibrate", params={"save": False, **params})
    for view, f in (("front", front), ("side", side)):
        if f:
            n = g.add_node("rotoscope.video_source", params={"file": f})
            g.connect(f"{n}.video", f"{c}.{view}")
    return g, c


def test_sample_calibration_recovers_camera_poses(tmp_path):
    # The sample is rendered without lens distortion, so the distortion-free model fits it.
    g, c = _graph(str(DATA / "calib_front.mp4"), str(DATA / "calib_side.mp4"),
                  distortion="none", save=True)
    g.out_dir = tmp_path
    cams = g.evaluate(f"{c}.cameras")
    truth = [Camera.from_dict(d) for d in TRUTH["rig"]["cameras"]]
    for got, want in zip(cams, truth, strict=True):
        assert got.name == want.name
        assert np.linalg.norm(got.center - want.center) < 0.01
        ang = (Rotation.from_matrix(got.R) * Rotation.from_matrix(want.R).inv()).magnitude()
        assert np.degrees(ang) < 0.5
        assert abs(got.K[0, 0] - want.K[0, 0]) / want.K[0, 0] < 0.01
    rig = g.evaluate(f"{c}.rig")  # the value triangulate takes, and the same rig on disk
    assert rig.method == "calibrated" and [cam.name for cam in rig.cameras] == ["front", "side"]
    saved = json.loads(Path(g.evaluate(f"{c}.files")[0]).read_text())
    assert saved["format"] == "rotograph.rig" and len(saved["cameras"]) == 2
    rep = g.evaluate(f"{c}.report")["cameras"]
    assert all(r["reference_rms_px"] < 0.5 and r["reference_rms_mm"] < 3 for r in rep)


def test_board_less_clip_is_refused_clearly():
    g, c = _graph(str(DATA / "walk_front.mp4"), step=10)
    with pytest.raises(Exception, match=r"camera 'front': need at least 4 frames .*frame 0: 0 "
                                        r"corners"):
        g.evaluate(f"{c}.rig")


def test_board_command_writes_png(tmp_path):
    out = tmp_path / "board.png"
    assert board_main(["--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert board_main(["--out", str(out), "--marker", "0.5"]) == 2


def test_board_command_via_module_entry(tmp_path):
    # The lead wires `rotograph board` to board_main; the function must work standalone too.
    code = ("import sys; from nodes.rotoscope.calibrate import board_main; "
            f"sys.exit(board_main(['--out', {str(tmp_path / 'b.png')!r}]))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
