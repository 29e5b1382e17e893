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
from nodes.rotoscope.calibrate import (
    BoardPlacement,
    BoardSpec,
    board_main,
    detect_board,
    object_points,
    refine_corners,
)
from nodes.rotoscope.video_source import open_source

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


@pytest.mark.parametrize("distortion", ["none", "k1k2"])
def test_sample_calibration_recovers_camera_poses(tmp_path, distortion):
    # "none" fits the sample exactly (rendered without lens distortion); "k1k2" is the default
    # and must find ~zero distortion. Both meet the 1 cm / 0.5 deg with margin.
    g, c = _graph(str(DATA / "calib_front.mp4"), str(DATA / "calib_side.mp4"),
                  distortion=distortion, save=True)
    g.out_dir = tmp_path
    cams = g.evaluate(f"{c}.cameras")
    truth = [Camera.from_dict(d) for d in TRUTH["rig"]["cameras"]]
    for got, want in zip(cams, truth, strict=True):
        assert got.name == want.name
        assert np.linalg.norm(got.center - want.center) < 0.003  # issue: < 1 cm
        ang = (Rotation.from_matrix(got.R) * Rotation.from_matrix(want.R).inv()).magnitude()
        assert np.degrees(ang) < 0.05  # issue: < 0.5 deg
        assert abs(got.K[0, 0] - want.K[0, 0]) / want.K[0, 0] < 0.001
        assert np.all(np.abs(got.dist[:2]) < 0.01)
    rig = g.evaluate(f"{c}.rig")  # the value triangulate takes, and the same rig on disk
    assert rig.method == "calibrated" and [cam.name for cam in rig.cameras] == ["front", "side"]
    saved = json.loads(Path(g.evaluate(f"{c}.files")[0]).read_text())
    assert saved["format"] == "rotograph.rig" and len(saved["cameras"]) == 2
    rep = g.evaluate(f"{c}.report")["cameras"]
    assert all(r["reference_rms_px"] < 0.1 and r["reference_rms_mm"] < 1 for r in rep)


def test_saddle_refinement_beats_detector_corners():
    # Pixel locking of the detector's corners is what kept the camera poses ~1 cm off.
    # On the sample clip's reference frame (the board at its placement, codec and all).
    cam = Camera.from_dict(TRUTH["rig"]["cameras"][0])
    spec, placement = BoardSpec(), BoardPlacement()
    R_wb, origin = placement.board_to_world(spec)
    clip = open_source(str(DATA / "calib_front.mp4"))
    img = clip.frame(TRUTH["calibration"]["clips"]["calib_front.mp4"]["reference_frame"])
    raw, fine = detect_board(img, spec, refine=False), detect_board(img, spec)
    assert np.array_equal(raw.ids, fine.ids) and len(raw.ids) == 24
    true = cam.project(origin + object_points(spec, raw.ids) @ R_wb.T)
    err_raw = np.linalg.norm(raw.corners - true, axis=1)
    err_fine = np.linalg.norm(fine.corners - true, axis=1)
    assert np.sqrt(np.mean(err_fine ** 2)) < 0.5 * np.sqrt(np.mean(err_raw ** 2))
    assert err_fine.max() < 0.1


def test_refinement_leaves_non_corners_alone():
    flat = np.full((40, 40), 128, np.uint8)  # no saddle anywhere: nothing may move
    pts = np.array([[20.0, 20.0], [10.3, 25.7]])
    np.testing.assert_array_equal(refine_corners(flat, pts), pts)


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


def test_any_number_of_cameras_from_a_folder_of_clips(tmp_path):
    # the sample's two clips as two of N cameras named by their file stems
    for name in ("calib_front.mp4", "calib_side.mp4"):
        (tmp_path / name).symlink_to(DATA / name)
    g, c = _graph(None, None, videos=str(tmp_path / "calib_*.mp4"), step=4)
    cams = g.evaluate(f"{c}.cameras")
    assert [cam.name for cam in cams] == ["calib_front", "calib_side"]
    truth = [Camera.from_dict(d) for d in TRUTH["rig"]["cameras"]]
    for got, want in zip(cams, truth, strict=True):
        assert np.linalg.norm(got.center - want.center) < 0.01
    assert g.evaluate(f"{c}.rig").names == ["calib_front", "calib_side"]
