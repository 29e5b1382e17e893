"""Plain chessboard calibration (what most people print), beside ChArUco (`calibrate.py`).

Intrinsics come from photos or clips of a chessboard of `cols` x `rows` inner corners
(`cv2.findChessboardCornersSB`); each camera's pose from either points of known world
coordinates clicked in one picture of the scene, or a board at a known place in the
world (both `cv2.solvePnP`).

Finding the board. With the default flags, `findChessboardCornersSB` finds the demo's
board in 2-4 of 7 phone photos per camera: a 1088x1920 photo with the board a fifth of
the frame, soft and unevenly lit. Measured on those 28 photos: at full size with
`CALIB_CB_EXHAUSTIVE` 26 are found (~1.4 s each here); at half size (INTER_AREA) with
`CALIB_CB_EXHAUSTIVE` the same 26 in ~0.35 s each, so the search runs at half size first
and at 3/4 size when that fails. The two never found are a board cut off by the frame
and one seen edge-on. The corners are taken from the detector's own sub-pixel fit, mapped
back to full size; `cv2.cornerSubPix` on top measured worse (calibration RMS 0.12-0.22 px
-> 0.29-0.40 px).

Numbering. A board with cols + rows odd (4 x 7) is not symmetric under a half turn, and
`findChessboardCornersSB` numbers it from the end whose corner square is white (all 26
demo detections do). A detection numbered from the other end (the black corner) is in
the wrong order for a board's pose: `canonical_order` turns its numbering round, and the
report lists it under `renumbered`. A board's world pose therefore puts its first inner
corner beside a white corner square.

Checking a detection. A corner list in the wrong order (scrambled rows, a mirrored or
transposed grid) would feed calibrateCamera a board that does not exist. Each detection
must (1) fit a homography from the board plane to within `MAX_GRID_PX` (plus 3% of the
corner spacing) at every corner and (2) be seen from the board's front: the grid's
handedness in the image is that of the board, so a mirrored order has the wrong sign.
After calibrating, a photo whose reprojection RMS is far above the others'
(`OUTLIER_FACTOR` x the median and over 1 px) is dropped and the camera recalibrated.
Every rejected photo is reported with the reason.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nodes.anim.camera import Camera
from nodes.rotoscope.calibrate import CalibrationError, calibration_flags
from nodes.rotoscope.video_source import IMAGE_EXTS, VIDEO_EXTS  # what the footage reads

SEARCH_SCALES = (0.5, 0.75)  # detection image sizes tried in turn (see module doc)
MAX_GRID_PX = 3.0
OUTLIER_FACTOR = 3.0
MIN_VIEWS = 3


class ChessboardError(ValueError):
    """Too few usable board views, or a pose that cannot be solved; says which camera."""


@dataclass(frozen=True)
class Chessboard:
    cols: int = 4  # inner corners along a row
    rows: int = 7  # inner corners down a column
    square: float = 0.06  # metres

    @property
    def pattern(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    def object_points(self) -> np.ndarray:
        """(cols*rows, 3) board-frame corners in the detector's order (row by row), m."""
        c, r = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.stack([c.ravel(), r.ravel(), np.zeros(c.size)], axis=1) * self.square


@dataclass(frozen=True, eq=False)
class BoardView:
    source: str  # file (and frame for clips)
    corners: np.ndarray | None  # (N, 2) pixels, None when not found or rejected
    size: tuple[int, int]
    problem: str = ""  # why it is not used ('' = usable)
    renumbered: bool = False  # the detector numbered it from the wrong end (turned round)


def find_chessboard(image: np.ndarray, board: Chessboard,
                    scales: Sequence[float] = SEARCH_SCALES) -> np.ndarray | None:
    """(N, 2) full-size corner pixels numbered from the board's white corner, or None."""
    import cv2

    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    found = detect_corners(grey, board, scales)
    return None if found is None else canonical_order(grey, found, board)


def detect_corners(grey: np.ndarray, board: Chessboard,
                   scales: Sequence[float] = SEARCH_SCALES) -> np.ndarray | None:
    """(N, 2) full-size corner pixels in the detector's own numbering, or None."""
    import cv2

    for s in scales:
        small = grey if s == 1 else cv2.resize(grey, None, fx=s, fy=s,
                                                interpolation=cv2.INTER_AREA)
        ok, corners = cv2.findChessboardCornersSB(small, board.pattern,
                                                  flags=cv2.CALIB_CB_EXHAUSTIVE)
        if ok:
            # pixel centres: a small-image pixel x covers full-size (x + 0.5) / s - 0.5
            return (corners.reshape(-1, 2).astype(np.float64) + 0.5) / s - 0.5
    return None


