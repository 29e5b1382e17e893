"""Camera calibrations from other systems -> a calibrated `CameraRig`.

`read_rig(path)` reads, by the file's content (not its name):
- rotograph's own rig JSON (`{"format": "rotograph.rig", ...}`, see `rig.py`);
- the OpenCV TOML that Pose2Sim, Sports2D and Anipose write: one table per camera with
  `name`, `size` [w, h], `matrix` K, `distortions` (k1 k2 p1 p2 [k3]), `rotation`
  (Rodrigues vector) and `translation` (metres), world -> camera;
- Qualisys `.qca.txt` (XML): per camera `transform` (position in mm and a rotation
  whose rows are the camera's axes in Qualisys' camera frame: x right, y up, z back),
  `intrinsic` in 1/64 sub-pixels of the sensor, `fov_video` (the image's window on the
  sensor), scaled from 1080p when a video camera's `video_resolution` is lower ("540p");
- EasyMocap `intri.yml` / `extri.yml` (OpenCV FileStorage YAML; either file, the other
  one beside it): `names`, `K_<cam>`, `dist_<cam>`, `R_<cam>` (Rodrigues) or
  `Rot_<cam>`, `T_<cam>` (metres), world -> camera;
- Vicon `.xcp` (XML, `vicon_xcp.py`): per `<Camera>` its first `<KeyFrame>`: `POSITION`
  (camera centre, mm), `ORIENTATION` (quaternion x y z w), `FOCAL_LENGTH`,
  `PRINCIPAL_POINT` (sensor pixels), `VICON_RADIAL2` (Vicon's own radial model, turned
  into OpenCV coefficients by a fit, its residual reported).

World axes. rotograph's world is +Y up. Qualisys and Pose2Sim worlds are +Z up; they are
turned into Y-up by the fixed rotation (x, y, z) -> (x, z, -y) (`Z_UP_TO_Y_UP`): the
floor plane stays the floor, +X stays +X. Which world a file has: Qualisys always Z-up;
TOML and EasyMocap files say nothing, so `up="auto"` takes Z-up (what Pose2Sim, Sports2D
and EasyMocap use) and `up="y"` keeps the file's axes. The rig written back records the
rotation it applied (`import.world_rotation`), the source file and the format.

Distortion. Qualisys' `radialDistortion1/2/3` and `tangentalDistortion1/2` are OpenCV's
k1 k2 k3 p1 p2 on normalised image coordinates, so they are dimensionless and kept as
written. (Pose2Sim's converter divides them by 64 like the sub-pixel focal lengths; a
chessboard calibration of the demo's phones gives k1 ~ -0.048 against Qualisys' -0.046
and the converter's -0.0007, so the undivided values are the ones to trust; see
docs/calibration.md.)
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph.fileio import UnreadableFile, read_bounded_text
from nodes.anim.camera import (
    SIZE_FITS,  # noqa: F401 (re-exported: the node's choices)
    Camera,
)
from nodes.anim.rig import RIG_FORMAT, CameraRig, rig_from_dict

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
UPS = ("auto", "z", "y")
QUALISYS_SUBPIXELS = 64.0  # qca intrinsics are in 1/64 sensor pixels


MAX_CALIBRATION_BYTES = 64 * 2**20


class RigImportError(ValueError):
    """A calibration file that cannot be read; the message names the file and place."""


def read_rig(path: str | Path, up: str = "auto") -> CameraRig:
    """Any supported calibration file -> a calibrated rig in rotograph's world (+Y up, m)."""
    if up not in UPS:
        raise RigImportError(f"up must be one of {UPS}, got {up!r}")
    p = Path(path)
    try:
        text = read_bounded_text(p, MAX_CALIBRATION_BYTES, "calibration", errors="replace")
    except UnreadableFile as exc:
        raise RigImportError(str(exc)) from None
    except OSError as exc:
        raise RigImportError(f"cannot read calibration {p}: {exc.strerror or exc}") from None
    head = text.lstrip()[:4096]
    if head.startswith("{"):
        return _rotograph_json(p, text)
    if head.startswith("<") and "<calibration" in head:
        return _qualisys(p, text)
    if head.startswith("<") and ("<Cameras" in head or "<Camera " in head):
        from .vicon_xcp import read_xcp

        return read_xcp(p, text)
    if head.startswith("%YAML") or "K_" in head or "R_" in head or "names" in head[:200]:
        return _easymocap(p, up)
    if head.startswith("[") or "matrix" in text:
        return _opencv_toml(p, text, up)
    raise RigImportError(f"{p}: not a calibration rotograph reads (rotograph.rig JSON, "
                         "OpenCV/Pose2Sim TOML, Qualisys .qca.txt, EasyMocap intri/extri.yml, "
                         "Vicon .xcp)")


