"""Vicon `.xcp` calibrations (Nexus / Shogun / CaraLive) -> a calibrated `CameraRig`.

The layout read (what Vicon documents for XCP files, and what Pose2Sim's converter and
other public readers use): an XML root holding `<Camera>` elements, each with
`DEVICEID`, `USERID`, `DISPLAY_TYPE`, `SENSOR_SIZE` ("w h", pixels),
`PIXEL_ASPECT_RATIO`, optionally `SKEW` and `SYSTEM`, and a `<KeyFrames>` list whose
`<KeyFrame>` holds `POSITION` (the camera centre in the world, mm), `ORIENTATION` (a
quaternion, x y z w: Vicon's documentation says the last value is the real part),
`FOCAL_LENGTH` and `PRINCIPAL_POINT` (sensor pixels) and `VICON_RADIAL2`
("ViconRadial2 cx cy w0 w1 w2").

Conventions (see docs/calibration.md for what is verified and what is not):
- world -> camera rotation = the rotation matrix of `ORIENTATION`, camera centre =
  `POSITION`, camera axes OpenCV's (x right, y down, z forward): the reading that
  Pose2Sim's converter and two other public readers share;
- K = [[f, skew, u], [0, f / PIXEL_ASPECT_RATIO, v], [0, 0, 1]];
- Vicon's radial model maps an image point to its corrected (pinhole) place:
  p_u = c + (1 + w0 r^2 + w1 r^4 + w2 r^6) (p_d - c), r = |p_d - c| in pixels (y
  scaled by the aspect ratio), c the distortion centre. That is the inverse direction of
  OpenCV's model and in pixels, so the coefficients cannot be copied; OpenCV's k1 k2 k3
  p1 p2 are fitted to it over the sensor and the fit's worst residual is reported;
- the world is Z-up (Vicon's default) and turned into rotograph's Y-up;
- a file with video cameras (`SYSTEM="DV"` or a `VideoInputDevice` display type) keeps
  only those (the marker cameras have no footage); the others are listed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim.camera import Camera
from nodes.anim.rig import CameraRig

from .rig_import import Z_UP_TO_Y_UP, RigImportError, _meta, _rig

FIT_GRID = 41  # sample points per sensor side for the distortion fit


def _floats(el: ET.Element, key: str, n: int, where: str, skip_words: bool = False
            ) -> np.ndarray:
    raw = el.get(key)
    if raw is None:
        raise RigImportError(f"{where}: no {key}")
    parts = raw.split()
    if skip_words:  # "ViconRadial2 cx cy ..." starts with the model's name
        parts = [x for x in parts if not x[:1].isalpha()]
    try:
        a = np.array([float(x) for x in parts])
    except ValueError:
        raise RigImportError(f"{where}: {key}={raw!r} is not {n} numbers") from None
    if a.size < n or not np.isfinite(a).all():
        raise RigImportError(f"{where}: {key}={raw!r} needs {n} finite numbers")
    return a


def vicon_undistort(pix: np.ndarray, centre: np.ndarray, w: np.ndarray, aspect: float
                    ) -> np.ndarray:
    """Vicon's radial correction: image pixels (N, 2) -> pinhole pixels."""
    s = np.array([1.0, aspect])
    d = (pix - centre) * s
    r2 = np.sum(d * d, axis=1, keepdims=True)
    scale = 1.0 + w[0] * r2 + w[1] * r2**2 + w[2] * r2**3
    return centre + scale * d / s


def fit_opencv_distortion(K: np.ndarray, size: tuple[int, int], centre: np.ndarray,
                          w: np.ndarray, aspect: float) -> tuple[np.ndarray, float]:
    """OpenCV (k1 k2 p1 p2 k3) whose distortion matches Vicon's correction over the sensor
    (least squares on a grid of image points), and the worst residual in pixels."""
    import cv2

    gx = np.linspace(0, size[0] - 1, FIT_GRID)
    gy = np.linspace(0, size[1] - 1, FIT_GRID)
    pd = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    pu = vicon_undistort(pd, centre, w, aspect)
    Ki = np.linalg.inv(K)
    xd = (np.c_[pd, np.ones(len(pd))] @ Ki.T)[:, :2]
    xu = (np.c_[pu, np.ones(len(pu))] @ Ki.T)[:, :2]
    x, y = xu[:, 0], xu[:, 1]
    r2 = x * x + y * y
    # x_d - x_u is linear in (k1, k2, k3, p1, p2) for OpenCV's model
    ax = np.stack([x * r2, x * r2**2, x * r2**3, 2 * x * y, r2 + 2 * x * x], axis=1)
    ay = np.stack([y * r2, y * r2**2, y * r2**3, r2 + 2 * y * y, 2 * x * y], axis=1)
    A = np.concatenate([ax, ay])
    b = np.concatenate([xd[:, 0] - x, xd[:, 1] - y])
    k1, k2, k3, p1, p2 = np.linalg.lstsq(A, b, rcond=None)[0]
    dist = np.array([k1, k2, p1, p2, k3])
    obj = np.c_[xu, np.ones(len(xu))].reshape(-1, 1, 3)
    back, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, dist)
    return dist, float(np.abs(back.reshape(-1, 2) - pd).max())


