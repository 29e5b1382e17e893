"""Node `rotoscope.chessboard_calibrate`: a plain chessboard's photos or clips -> each
camera's intrinsics, and with extrinsics given, a calibrated rig (maths in chessboard.py)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param, file_identity
from nodes.anim.rig import CameraRig, rig_to_dict

from .chessboard import (
    Chessboard,
    ChessboardError,
    calibrate_intrinsics,
    camera_sources,
    extrinsic_pose,
    read_views,
)
from .rig_import import Z_UP_TO_Y_UP


def _extrinsics(params: dict) -> dict[str, Any]:
    raw = params["extrinsics"]
    if raw in (None, "", {}):
        return {}
    try:
        data = json.loads(raw) if isinstance(raw, str) else raw
    except json.JSONDecodeError as exc:
        raise NodeError(f"extrinsics: not JSON ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise NodeError("extrinsics: expected {camera: {pixels, points} or {board_image, "
                        "origin, x_axis, y_axis}}")
    return data


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    if not params["photos"]:
        raise NodeError("give `photos`: a folder with one subfolder (or clip) of chessboard "
                        "pictures per camera")
    board = Chessboard(int(params["cols"]), int(params["rows"]), float(params["square"]))
    ref = inputs.get("reference")
    to_world = Z_UP_TO_Y_UP if params["points_up"] == "z" else np.eye(3)
    extr = _extrinsics(params)
    try:
        sources = camera_sources(ctx.resolve(params["photos"]), params["camera_pattern"])
    except (ChessboardError, OSError) as exc:
        raise NodeError(str(exc)) from None
    unknown = sorted(set(extr) - set(sources))
    if unknown:
        raise NodeError(f"extrinsics name cameras with no photos: {unknown} "
                        f"(cameras: {sorted(sources)})")
    cams, reports = [], []
    for i, (name, src) in enumerate(sources.items()):
        def progress(k: int, n: int, what: str, i: int = i, name: str = name) -> None:
            ctx.report(i * 1000 + k * 1000 // max(n, 1), 1000 * len(sources),
                       f"{name}: {what}")

        try:
            views = read_views(src, board, int(params["step"]), progress)
            intr = calibrate_intrinsics(name, views, board, params["distortion"],
                                        bool(params["fix_principal_point"]))
        except ChessboardError as exc:
            raise NodeError(str(exc)) from None
        ref_cam = _ref_camera(ref, name)
        rep = intr.report(ref_cam)
        for source, why in intr.rejected.items():
            ctx.warn(f"{name}: {source} not used: {why}")
        if name in extr:
            try:
                pose = extrinsic_pose(intr, extr[name], board, to_world, ctx.base_dir)
            except (ChessboardError, ValueError, TypeError) as exc:
                raise NodeError(str(exc)) from None
            cams.append(pose.camera)
            rep["pose"] = {"rms_px": pose.rms_px, "points": pose.points,
                           "center": pose.camera.center.tolist()}
            if ref_cam is not None:
                rep["pose"]["center_diff_mm"] = float(
                    1000 * np.linalg.norm(pose.camera.center - ref_cam.center))
        reports.append(rep)
    rig = CameraRig("calibrated", tuple(cams)) if len(cams) >= 2 else None
    if extr and rig is None:
        ctx.warn("fewer than two cameras posed: no rig for triangulation")
    files: list[str] = []
    if rig is not None and params["save"]:
        with ctx.outputs() as written:
            written.put(written.path(f"{ctx.node_id}.rig.json", ".json"),
                        json.dumps(rig_to_dict(rig), indent=1) + "\n")
        files = written.files
    return {"rig": rig, "report": {"cameras": reports, "board": board.__dict__},
            "files": files}


def _ref_camera(ref: Any, name: str) -> Any:
    if ref is None:
        return None
    try:
        return ref.camera(name)
    except KeyError:
        return None


def _tree_identity(folder: str) -> Any:
    """Changes when any photo or clip under the folder does (names, sizes, times)."""
    p = Path(folder) if folder else None
    if p is None or not p.is_dir():
        return file_identity(folder)
    return tuple((str(f.relative_to(p)), f.stat().st_size, f.stat().st_mtime_ns)
                 for f in sorted(p.rglob("*")) if f.is_file())


_D = Chessboard()
CHESSBOARD_CALIBRATE = NodeType(
    name="rotoscope.chessboard_calibrate", category="rotoscope",
    doc="Intrinsics of each camera from photos or clips of a plain chessboard "
        "(findChessboardCornersSB); with extrinsics (clicked scene points of known "
        "world coordinates, or a board at a known place) a calibrated rig. Reports "
        "focal length, principal point, distortion and reprojection error, against a "
        "reference rig when linked.",
    inputs=(Input("reference", "camera_rig", optional=True,
                  doc="a calibration to compare with (e.g. an imported Qualisys rig)"),),
    outputs=(Output("rig", "camera_rig", doc="the posed cameras (>= 2 with extrinsics)"),
             Output("report", "report", doc="per camera: K, distortion, RMS px, rejected "
                                            "photos and why, the reference's figures"),
             Output("files", "files")),
    params=(
        Param("photos", "path", "", widget="file",
              doc="folder: one subfolder of photos (or one clip) per camera"),
        Param("camera_pattern", "str", r"(cam\d+)",
              doc="regex whose first group names the camera in a subfolder/clip name "
                  "(no match: the name itself)"),
        Param("cols", "int", _D.cols, min=2, max=50, doc="inner corners along a row"),
        Param("rows", "int", _D.rows, min=2, max=50, doc="inner corners down a column"),
        Param("square", "float", _D.square, min=0.001, max=2.0, doc="square side, m"),
        Param("step", "int", 10, min=1, max=10000, doc="clips: every n-th frame"),
        Param("distortion", "choice", "k1k2", choices=("none", "k1k2", "full")),
        Param("fix_principal_point", "bool", False,
              doc="keep the principal point at the image centre (very few views)"),
        Param("extrinsics", "json", {}, widget="multiline",
              doc="{camera: {pixels: [[u, v]...], points: [[x, y, z]...]}} clicked scene "
                  "points, or {camera: {board_image, origin, x_axis, y_axis}}"),
        Param("points_up", "choice", "z", choices=("z", "y"),
              doc="the extrinsics' world up axis (Pose2Sim's object_coords_3d: z); z is "
                  "turned to rotograph's +Y by (x, y, z) -> (x, z, -y)"),
        Param("save", "bool", True, doc="write <node>.rig.json to the output folder"),
    ),
    compute=_compute, writes_files=lambda p: p["save"],
    fingerprint=lambda params: _tree_identity(params["photos"]),
)

NODE_TYPES = [CHESSBOARD_CALIBRATE]