def canonical_order(grey: np.ndarray, corners: np.ndarray, board: Chessboard) -> np.ndarray:
    """Number the corners from the end next to a white corner square (OpenCV's own).

    A board with an odd number of inner corners in all (cols + rows odd, e.g. 4 x 7) is
    not symmetric under a half turn: its square just inside the first corner and the one
    just inside the last differ in colour. The detector may number it from either end;
    reversing the list (a half turn of the numbering) when the first is the darker makes
    the numbering the board's own, so a board's pose (extrinsics) is not turned by 180
    degrees. A symmetric board cannot be told apart and is left as found."""
    if (board.cols + board.rows) % 2 == 0:
        return corners
    g = corners.reshape(board.rows, board.cols, 2)
    first = _square_grey(grey, g[:2, :2].reshape(-1, 2))
    last = _square_grey(grey, g[-2:, -2:].reshape(-1, 2))
    return corners[::-1].copy() if first < last else corners


def _square_grey(grey: np.ndarray, quad: np.ndarray) -> float:
    """Mean grey of the middle of a square given its four corners."""
    c = quad.mean(axis=0)
    r = max(1, int(0.15 * np.linalg.norm(quad[0] - quad[-1])))
    x, y = int(round(c[0])), int(round(c[1]))
    patch = grey[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]
    return float(patch.mean()) if patch.size else 0.0


def order_problem(corners: np.ndarray, board: Chessboard) -> str:
    """'' when the corners are a plausible view of the board in its order, else why not."""
    import cv2

    obj = board.object_points()[:, :2]
    if len(corners) != len(obj):
        return f"{len(corners)} corners, the board has {len(obj)}"
    H, _ = cv2.findHomography(obj, corners, 0)
    if H is None:
        return "corners fit no plane view of the board"
    fit = cv2.perspectiveTransform(obj.reshape(-1, 1, 2), H).reshape(-1, 2)
    worst = float(np.linalg.norm(fit - corners, axis=1).max())
    spacing = float(np.median(np.linalg.norm(np.diff(corners.reshape(board.rows, board.cols, 2),
                                                      axis=1), axis=2)))
    if worst > MAX_GRID_PX + 0.03 * spacing:
        return (f"corners out of order: the grid is off a plane view by {worst:.1f} px "
                f"(rows or columns scrambled)")
    centre = H @ [obj[:, 0].mean(), obj[:, 1].mean(), 1.0]
    J = H[:2, :2] - np.outer(centre[:2] / centre[2], H[2, :2])
    if np.linalg.det(J) * centre[2] <= 0:
        return "corners in mirrored order (the grid would be seen from behind the board)"
    return ""


def read_views(path: str | Path, board: Chessboard, step: int = 10,
               progress: Any = None) -> list[BoardView]:
    """Board views in one photo, a folder of photos, or a clip (every `step`-th frame)."""
    import cv2

    p = Path(path)
    files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_EXTS + VIDEO_EXTS
                   and f.is_file()) \
        if p.is_dir() else [p]
    frames: list[tuple[str, np.ndarray]] = []
    for f in files:
        if f.suffix.lower() in VIDEO_EXTS:
            cap = cv2.VideoCapture(str(f))
            n = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                if n % max(1, step) == 0:
                    frames.append((f"{f.name}#{n}", img))
                n += 1
            cap.release()
        else:
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise ChessboardError(f"cannot read image {f}")
            frames.append((f.name, img))
    views = []
    for i, (name, img) in enumerate(frames):
        if progress is not None:
            progress(i, len(frames), f"finding the board: {name}")
        size = (int(img.shape[1]), int(img.shape[0]))
        found = detect_corners(img, board)
        if found is None:
            views.append(BoardView(name, None, size, "board not found"))
            continue
        corners = canonical_order(img, found, board)
        problem = order_problem(corners, board)
        views.append(BoardView(name, None if problem else corners, size, problem,
                               corners is not found))
    return views


