"""Plain chessboard calibration on the Pose2Sim demo's real photos, checked against the
Qualisys calibration; order checks, outlier photos, extrinsics from points and a board."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import nodes
from nodegraph import EvaluationError, Graph, Registry
from nodes.anim.camera import Camera, look_at
from nodes.rotoscope.chessboard import (
    BoardView,
    Chessboard,
    ChessboardError,
    board_world_points,
    calibrate_intrinsics,
    canonical_order,
    extrinsic_pose,
    find_chessboard,
    order_problem,
    pose_from_points,
)
from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP, read_rig

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT.parent / "shared" / "data" / "real" / "pose2sim_single"
PHOTOS = DEMO / "calibration" / "intrinsics"
QCA = ROOT / "graphs" / "data" / "real" / "Calib.qca.txt"
# Config.toml's object_coords_3d (Z-up, metres): the scene points Pose2Sim has clicked
SCENE = np.array([[-2.0, 0.3, 0.0], [-2.0, 0.0, 0.0], [-2.0, 0.0, 0.05], [-2.0, -0.3, 0.0],
                  [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, -0.3, 0.0]])
needs_photos = pytest.mark.skipif(not PHOTOS.is_dir(), reason="../shared demo photos absent")


def _clicks(cam: Camera, noise_px: float, seed: int) -> np.ndarray:
    """Where a careful user clicks the scene points: their image through the Qualisys
    camera (lens included) plus click noise. (The demo ships no clicks of its own.)"""
    px = cam.project(SCENE @ Z_UP_TO_Y_UP.T)
    return px + np.random.default_rng(seed).normal(0, noise_px, px.shape)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> dict:
    """The node run once over all four cameras' photos, posed by clicked scene points."""
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    g.out_dir = tmp_path_factory.mktemp("out")
    ref = read_rig(QCA)
    extr = {c.name: {"pixels": _clicks(c, 0.5, i).tolist(), "points": SCENE.tolist()}
            for i, c in enumerate(ref.cameras)}
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated", "file": str(QCA)})
    cb = g.add_node("rotoscope.chessboard_calibrate", params={
        "photos": str(PHOTOS), "extrinsics": extr})
    g.connect(f"{r}.rig", f"{cb}.reference")
    g.evaluate()
    return {"report": g.value(f"{cb}.report"), "rig": g.value(f"{cb}.rig"), "ref": ref,
            "files": g.value(f"{cb}.files")}


@needs_photos
def test_chessboard_focal_length_within_2pct_of_qualisys_on_every_camera(calibrated) -> None:
    cams = {c["camera"]: c for c in calibrated["report"]["cameras"]}
    assert sorted(cams) == ["cam01", "cam02", "cam03", "cam04"]
    for name, c in cams.items():
        ref = calibrated["ref"].camera(name)
        assert abs(c["fx"] / ref.K[0, 0] - 1) < 0.02, name
        assert abs(c["reference"]["focal_diff_pct"]) < 2.0
        assert c["views_used"] >= 5 and c["rms_px"] < 0.5, name
        # the same photos through Qualisys' intrinsics: explained, but worse than the fit
        assert c["rms_px"] < c["reference"]["rms_px"] < 1.0, name
        assert 0 < c["std"]["fx"] < 5 and 0 < c["std"]["cx"] < 5, name
        # the lens: k1 near Qualisys' undivided value, nowhere near the TOML's /64 one
        assert abs(c["dist"][0] - ref.dist[0]) < 0.01 and c["dist"][0] < -0.03, name
        for source, why in c["rejected"].items():
            assert why, source
    # every board came numbered from its white corner, as OpenCV numbers it
    assert all(c["renumbered"] == [] for c in cams.values())
    # the two photos whose board is cut off / edge-on are found unusable and said so
    assert "cam04_04_int.jpg" in cams["cam04"]["rejected"]
    assert "cam02_06_int.jpg" in cams["cam02"]["rejected"]


@needs_photos
def test_clicked_scene_points_pose_the_cameras(calibrated) -> None:
    rig, ref = calibrated["rig"], calibrated["ref"]
    assert rig is not None and rig.names == ref.names
    saved = read_rig(calibrated["files"][0])  # the rig file written beside the run
    assert saved.names == rig.names and np.allclose(saved.camera("cam02").K,
                                                    rig.camera("cam02").K)
    for c in calibrated["report"]["cameras"]:
        assert c["pose"]["rms_px"] < 3.0
        # chessboard intrinsics (focal 0.1-0.6 % and principal point 30-50 px off the
        # Qualisys ones) and 0.5 px clicks: the centres land within 5 cm of Qualisys' (10-23 mm)
        assert c["pose"]["center_diff_mm"] < 50, c["camera"]


@needs_photos
def test_wrong_corner_orders_are_detected_and_rejected() -> None:
    board = Chessboard()
    img = cv2.imread(str(PHOTOS / "int_cam04_img" / "cam04_01_int.jpg"), cv2.IMREAD_GRAYSCALE)
    corners = find_chessboard(img, board)
    assert corners is not None and order_problem(corners, board) == ""
    grid = corners.reshape(board.rows, board.cols, 2)
    scrambled = grid[[0, 1, 3, 2, 4, 5, 6]].reshape(-1, 2)  # two rows swapped
    mirrored = grid[:, ::-1].reshape(-1, 2)  # each row read right to left
    assert "out of order" in order_problem(scrambled, board)
    # numbered from the black corner (the other end): turned round to the board's own
    back = canonical_order(img, corners[::-1].copy(), board)
    assert np.array_equal(back, corners) and canonical_order(img, corners, board) is corners
    assert "mirrored" in order_problem(mirrored, board)
    assert "corners" in order_problem(corners[:-1], board)