def _is_video(cam: ET.Element) -> bool:
    return cam.get("SYSTEM") == "DV" or "VideoInputDevice" in (cam.get("DISPLAY_TYPE") or "")


def _camera(cam: ET.Element, p: Path, i: int) -> tuple[Camera, dict[str, Any]]:
    name = cam.get("DEVICEID") or cam.get("USERID") or f"cam{i + 1:02d}"
    where = f"{p} Camera {name!r}"
    frames = cam.findall("KeyFrames/KeyFrame")
    if not frames:
        raise RigImportError(f"{where}: no <KeyFrames><KeyFrame> with the calibration")
    kf = frames[0]
    size_f = _floats(cam, "SENSOR_SIZE", 2, where)
    size = (int(round(size_f[0])), int(round(size_f[1])))
    aspect = float(_floats(cam, "PIXEL_ASPECT_RATIO", 1, where)[0]) \
        if cam.get("PIXEL_ASPECT_RATIO") else 1.0
    skew = float(_floats(cam, "SKEW", 1, where)[0]) if cam.get("SKEW") else 0.0
    f = float(_floats(kf, "FOCAL_LENGTH", 1, where)[0])
    u, v = _floats(kf, "PRINCIPAL_POINT", 2, where)[:2]
    if aspect <= 0 or f <= 0:
        raise RigImportError(f"{where}: FOCAL_LENGTH {f} and PIXEL_ASPECT_RATIO {aspect} "
                             "must be positive")
    K = np.array([[f, skew, u], [0.0, f / aspect, v], [0.0, 0.0, 1.0]])
    q = _floats(kf, "ORIENTATION", 4, where)[:4]
    if not 0.9 < np.linalg.norm(q) < 1.1:
        raise RigImportError(f"{where}: ORIENTATION {q.tolist()} is not a unit quaternion")
    R = Rotation.from_quat(q).as_matrix()  # scipy's order is x y z w, as Vicon's
    centre = _floats(kf, "POSITION", 3, where)[:3] / 1000.0  # mm -> m
    R = R @ Z_UP_TO_Y_UP.T
    centre = Z_UP_TO_Y_UP @ centre
    info: dict[str, Any] = {"userid": cam.get("USERID"), "type": cam.get("DISPLAY_TYPE")}
    if len(frames) > 1:
        info["keyframes"] = f"{len(frames)} (a moving camera): the first is used"
    dist = np.zeros(5)
    if kf.get("VICON_RADIAL2") is not None:
        r = _floats(kf, "VICON_RADIAL2", 4, where, skip_words=True)
        w = np.concatenate([r[2:5], np.zeros(max(0, 5 - r.size))])[:3]
        if np.any(w):
            dist, resid = fit_opencv_distortion(K, size, r[:2], w, aspect)
            info["distortion_fit_px"] = round(resid, 4)
    elif kf.get("VICON_RADIAL") is not None:
        # an older model whose layout no document we found gives: refuse, never guess
        raise RigImportError(f"{where}: VICON_RADIAL (the older distortion model) is not "
                             "supported; re-export the calibration with VICON_RADIAL2")
    return Camera(name, K, R, -R @ centre, size, dist), info


def read_xcp(p: Path, text: str) -> CameraRig:
    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise RigImportError(f"{p}: not valid XML: {exc}") from None
    elems = list(root.iter("Camera"))
    if not elems:
        raise RigImportError(f"{p}: no <Camera> elements")
    video = [c for c in elems if _is_video(c)]
    use = video or elems
    skipped = [c.get("DEVICEID") or c.get("USERID") for c in elems if c not in use]
    cams, info = [], {}
    for i, c in enumerate(use):
        cam, meta = _camera(c, p, i)
        cams.append(cam)
        info[cam.name] = meta
    extra: dict[str, Any] = {"units": "mm -> m", "cameras": info}
    if skipped:
        extra["skipped_marker_cameras"] = skipped
    return _rig(cams, p, _meta(p, "vicon-xcp", True, **extra))