@dataclass(frozen=True, eq=False)
class Intrinsics:
    name: str
    K: np.ndarray
    dist: np.ndarray
    size: tuple[int, int]
    rms_px: float
    per_view_px: dict[str, float]
    rejected: dict[str, str] = field(default_factory=dict)
    renumbered: tuple[str, ...] = ()  # views the detector numbered from the wrong end
    std: dict[str, float] = field(default_factory=dict)  # 1-sigma of fx, cx, cy, k1, k2
    corners: tuple[np.ndarray, ...] = ()  # the views used, for checks against a reference
    board: Chessboard | None = None

    def report(self, reference: Camera | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {
            "camera": self.name, "size": list(self.size), "fx": float(self.K[0, 0]),
            "fy": float(self.K[1, 1]), "cx": float(self.K[0, 2]), "cy": float(self.K[1, 2]),
            "dist": self.dist.tolist(), "rms_px": self.rms_px, "std": self.std,
            "views_used": len(self.per_view_px), "per_view_px": self.per_view_px,
            "rejected": self.rejected, "renumbered": list(self.renumbered)}
        if reference is not None:
            out["reference"] = compare_intrinsics(self.K, self.dist, reference)
            rms = self.rms_with(reference)
            if rms is not None:
                out["reference"]["rms_px"] = rms
        return out

    def rms_with(self, cam: Camera) -> float | None:
        """RMS reprojection of these board views through another calibration's K and
        distortion (each view's pose solved for it): how well that calibration explains
        the photos (None when its image size differs)."""
        import cv2

        if tuple(cam.size) != tuple(self.size) or not self.corners or self.board is None:
            return None
        obj = self.board.object_points()
        sq, n = 0.0, 0
        for c in self.corners:
            ok, rvec, tvec = cv2.solvePnP(obj, c, cam.K, cam.dist)
            if not ok:
                continue
            rvec, tvec = cv2.solvePnPRefineLM(obj, c, cam.K, cam.dist, rvec, tvec)
            px, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist)
            sq += float(((px.reshape(-1, 2) - c) ** 2).sum())
            n += len(c)
        return float(np.sqrt(sq / n)) if n else None


def compare_intrinsics(K: np.ndarray, dist: np.ndarray, ref: Camera) -> dict[str, Any]:
    return {"fx": float(ref.K[0, 0]), "cx": float(ref.K[0, 2]), "cy": float(ref.K[1, 2]),
            "dist": ref.dist.tolist(),
            "focal_diff_pct": float(100 * (K[0, 0] / ref.K[0, 0] - 1)),
            "principal_point_diff_px": float(np.linalg.norm(K[:2, 2] - ref.K[:2, 2])),
            "k1_diff": float(dist[0] - ref.dist[0])}


def _flags(distortion: str, fix_principal_point: bool) -> int:
    try:
        return calibration_flags(distortion, fix_principal_point)
    except CalibrationError as e:
        raise ChessboardError(str(e)) from None


def calibrate_intrinsics(name: str, views: Sequence[BoardView], board: Chessboard,
                         distortion: str = "k1k2", fix_principal_point: bool = False,
                         min_views: int = MIN_VIEWS) -> Intrinsics:
    """K and distortion from every usable view; outlier views dropped (see module doc)."""
    import cv2

    rejected = {v.source: v.problem for v in views if v.problem}
    good = [v for v in views if v.corners is not None]
    sizes = {v.size for v in good}
    if len(sizes) > 1:
        raise ChessboardError(f"camera {name!r}: board views of different sizes {sorted(sizes)}")
    while True:
        if len(good) < min_views:
            said = "; ".join(f"{k}: {r}" for k, r in rejected.items()) or "no views"
            raise ChessboardError(f"camera {name!r}: {len(good)} usable chessboard views, "
                                  f"need {min_views} ({said})")
        w, h = good[0].size
        K0 = np.array([[0.9 * max(w, h), 0, w / 2], [0, 0.9 * max(w, h), h / 2], [0, 0, 1.0]])
        obj = board.object_points().astype(np.float32)
        rms, K, dist, _, _, std, _, per_view = cv2.calibrateCameraExtended(
            [obj] * len(good), [v.corners.astype(np.float32) for v in good], (w, h), K0,
            np.zeros(5), flags=_flags(distortion, fix_principal_point))
        per_view = per_view.reshape(-1)
        worst = int(np.argmax(per_view))
        limit = max(OUTLIER_FACTOR * float(np.median(per_view)), 1.0)
        if per_view[worst] <= limit or len(good) <= min_views:
            break
        rejected[good[worst].source] = (f"reprojection {per_view[worst]:.2f} px, over "
                                        f"{limit:.2f} px ({OUTLIER_FACTOR:g}x the median)")
        good = good[:worst] + good[worst + 1:]
    sd = np.asarray(std, float).reshape(-1)
    # with the aspect ratio fixed OpenCV reports f's deviation under fy (fx's is 0)
    sigma = {k: float(sd[i]) for k, i in (("cx", 2), ("cy", 3), ("k1", 4), ("k2", 5))
             if i < len(sd)}
    sigma["fx"] = float(max(sd[0], sd[1])) if len(sd) > 1 else float("nan")
    return Intrinsics(name, K, np.asarray(dist, float).reshape(-1)[:5], (int(w), int(h)),
                      float(rms), {v.source: float(e) for v, e in zip(good, per_view,
                                                                      strict=True)},
                      rejected, tuple(v.source for v in good if v.renumbered), sigma,
                      tuple(v.corners for v in good), board)


@dataclass(frozen=True, eq=False)
class Pose:
    camera: Camera
    rms_px: float
    points: int