def _world(R: np.ndarray, t: np.ndarray, z_up: bool) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera (R, t) in the file's world -> the same camera in rotograph's world.
    X_y = M X_z, so x_cam = R X_z + t = (R M^T) X_y + t."""
    return (R @ Z_UP_TO_Y_UP.T, t) if z_up else (R, t)


def _meta(p: Path, fmt: str, z_up: bool, **extra: Any) -> dict[str, Any]:
    return {"source": str(p), "format": fmt, "world": "Z-up -> Y-up" if z_up else "as in file",
            "world_rotation": (Z_UP_TO_Y_UP if z_up else np.eye(3)).tolist(), **extra}


def _rig(cams: list[Camera], p: Path, meta: dict[str, Any]) -> CameraRig:
    if len(cams) < 2:
        raise RigImportError(f"{p}: a rig needs at least two cameras, the file has {len(cams)}")
    from .rig_checks import camera_problems

    problems = [msg for c in cams for msg in camera_problems(c)]
    if problems:
        raise RigImportError(f"{p}: " + "; ".join(problems))
    try:
        return CameraRig("calibrated", tuple(cams), imported=meta)
    except ValueError as exc:
        raise RigImportError(f"{p}: {exc}") from None


def _matrix(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(value, float)
        if a.size != int(np.prod(shape)) or not np.isfinite(a).all():
            raise ValueError
        return a.reshape(shape)
    except (TypeError, ValueError):
        raise RigImportError(f"{where}: expected {'x'.join(map(str, shape))} finite numbers, "
                             f"got {value!r}") from None


def _rotation(R: np.ndarray, where: str) -> np.ndarray:
    if abs(np.linalg.det(R) - 1.0) > 1e-3 or np.abs(R @ R.T - np.eye(3)).max() > 1e-3:
        raise RigImportError(f"{where}: not a rotation matrix (det {np.linalg.det(R):.4f})")
    u, _, vt = np.linalg.svd(R)  # re-orthonormalise the printed digits
    return u @ vt


def _rodrigues(v: Any, where: str) -> np.ndarray:
    import cv2

    a = np.asarray(v, float)
    if a.size == 9:
        return _rotation(a.reshape(3, 3), where)
    return cv2.Rodrigues(_matrix(a, (3,), where))[0]


# --- rotograph JSON ------------------------------------------------------------------

def _rotograph_json(p: Path, text: str) -> CameraRig:
    try:
        d = json.loads(text)
        if d.get("format") != RIG_FORMAT:
            raise ValueError(f"format is {d.get('format')!r}, expected {RIG_FORMAT!r}")
        return rig_from_dict(d)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise RigImportError(f"{p}: {exc}") from None


# --- OpenCV / Pose2Sim / Sports2D / Anipose TOML -------------------------------------

def _opencv_toml(p: Path, text: str, up: str) -> CameraRig:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RigImportError(f"{p}: not valid TOML: {exc}") from None
    z_up = up in ("auto", "z")
    cams = []
    for section, c in doc.items():
        if not isinstance(c, dict) or "matrix" not in c:
            continue  # [metadata] and the like
        where = f"{p} [{section}]"
        if c.get("fisheye"):
            raise RigImportError(f"{where}: fisheye lenses are not supported (OpenCV's "
                                 "pinhole + radial/tangential model only)")
        K = _matrix(c["matrix"], (3, 3), f"{where} matrix")
        dist = np.asarray(c.get("distortions", [0.0] * 4), float).reshape(-1)
        R = _rodrigues(c.get("rotation"), f"{where} rotation")
        t = _matrix(c.get("translation"), (3,), f"{where} translation")
        if "size" not in c:
            raise RigImportError(f"{where}: no image size")
        w, h = _matrix(c["size"], (2,), f"{where} size")
        R, t = _world(R, t, z_up)
        cams.append(Camera(str(c.get("name", section)), K, R, t, (int(round(w)), int(round(h))),
                           _dist5(dist, where)))
    if not cams:
        raise RigImportError(f"{p}: no camera tables (with `matrix`) in this TOML")
    return _rig(cams, p, _meta(p, "opencv-toml", z_up))


def _dist5(dist: np.ndarray, where: str) -> np.ndarray:
    if dist.size not in (4, 5, 8, 12, 14) or not np.isfinite(dist).all():
        raise RigImportError(f"{where}: distortion needs 4, 5, 8, 12 or 14 OpenCV "
                             f"coefficients, got {dist.size}")
    return np.concatenate([dist, np.zeros(5 - dist.size)]) if dist.size == 4 else dist


# --- Qualisys .qca.txt ----------------------------------------------------------------

def _qualisys(p: Path, text: str) -> CameraRig:
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise RigImportError(f"{p}: not valid XML: {exc}") from None
    # Qualisys' camera frame is x right, y up, z backward; OpenCV's x right, y down, z on
    flip = np.diag([1.0, -1.0, -1.0])
    cams = []
    scaled: dict[str, str] = {}
    for i, cam in enumerate(root.iter("camera")):
        name = cam.get("serial") or f"cam{i + 1:02d}"
        where = f"{p} camera {name!r}"
        if cam.get("active", "1") == "0":
            continue
        tr, intr, fov = cam.find("transform"), cam.find("intrinsic"), cam.find("fov_video")
        if tr is None or intr is None or fov is None:
            raise RigImportError(f"{where}: needs transform, intrinsic and fov_video elements")
        try:
            if float(cam.get("viewrotation", "0") or 0) != 0:
                raise RigImportError(f"{where}: viewrotation {cam.get('viewrotation')} (a "
                                     "rotated camera image) is not supported yet")
            r = np.array([[float(tr.get(f"r{i}{j}")) for j in (1, 2, 3)] for i in (1, 2, 3)])
            centre = np.array([float(tr.get(k)) for k in "xyz"]) / 1000.0  # mm -> m
            s = QUALISYS_SUBPIXELS
            left, top = float(fov.get("left")), float(fov.get("top"))
            w = int(round(float(fov.get("right")) - left + 1))
            h = int(round(float(fov.get("bottom")) - top + 1))
            fu, fv = float(intr.get("focalLengthU")) / s, float(intr.get("focalLengthV")) / s
            cu = float(intr.get("centerPointU")) / s - left
            cv = float(intr.get("centerPointV")) / s - top
            skew = float(intr.get("skew", "0") or 0) / s
            # a video camera recording below its 1080p sensor mode (e.g. "540p"): the
            # calibration is in 1080p pixels, the footage is scaled down from them
            res = cam.get("video_resolution")
            if res not in (None, "", "N/A"):
                k = float(str(res).rstrip("pP")) / 1080.0
                fu, fv, cu, cv, skew = fu * k, fv * k, (cu + 0.5) * k - 0.5, \
                    (cv + 0.5) * k - 0.5, skew * k
                w, h = int(round(w * k)), int(round(h * k))
                scaled[name] = str(res)
            dist = np.array([float(intr.get(k, "0") or 0) for k in
                             ("radialDistortion1", "radialDistortion2", "tangentalDistortion1",
                              "tangentalDistortion2", "radialDistortion3")])
        except (TypeError, ValueError) as exc:
            raise RigImportError(f"{where}: missing or bad number ({exc})") from None
        R = flip @ _rotation(r, f"{where} transform")
        R = R @ Z_UP_TO_Y_UP.T
        centre = Z_UP_TO_Y_UP @ centre
        K = np.array([[fu, skew, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
        cams.append(Camera(name, K, R, -R @ centre, (w, h), dist))
    if not cams:
        raise RigImportError(f"{p}: no active <camera> elements")
    extra = {"video_resolution": scaled} if scaled else {}
    return _rig(cams, p, _meta(p, "qualisys-qca", True, units="mm -> m", **extra))


# --- EasyMocap intri.yml / extri.yml ----------------------------------------------------

def _easymocap(p: Path, up: str) -> CameraRig:
    import cv2

    folder = p.parent
    intri, extri = folder / "intri.yml", folder / "extri.yml"
    if p.name not in ("intri.yml", "extri.yml"):  # a renamed pair: take the one given as both
        intri = extri = p
    missing = [str(f) for f in (intri, extri) if not f.exists()]
    if missing:
        raise RigImportError(f"{p}: EasyMocap calibrations are two files, intri.yml and "
                             f"extri.yml side by side; missing {missing}")
    fi = cv2.FileStorage(str(intri), cv2.FILE_STORAGE_READ)
    fe = cv2.FileStorage(str(extri), cv2.FILE_STORAGE_READ) if extri != intri else fi
    try:
        names = _fs_names(fi) or _fs_names(fe)
        if not names:
            raise RigImportError(f"{intri}: no `names` list of cameras")
        z_up = up in ("auto", "z")
        cams, guessed = [], []
        for n in names:
            where = f"{p} camera {n!r}"
            K = _fs_mat(fi, f"K_{n}", where)
            dist = _fs_mat(fi, f"dist_{n}", where, optional=True)
            dist = np.zeros(5) if dist is None else dist.reshape(-1)
            Rm = _fs_mat(fe, f"Rot_{n}", where, optional=True)
            R = _rotation(Rm, where) if Rm is not None \
                else _rodrigues(_fs_mat(fe, f"R_{n}", where).reshape(-1), where)
            t = _fs_mat(fe, f"T_{n}", where).reshape(3)
            H, W = (_fs_mat(fi, f"{k}_{n}", where, optional=True) for k in ("H", "W"))
            if H is None or W is None:  # older files: no size; the principal point's double
                size = (int(round(2 * K[0, 2])), int(round(2 * K[1, 2])))
                guessed.append(n)
            else:
                size = (int(W.reshape(-1)[0]), int(H.reshape(-1)[0]))
            R, t = _world(R, t, z_up)
            cams.append(Camera(str(n), K, R, t, size, _dist5(dist, where)))
    finally:
        fi.release()
        if fe is not fi:
            fe.release()
    extra = {"size_guessed": guessed} if guessed else {}
    return _rig(cams, p, _meta(p, "easymocap-yml", z_up, **extra))


def _fs_names(fs: Any) -> list[str]:
    node = fs.getNode("names")
    if node.empty():
        return []
    return [str(node.at(i).string()) for i in range(node.size())]


def _fs_mat(fs: Any, key: str, where: str, optional: bool = False) -> np.ndarray | None:
    node = fs.getNode(key)
    m = None
    if node.isReal() or node.isInt():
        m = np.array([[node.real()]])
    elif node.isMap():
        m = node.mat()
    if m is None:
        if optional:
            return None
        raise RigImportError(f"{where}: no {key}")
    return np.asarray(m, float)
