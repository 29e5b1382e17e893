"""Camera calibration from ChArUco board footage (OpenCV contrib `cv2.aruco`).

Each camera's intrinsics come from every frame that shows enough of the board; its pose
comes from one reference frame where the board stands at a known place in the world
(`BoardPlacement`): that fixes the ground plane and the origin. Output is the camera rig
`{"format": "rotograph.rig", "version": 1, "cameras": [Camera.to_dict(), ...]}`.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim.camera import Camera

RIG_FORMAT, RIG_VERSION = "rotograph.rig", 1
MIN_CORNERS = 6  # fewer ChArUco corners than this cannot pin a pose reliably


class CalibrationError(ValueError):
    """Too little board seen, or a solve that cannot be trusted; the message says where."""


# OpenCV's predefined marker dictionaries: a board names one of these, never any other
# attribute of cv2.aruco (a graph file is data; its text is not looked up as code).
DICTIONARIES: tuple[str, ...] = tuple(
    [f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)]
    + ["DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9",
       "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11", "DICT_ARUCO_MIP_36h12"])


@dataclass(frozen=True)
class BoardSpec:
    squares_x: int = 7
    squares_y: int = 5
    square: float = 0.16  # metres
    marker: float = 0.12  # metres
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise CalibrationError(f"marker dictionary {self.dictionary!r:.60} is not one of "
                                   f"OpenCV's: {', '.join(DICTIONARIES)}")

    @property
    def width(self) -> float:
        return self.squares_x * self.square

    @property
    def height(self) -> float:
        return self.squares_y * self.square

    def board(self) -> Any:
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square,
                                      self.marker, d)

    def image(self, px_per_square: int = 200, margin_squares: float = 0.5) -> np.ndarray:
        """Greyscale uint8 board picture; the squares start at pixel `margin` exactly."""
        m = int(round(px_per_square * margin_squares))
        size = (self.squares_x * px_per_square + 2 * m, self.squares_y * px_per_square + 2 * m)
        return self.board().generateImage(size, marginSize=m, borderBits=1)

    def to_dict(self) -> dict:
        return {"squares_x": self.squares_x, "squares_y": self.squares_y, "square": self.square,
                "marker": self.marker, "dictionary": self.dictionary}


@dataclass(frozen=True)
class BoardPlacement:
    """Where the board is in the world at the reference frame.

    "upright": standing, its squares' bottom edge `lift` metres above the floor, centred on
    the vertical through the origin, face turned toward the orbit angle `facing_deg`
    (0 = toward the front camera on +Z, 90 = toward the side camera on -X).
    "floor": lying face up, centred on the origin, columns along +X, rows along +Z."""

    kind: str = "upright"
    facing_deg: float = 45.0
    lift: float = 0.3

    def board_to_world(self, spec: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
        """(R_wb (3, 3), origin (3,)): X_world = origin + R_wb @ X_board."""
        if self.kind == "floor":
            x, y, z = np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0])
            R = np.stack([x, y, z], axis=1)
            return R, np.array([-spec.width / 2, 0.0, -spec.height / 2])
        if self.kind != "upright":
            raise CalibrationError(f"unknown board placement {self.kind!r} (upright or floor)")
        a = math.radians(self.facing_deg)
        facing = np.array([-math.sin(a), 0.0, math.cos(a)])  # toward the viewers
        y = np.array([0.0, -1.0, 0.0])  # board rows run down
        z = -facing  # OpenCV board z points into the board
        x = np.cross(y, z)
        R = np.stack([x, y, z], axis=1)
        origin = np.array([0.0, self.lift + spec.height, 0.0]) - x * spec.width / 2
        return R, origin

    def corners_world(self, spec: BoardSpec, margin: float = 0.0) -> np.ndarray:
        """(4, 3) world corners of the board (grown by `margin` metres): TL, TR, BR, BL."""
        R, o = self.board_to_world(spec)
        w, h = spec.width + margin, spec.height + margin
        pts = np.array([[-margin, -margin, 0], [w, -margin, 0], [w, h, 0], [-margin, h, 0]])
        return o + pts @ R.T


@dataclass(frozen=True)
class Detection:
    frame: int
    corners: np.ndarray  # (N, 2) pixels
    ids: np.ndarray  # (N,) ChArUco corner ids
    markers: int  # ArUco markers found


SADDLE_SIGMA_PX, SADDLE_HALF_PX = 1.2, 3  # blur and half window of the corner refinement
MIN_SADDLE = 1e-3  # -det of the quadric (grey^2/px^4) below which a patch is no corner


def _saddle_design(half: int) -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
    x, y = xs.ravel(), ys.ravel()
    A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=1)
    w = np.exp(-(x * x + y * y) / (2 * (half / 1.5) ** 2))  # trust the centre most
    return A * w[:, None], w


def refine_corners(grey: np.ndarray, corners: np.ndarray, sigma: float = SADDLE_SIGMA_PX,
                   half: int = SADDLE_HALF_PX, iterations: int = 3) -> np.ndarray:
    """Chessboard corners to the saddle point of a quadric fitted to the blurred image.

    Written by hand: cv2.cornerSubPix is biased toward pixel centres on sharp, aliased
    corners ("pixel locking", ~0.1 px on the sample board, which at 4 m tilts the camera
    pose by ~0.1 deg); the saddle point of a smoothed patch is the usual remedy (as in
    libcbdetect / ROCHADE) and measured ~3x closer to truth here. A corner whose fit is not
    a saddle, or that would move more than a pixel, keeps its detected position."""
    import cv2

    g = cv2.GaussianBlur(np.asarray(grey, np.float32), (0, 0), sigma)
    A, w = _saddle_design(half)
    pinv = np.linalg.pinv(A)
    h, wd = g.shape
    out = np.array(corners, np.float64).reshape(-1, 2)
    for n, start in enumerate(out.copy()):
        q = start
        for _ in range(iterations):
            cx, cy = np.round(q).astype(int)
            if not (half <= cx < wd - half and half <= cy < h - half):
                break
            a, b, c, d, e, _ = pinv @ (g[cy - half:cy + half + 1, cx - half:cx + half + 1]
                                       .ravel() * w)
            det = 4 * a * c - b * b
            if det > -MIN_SADDLE:  # not a saddle (flat or a blob): leave the corner alone
                break
            off = np.array([b * e - 2 * c * d, b * d - 2 * a * e]) / det
            q = np.array([cx, cy], np.float64) + off
        if np.linalg.norm(q - start) <= 1.0:
            out[n] = q
    return out


def detect_board(image: np.ndarray, spec: BoardSpec, frame: int = 0, detector: Any = None,
                 refine: bool = True) -> Detection:
    """ChArUco corners in one image (an empty Detection when there are none).

    `refine`: move each corner to its saddle point (`refine_corners`)."""
    import cv2

    det = detector or cv2.aruco.CharucoDetector(spec.board())
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    corners, ids, marker_corners, _ = det.detectBoard(grey)
    n_markers = 0 if marker_corners is None else len(marker_corners)
    if corners is None or ids is None or len(ids) == 0:
        return Detection(frame, np.zeros((0, 2)), np.zeros(0, np.int32), n_markers)
    pts = corners.reshape(-1, 2).astype(np.float64)
    if refine:
        pts = refine_corners(grey, pts)
    return Detection(frame, pts, ids.reshape(-1).astype(np.int32), n_markers)


@dataclass(frozen=True)
class CameraCalibration:
    camera: Camera
    rms_px: float  # intrinsic calibration RMS reprojection error over all views
    reference_rms_px: float  # reprojection error of the reference frame's pose
    reference_rms_mm: float  # the same on the board, in millimetres
    frames_used: list[int]
    reference_frame: int
    corners_reference: int

    def report(self) -> dict:
        return {"camera": self.camera.name, "rms_px": self.rms_px,
                "reference_rms_px": self.reference_rms_px,
                "reference_rms_mm": self.reference_rms_mm, "frames_used": self.frames_used,
                "reference_frame": self.reference_frame,
                "corners_reference": self.corners_reference,
                "fov_deg": self.camera.fov_deg, "center": self.camera.center.tolist()}


DISTORTION_FLAGS = {"none": "none", "k1k2": "k1k2", "full": "full"}


def calibration_flags(distortion: str, fix_principal_point: bool) -> int:
    """cv2.calibrateCamera flags for a distortion model, starting from a given K guess."""
    import cv2

    base = cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_USE_INTRINSIC_GUESS
    if fix_principal_point:  # few views: keep the principal point at the image centre
        base |= cv2.CALIB_FIX_PRINCIPAL_POINT
    if distortion == "none":
        return base | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 \
            | cv2.CALIB_FIX_K3
    if distortion == "k1k2":
        return base | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    if distortion == "full":
        return base
    raise CalibrationError(f"distortion model must be none, k1k2 or full, got {distortion!r}")


def object_points(spec: BoardSpec, ids: np.ndarray) -> np.ndarray:
    return np.asarray(spec.board().getChessboardCorners(), np.float64)[ids]


def _too_few(name: str, dets: list[Detection], needed: str) -> CalibrationError:
    seen = ", ".join(f"frame {d.frame}: {len(d.ids)} corners/{d.markers} markers"
                     for d in dets[:12]) or "no frames"
    more = f" (+{len(dets) - 12} more)" if len(dets) > 12 else ""
    return CalibrationError(f"camera {name!r}: {needed}; found {seen}{more}")


def calibrate_camera(name: str, detections: list[Detection], size: tuple[int, int],
                     spec: BoardSpec, placement: BoardPlacement, reference_frame: int,
                     distortion: str = "k1k2", min_views: int = 4,
                     fix_principal_point: bool = True) -> CameraCalibration:
    """Intrinsics from every usable view; world pose from the reference frame's board."""
    import cv2

    good = [d for d in detections if len(d.ids) >= MIN_CORNERS]
    if len(good) < min_views:
        raise _too_few(name, detections, f"need at least {min_views} frames with "
                       f">= {MIN_CORNERS} ChArUco corners, {len(good)} have that")
    ref = next((d for d in detections if d.frame == reference_frame), None)
    if ref is None or len(ref.ids) < MIN_CORNERS:
        n = 0 if ref is None else len(ref.ids)
        raise CalibrationError(
            f"camera {name!r}: reference frame {reference_frame} shows {n} ChArUco corners; "
            f"at least {MIN_CORNERS} are needed to place the camera")
    obj = [object_points(spec, d.ids).astype(np.float32) for d in good]
    img = [d.corners.astype(np.float32) for d in good]
    w, h = size
    f0 = 0.9 * w  # rough start; FIX_ASPECT_RATIO keeps fx/fy = 1
    K0 = np.array([[f0, 0, w / 2], [0, f0, h / 2], [0, 0, 1]])
    flags = calibration_flags(distortion, fix_principal_point)
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (w, h), K0, np.zeros(5), flags=flags)
    ref_obj = object_points(spec, ref.ids)
    ok, rvec, tvec = cv2.solvePnP(ref_obj, ref.corners, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError(f"camera {name!r}: pose solve failed on frame {reference_frame}")
    rvec, tvec = cv2.solvePnPRefineLM(ref_obj, ref.corners, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(ref_obj, rvec, tvec, K, dist)
    err = np.linalg.norm(proj.reshape(-1, 2) - ref.corners, axis=1)
    ref_px = float(np.sqrt(np.mean(err ** 2)))
    R_cb = cv2.Rodrigues(rvec)[0]
    depth = (ref_obj @ R_cb.T + tvec.reshape(1, 3))[:, 2]
    ref_mm = float(np.sqrt(np.mean((err * depth / K[0, 0]) ** 2)) * 1000)  # px -> board mm
    R_wb, origin = placement.board_to_world(spec)
    R = R_cb @ R_wb.T
    t = tvec.reshape(3) - R @ origin
    cam = Camera(name, K, R, t, (int(w), int(h)), np.asarray(dist, float).reshape(-1)[:5])
    return CameraCalibration(cam, float(rms), ref_px, ref_mm, [d.frame for d in good],
                             reference_frame, len(ref.ids))


def rig_to_dict(cameras: list[Camera]) -> dict:
    return {"format": RIG_FORMAT, "version": RIG_VERSION,
            "cameras": [c.to_dict() for c in cameras]}


def rig_from_dict(d: dict) -> list[Camera]:
    if d.get("format") != RIG_FORMAT:
        raise ValueError(f"not a camera rig: format is {d.get('format')!r}")
    if int(d.get("version", 0)) > RIG_VERSION:
        raise ValueError(f"camera rig version {d['version']} is newer than this rotograph reads")
    return [Camera.from_dict(c) for c in d["cameras"]]


def board_main(argv: list[str]) -> int:
    """`rotograph board --out board.png`: a printable ChArUco board matching the defaults."""
    import cv2

    ap = argparse.ArgumentParser(prog="rotograph board",
                                 description="Write a printable ChArUco calibration board.")
    ap.add_argument("--out", required=True, help="PNG file to write")
    d = BoardSpec()
    ap.add_argument("--squares-x", type=int, default=d.squares_x)
    ap.add_argument("--squares-y", type=int, default=d.squares_y)
    ap.add_argument("--square", type=float, default=d.square, help="square side, metres")
    ap.add_argument("--marker", type=float, default=d.marker, help="marker side, metres")
    ap.add_argument("--dictionary", default=d.dictionary, choices=DICTIONARIES)
    ap.add_argument("--px-per-square", type=int, default=200)
    args = ap.parse_args(argv)
    if not 0 < args.marker < args.square:
        print("rotograph board: --marker must be smaller than --square")
        return 2
    spec = BoardSpec(args.squares_x, args.squares_y, args.square, args.marker, args.dictionary)
    try:
        img = spec.image(args.px_per_square)
    except (AttributeError, cv2.error) as e:
        print(f"rotograph board: cannot build the board: {e}")
        return 2
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        print("rotograph board: PNG encoding failed")
        return 1
    from nodegraph.fileio import atomic_write

    atomic_write(args.out, buf.tobytes())
    print(f"wrote {args.out}: {json.dumps(spec.to_dict())}, print it at "
          f"{args.square * 100:g} cm per square")
    return 0


# --- node ---------------------------------------------------------------------

def _detections(ctx, video, spec: BoardSpec, step: int) -> list[Detection]:
    import cv2

    det = cv2.aruco.CharucoDetector(spec.board())
    frames = list(range(0, video.n_frames, max(1, step)))
    if frames[-1] != video.n_frames - 1:
        frames.append(video.n_frames - 1)  # the reference frame is usually the last
    out = []
    for i, f in enumerate(frames):
        ctx.report(i, len(frames), "finding the board")
        out.append(detect_board(video.frame(f), spec, f, det))
    return out


def _clips(ctx: Any, inputs: dict, params: dict) -> dict[str, Any]:
    """Camera name -> clip: the linked front/side inputs, then every clip `videos` names
    (a glob or a folder; each camera named by its file stem), for any number of cameras."""
    clips = {n: inputs[n] for n in ("front", "side") if inputs.get(n) is not None}
    if params.get("videos"):
        from .detect_pose import video_paths
        from .video_source import open_source, warn_views

        spec = str(params["videos"])
        if not Path(spec).expanduser().is_absolute():
            spec = str(ctx.base_dir / spec)
        opened = {}
        for name, path in video_paths(spec).items():
            if name in clips:
                raise NodeError(f"videos: camera {name!r} is also a linked input")
            opened[name] = open_source(str(path))
        warn_views(ctx, opened)
        clips.update(opened)
    return clips


def _videos_identity(spec: str) -> Any:
    """Changes when a clip `videos` names changes (names, sizes, times)."""
    import glob

    if not spec:
        return None
    p = Path(spec).expanduser()
    paths = sorted(p.iterdir()) if p.is_dir() else sorted(Path(h) for h in glob.glob(str(p)))
    return tuple((str(q), q.stat().st_size, q.stat().st_mtime_ns) for q in paths if q.is_file())


def _compute(ctx, inputs: dict, params: dict) -> dict:
    spec = BoardSpec(int(params["squares_x"]), int(params["squares_y"]), float(params["square"]),
                     float(params["marker"]), str(params["dictionary"]))
    placement = BoardPlacement(params["placement"], float(params["facing_deg"]),
                               float(params["lift"]))
    cams, reports = [], []
    for name, video in _clips(ctx, inputs, params).items():
        dets = _detections(ctx, video, spec, int(params["step"]))
        ref = int(params["reference_frame"])
        ref = video.n_frames - 1 if ref < 0 else ref
        try:
            cal = calibrate_camera(name, dets, tuple(video.size), spec, placement, ref,
                                   params["distortion"],
                                   fix_principal_point=bool(params["fix_principal_point"]))
        except CalibrationError as e:
            raise NodeError(str(e)) from None
        cams.append(cal.camera)
        reports.append(cal.report())
    if not cams:
        raise NodeError("link at least one calibration clip (front and/or side), or give "
                        "`videos` (a glob or folder of clips, one per camera)")
    rig = rig_to_dict(cams)
    files: list[str] = []
    if params["save"]:
        with ctx.outputs() as written:
            written.put(written.path(f"{ctx.node_id}.rig.json", ".json"),
                        json.dumps(rig, indent=1) + "\n")
        files = written.files
    from nodes.anim.rig import CameraRig

    # Triangulation takes the rig value itself; the JSON above is the same rig on disk.
    rig_value = CameraRig("calibrated", tuple(cams)) if len(cams) >= 2 else None
    if rig_value is None:
        ctx.warn("only one camera calibrated: no rig for triangulation")
    return {"rig": rig_value, "cameras": cams, "report": {"cameras": reports}, "files": files}


BOARD, PLACEMENT = BoardSpec(), BoardPlacement()  # the params' defaults

CALIBRATE = NodeType(
    name="rotoscope.calibrate",
    category="rotoscope",
    doc="Solve each camera's intrinsics and world pose from ChArUco board clips; the "
        "board's place at the reference frame gives the ground plane and origin.",
    inputs=(Input("front", "video", optional=True), Input("side", "video", optional=True)),
    outputs=(Output("rig", "camera_rig", doc="the calibrated cameras (also saved as JSON)"),
             Output("cameras", "any", doc="list of Camera"),
             Output("report", "report", doc="reprojection error px / mm per camera"),
             Output("files", "files")),
    params=(Param("squares_x", "int", BOARD.squares_x, min=3, max=40),
            Param("squares_y", "int", BOARD.squares_y, min=3, max=40),
            Param("square", "float", BOARD.square, min=0.001, max=2.0, doc="metres"),
            Param("marker", "float", BOARD.marker, min=0.001, max=2.0, doc="metres"),
            Param("dictionary", "choice", BOARD.dictionary, choices=DICTIONARIES),
            Param("placement", "choice", PLACEMENT.kind, choices=("upright", "floor")),
            Param("facing_deg", "float", PLACEMENT.facing_deg, min=-180.0, max=180.0),
            Param("lift", "float", PLACEMENT.lift, min=0.0, max=3.0, doc="metres above the floor"),
            Param("reference_frame", "int", -1, min=-1, max=1_000_000,
                  doc="frame with the board at its placement (-1 = last)"),
            Param("step", "int", 1, min=1, max=1000, doc="use every n-th frame"),
            Param("distortion", "choice", "k1k2", choices=("none", "k1k2", "full")),
            Param("fix_principal_point", "bool", True,
                  doc="keep the principal point at the image centre (few views)"),
            Param("videos", "str", "",
                  doc="more cameras: a glob or folder of board clips, one per camera, each "
                      "named by its file stem (beside or instead of front/side)"),
            Param("save", "bool", True, doc="write <node>.rig.json to the output folder")),
    compute=_compute, writes_files=lambda params: params["save"],
    fingerprint=lambda params: _videos_identity(params.get("videos", "")),
)


NODE_TYPES = [CALIBRATE]