def pose_from_points(intr: Intrinsics, pixels: np.ndarray, world: np.ndarray) -> Pose:
    """The camera's world pose from >= 4 image points of known world coordinates
    (rotograph world: +Y up, metres), by solvePnP refined by Levenberg-Marquardt."""
    import cv2

    px = np.asarray(pixels, np.float64).reshape(-1, 2)
    X = np.asarray(world, np.float64).reshape(-1, 3)
    if len(px) != len(X) or len(px) < 4:
        raise ChessboardError(f"camera {intr.name!r}: need >= 4 clicked points with a world "
                              f"point each, got {len(px)} pixels and {len(X)} points")
    method = cv2.SOLVEPNP_SQPNP if len(px) >= 3 else cv2.SOLVEPNP_ITERATIVE
    ok, rvec, tvec = cv2.solvePnP(X, px, intr.K, intr.dist, flags=method)
    if not ok:
        raise ChessboardError(f"camera {intr.name!r}: no pose fits the clicked points")
    rvec, tvec = cv2.solvePnPRefineLM(X, px, intr.K, intr.dist, rvec, tvec)
    R = cv2.Rodrigues(rvec)[0]
    cam = Camera(intr.name, intr.K, R, tvec.reshape(3), intr.size, intr.dist)
    err = np.linalg.norm(cam.project(X) - px, axis=1)
    if (cam.to_camera(X)[:, 2] <= 0).any():
        raise ChessboardError(f"camera {intr.name!r}: the pose puts clicked points behind "
                              "the camera; check the clicks' order against the points")
    return Pose(cam, float(np.sqrt(np.mean(err ** 2))), len(px))


def board_world_points(board: Chessboard, origin: Sequence[float], x_axis: Sequence[float],
                       y_axis: Sequence[float]) -> np.ndarray:
    """World corners of a board whose first corner is at `origin` with its rows along
    `x_axis` and its columns along `y_axis` (directions, normalised here)."""
    o = np.asarray(origin, float)
    x = np.asarray(x_axis, float)
    y = np.asarray(y_axis, float)
    x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
    b = board.object_points()
    return o + b[:, :1] * x + b[:, 1:2] * y


def camera_name(path: Path, pattern: str) -> str:
    """The camera a photo folder or clip belongs to: the first match of `pattern`
    (e.g. 'int_cam01_img' -> 'cam01'), else the name without its extension."""
    m = re.search(pattern, path.name) if pattern else None
    return m.group(1) if m and m.groups() else (m.group(0) if m else path.stem)


def camera_sources(folder: str | Path, pattern: str) -> dict[str, Path]:
    """{camera: folder or clip} under `folder`: its subfolders and clips, one camera each;
    or the folder itself when it holds photos directly."""
    root = Path(folder)
    if not root.is_dir():
        raise ChessboardError(f"{root} is not a folder of chessboard photos or clips")
    out: dict[str, Path] = {}
    for p in sorted(root.iterdir()):
        if p.is_dir() or p.suffix.lower() in VIDEO_EXTS:
            name = camera_name(p, pattern)
            if name in out:
                raise ChessboardError(f"{root}: two sources for camera {name!r} "
                                      f"({out[name].name}, {p.name}); set camera_pattern")
            out[name] = p
    if not out and any(p.suffix.lower() in IMAGE_EXTS for p in root.iterdir()):
        out[camera_name(root, pattern)] = root
    if not out:
        raise ChessboardError(f"{root}: no photo folders or clips found")
    return out


def extrinsic_pose(intr: Intrinsics, spec: Mapping[str, Any], board: Chessboard,
                   to_world: np.ndarray, base: Path | None = None) -> Pose:
    """One camera's pose from its `extrinsics` entry: clicked points
    ({"pixels": [[u, v], ...], "points": [[x, y, z], ...]}) or a board picture
    ({"board_image": path, "origin": [...], "x_axis": [...], "y_axis": [...]})."""
    import cv2

    if "pixels" in spec:
        world = np.asarray(spec.get("points", []), float).reshape(-1, 3) @ to_world.T
        return pose_from_points(intr, np.asarray(spec["pixels"], float), world)
    if "board_image" in spec:
        p = Path(spec["board_image"])
        p = p if p.is_absolute() or base is None else base / p
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ChessboardError(f"camera {intr.name!r}: cannot read board image {p}")
        corners = find_chessboard(img, board)
        if corners is None:
            raise ChessboardError(f"camera {intr.name!r}: no chessboard found in {p}")
        problem = order_problem(corners, board)
        if problem:
            raise ChessboardError(f"camera {intr.name!r}: {p}: {problem}")
        world = board_world_points(board, spec.get("origin", [0, 0, 0]),
                                   spec.get("x_axis", [1, 0, 0]),
                                   spec.get("y_axis", [0, 0, 1])) @ to_world.T
        return pose_from_points(intr, corners, world)
    raise ChessboardError(f"camera {intr.name!r}: an extrinsics entry needs 'pixels' + "
                          "'points' (clicked scene points) or 'board_image' (+ origin, axes)")