def _synthetic_views(board: Chessboard, cam: Camera, n: int, seed: int) -> list[BoardView]:
    """The board held at n poses in front of `cam`, its corners projected (lens included)."""
    rng = np.random.default_rng(seed)
    views = []
    for k in range(n):
        from scipy.spatial.transform import Rotation

        R = Rotation.from_rotvec(rng.uniform(-0.5, 0.5, 3)).as_matrix()
        t = np.array([rng.uniform(-0.2, 0.05), rng.uniform(-0.3, 0.1), rng.uniform(1.3, 2.2)])
        X = board.object_points() @ R.T + t  # camera frame
        posed = Camera(cam.name, cam.K, np.eye(3), np.zeros(3), cam.size, cam.dist)
        px = posed.project(X) + rng.normal(0, 0.1, (len(X), 2))
        views.append(BoardView(f"view{k}", px, cam.size))
    return views


def test_an_outlier_photo_is_dropped_and_said() -> None:
    board = Chessboard()
    truth = read_rig(QCA).camera("cam02")
    views = _synthetic_views(board, truth, 7, 1)
    bad = views[3].corners + np.random.default_rng(2).normal(0, 4.0, views[3].corners.shape)
    views[3] = BoardView("view3", bad, truth.size)
    views.append(BoardView("blurred.jpg", None, truth.size, "board not found"))
    intr = calibrate_intrinsics("cam02", views, board)
    assert "view3" in intr.rejected and "reprojection" in intr.rejected["view3"]
    assert intr.rejected["blurred.jpg"] == "board not found"
    assert abs(intr.K[0, 0] / truth.K[0, 0] - 1) < 0.01 and intr.rms_px < 0.3
    with pytest.raises(ChessboardError, match="usable chessboard views"):
        calibrate_intrinsics("cam02", views[:2], board)


def test_pose_from_points_is_exact_on_exact_clicks() -> None:
    truth = read_rig(QCA).camera("cam03")
    intr = calibrate_intrinsics("cam03", _synthetic_views(Chessboard(), truth, 6, 3),
                                Chessboard())
    exact = type(intr)(intr.name, truth.K, truth.dist, truth.size, 0.0, {})
    pose = pose_from_points(exact, _clicks(truth, 0.0, 0), SCENE @ Z_UP_TO_Y_UP.T)
    assert pose.rms_px < 1e-6 and np.linalg.norm(pose.camera.center - truth.center) < 1e-6
    with pytest.raises(ChessboardError, match=">= 4"):
        pose_from_points(exact, _clicks(truth, 0.0, 0)[:3], SCENE[:3])


def test_board_at_a_known_place_poses_the_camera(tmp_path) -> None:
    board = Chessboard(4, 7, 0.06)
    cam0 = look_at("cam", np.array([0.4, 1.5, 2.0]), np.array([0.0, 1.0, 0.0]),
                   np.array([[1400.0, 0, 540], [0, 1400, 960], [0, 0, 1]]), (1088, 1920))
    cam = Camera("cam", cam0.K, cam0.R, cam0.t, cam0.size, np.array([-0.04, 0.1, 0, 0, 0]))
    # the board standing upright: first corner (beside the white corner square) at
    # (-0.09, 1.18, 0), rows along +X, columns down (-Y); its squares drawn through the camera
    origin, xa, ya = np.array([-0.09, 1.18, 0.0]), [1.0, 0, 0], [0, -1.0, 0]
    img = np.full((1920, 1088), 255, np.uint8)
    s = board.square
    for r in range(-1, board.rows):
        for c in range(-1, board.cols):
            if (r + c) % 2 == 1:  # the corner square at the origin white
                quad = np.array([[c, r], [c + 1, r], [c + 1, r + 1], [c, r + 1]], float) * s
                world = origin + quad[:, :1] * xa + quad[:, 1:] * ya
                cv2.fillConvexPoly(img, np.round(cam.project(world) * 16).astype(np.int32),
                                   0, lineType=cv2.LINE_AA, shift=4)
    cv2.imwrite(str(tmp_path / "board.png"), img)
    truth = board_world_points(board, origin, xa, ya)
    corners = find_chessboard(img, board)
    assert corners is not None
    # the detector may number the board from either end: the check is on the pose
    intr = type(calibrate_intrinsics("cam", _synthetic_views(board, cam, 6, 4), board))(
        "cam", cam.K, cam.dist, cam.size, 0.0, {})
    pose = extrinsic_pose(intr, {"board_image": "board.png", "origin": origin.tolist(),
                                 "x_axis": xa, "y_axis": ya}, board, np.eye(3), tmp_path)
    if np.linalg.norm(pose.camera.project(truth) - cam.project(truth), axis=1).max() > 2:
        pytest.fail("the board numbered from the other end gives a pose turned 180 degrees")
    # a 18 x 36 cm board 2.3 m away, corners found to ~0.2 px: the centre to ~1 cm
    assert pose.rms_px < 0.5 and np.linalg.norm(pose.camera.center - cam.center) < 0.02


def test_node_errors_name_the_problem(tmp_path) -> None:
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    g.add_node("rotoscope.chessboard_calibrate", params={"photos": str(tmp_path)})
    with pytest.raises(EvaluationError, match="no photo folders or clips"):
        g.evaluate()
