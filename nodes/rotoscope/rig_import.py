"""Camera calibrations from other systems -> a calibrated `CameraRig`.

`read_rig(path)` reads, by the file's content (not its name):
- rotograph's own rig JSON (`{"format": "rotograph.rig", ...}`, see `rig.py`);
- multical's calibration.json (below): `cameras` (K, dist, image_size) and `camera_poses`
  (world -> camera R, T, or `<camera>_to_<master>`), the master camera's world;
- the OpenCV TOML that Pose2Sim, Sports2D and Anipose write: one table per camera with
  `name`, `size` [w, h], `matrix` K, `distortions` (k1 k2 p1 p2 [k3]), `rotation`
  (Rodrigues vector) and `translation` (metres), world -> camera; `fisheye = true` is a
  `cv2.fisheye` lens (k1..k4); Caliscope's `[cameras.<id>]` tables the same, its
  `ignore = true` and uncalibrated cameras skipped;
- OpenCV's stereo layout (`cv2.stereoCalibrate`'s results in FileStorage YAML/XML, as
  OpenCV's stereo_calib sample writes intrinsics.yml + extrinsics.yml): `M1`/`K1`,
  `D1`, `M2`/`K2`, `D2`, `R`, `T` = the right camera's pose in the left camera's frame;
- Qualisys `.qca.txt` (XML): per camera `transform` (position in mm and a rotation
  whose rows are the camera's axes in Qualisys' camera frame: x right, y up, z back),
  `intrinsic` in 1/64 sub-pixels of the sensor, `fov_video` (the image's window on the
  sensor), scaled from 1080p when a video camera's `video_resolution` is lower ("540p");
- EasyMocap `intri.yml` / `extri.yml` (OpenCV FileStorage YAML; either file, the other
  one beside it): `names`, `K_<cam>`, `dist_<cam>`, `R_<cam>` (Rodrigues) or
  `Rot_<cam>`, `T_<cam>` (metres), world -> camera;
- OptiTrack Motive `.mcal` (UTF-16 XML, below): per `<Camera>` the
  `IntrinsicStandardCameraModel` (OpenCV's model) and `Extrinsic` (centre in metres,
  `OrientMatrix0..8`);
- Kalibr's `camchain.yaml` / `camchain-imucam.yaml` (below): per `camN` `intrinsics`
  [fu fv pu pv], `resolution`, `distortion_coeffs` (radtan = OpenCV's k1 k2 p1 p2,
  equidistant = cv2.fisheye's k1..k4), `T_cn_cnm1` (camera n-1 -> camera n, metres);
  the world is cam0's, levelled as `anchored_world` levels it;
- JARVIS-MoCap's per-camera FileStorage YAMLs (below): `intrinsicMatrix` (K transposed),
  `distortionCoefficients`, `R`, `T` in MATLAB's row-vector convention, millimetres; the
  world is the primary camera's, levelled as `anchored_world` levels it;
- Vicon `.xcp` (XML, below): per `<Camera>` its first `<KeyFrame>`: `POSITION`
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
import re
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph.fileio import UnreadableFile, read_bounded
from nodegraph.params import short_repr
from nodes.anim.camera import (
    SIZE_FITS,  # noqa: F401 (re-exported: the node's choices)
    Camera,
)
from nodes.anim.rig import RIG_FORMAT, CameraRig, rig_from_dict
from nodes.anim.units import METRIC

from .rig_units import (
    STAGE,
    STEREO,
    UnitRule,
    camera_spread,
    guess_unit,
)

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
UPS = ("auto", "z", "y")
UNITS = {"auto": 0.0, **METRIC}  # metres per file unit; auto: decided from the file
# the lens model where the file does not say it (a 4-coefficient FileStorage distortion is
# cv2.fisheye's k1..k4 or the pinhole's k1 k2 p1 p2: only the user knows)
LENSES = ("auto", "pinhole", "fisheye")
QUALISYS_SUBPIXELS = 64.0  # qca intrinsics are in 1/64 sensor pixels


MAX_CALIBRATION_BYTES = 64 * 2**20


class RigImportError(ValueError):
    """A calibration file that cannot be read; the message names the file and place."""


def read_rig(path: str | Path, up: str = "auto", unit: str = "auto",
             lens: str = "auto") -> CameraRig:
    """Any supported calibration file -> a calibrated rig in rotograph's world (+Y up, m).
    `unit`: the length unit of a TOML or EasyMocap file (see the module doc); `lens`: the
    lens model of cameras whose file does not say it (`LENSES`)."""
    if up not in UPS:
        raise RigImportError(f"up must be one of {UPS}, got {up!r}")
    if unit not in UNITS:
        raise RigImportError(f"unit must be one of {tuple(UNITS)}, got {unit!r}")
    if lens not in LENSES:
        raise RigImportError(f"lens must be one of {LENSES}, got {lens!r}")
    rig, rule = _read_any(Path(path), up, lens)
    if rule is not None:
        return _in_metres(rig, unit, rule)
    if unit != "auto":
        raise RigImportError(f"{path}: unit {unit!r} is for TOML and EasyMocap calibrations, "
                             f"whose files do not say; a {rig.imported.get('format')} file's "
                             f"lengths are {rig.imported.get('units', 'm')} by its format "
                             "(leave unit at auto)")
    return rig


def _in_metres(rig: CameraRig, unit: str, rule: UnitRule = STAGE) -> CameraRig:
    """A TOML / EasyMocap rig with its translations turned from the file's unit into
    metres (`unit` auto: the file's word, else `rig_units.guess_unit`)."""
    said = rig.imported.get("unit_in_file")
    doubt = None
    if unit == "auto" and said is not None:  # a compact rig's spread would say metres
        unit, how = said
    elif unit == "auto":
        unit, how, doubt = guess_unit(rig.cameras, rule)
    else:
        how = "given"
    k = UNITS[unit]
    meta = {**{k: v for k, v in rig.imported.items() if k != "unit_in_file"},
            "units": f"{unit} -> m" if unit != "m" else "m", "unit_read": how}
    if doubt is not None:
        meta["unit_doubt"] = doubt
    if k == 1.0:
        return replace(rig, imported=meta)
    cams = tuple(replace(c, t=c.t * k) for c in rig.cameras)
    return replace(rig, cameras=cams, focal_point=rig.focal_point * k, imported=meta)


def _read_any(p: Path, up: str, lens: str = "auto") -> tuple[CameraRig, UnitRule | None]:
    """The rig as the file has it, and for a file whose lengths are in no stated unit
    (TOML, FileStorage) how auto tells millimetres (None: the format states its unit)."""
    try:
        raw = read_bounded(p, MAX_CALIBRATION_BYTES, "calibration")
    except UnreadableFile as exc:
        raise RigImportError(str(exc)) from None
    except OSError as exc:
        raise RigImportError(f"cannot read calibration {p}: {exc.strerror or exc}") from None
    if raw[:1] == b"\x80" and raw[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
        raise RigImportError(
            f"{p}: a Python pickle (as OpenCap's cameraIntrinsicsExtrinsics.pickle and "
            "DeepLabCut 3D's stereo_params.pickle are): rotograph never loads pickles (they "
            "run code when read); write the cameras out in a format it reads, such as "
            "Pose2Sim / Anipose TOML (name, size, matrix, distortions, rotation, "
            "translation per camera)")
    # Motive writes its .mcal XML as UTF-16 (with a byte-order mark)
    utf16 = raw[:2] in (b"\xff\xfe", b"\xfe\xff")
    text = raw.decode("utf-16" if utf16 else "utf-8", errors="replace").lstrip("\ufeff")
    head = text.lstrip()[:4096]
    if head.startswith("<") and ("<calibrationProfile" in head or "OrientMatrix0" in text):
        return _optitrack_mcal(p, text), None
    if head.startswith("{"):
        return _json_rig(p, text, up)
    if head.startswith("<") and "<calibration" in head:
        return _qualisys(p, text), None
    if head.startswith("<") and ("<Cameras" in head or "<Camera " in head):
        return read_xcp(p, text), None
    if is_kalibr(text):
        return _kalibr(p, text, up, lens), None
    if head.startswith("%YAML") or "<opencv_storage" in head[:512] or "K_" in head \
            or "R_" in head or "names" in head[:200]:
        return _filestorage(p, up, lens)
    if head.startswith("[") or "matrix" in text:
        return _opencv_toml(p, text, up, lens), STAGE
    raise RigImportError(f"{p}: not a calibration rotograph reads (rotograph.rig JSON, "
                         "OpenCV/Pose2Sim TOML, Qualisys .qca.txt, EasyMocap intri/extri.yml, "
                         "OpenCV stereo .yml, Kalibr camchain.yaml, multical calibration.json, "
                         "JARVIS per-camera .yaml, "
                         "Vicon .xcp, OptiTrack .mcal)")


def _world(R: np.ndarray, t: np.ndarray, z_up: bool) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera (R, t) in the file's world -> the same camera in rotograph's world.
    X_y = M X_z, so x_cam = R X_z + t = (R M^T) X_y + t."""
    return (R @ Z_UP_TO_Y_UP.T, t) if z_up else (R, t)


def _meta(p: Path, fmt: str, z_up: bool, **extra: Any) -> dict[str, Any]:
    return {"source": str(p), "format": fmt, "world": "Z-up -> Y-up" if z_up else "as in file",
            "world_rotation": (Z_UP_TO_Y_UP if z_up else np.eye(3)).tolist(), **extra}


def _off_centre(K: np.ndarray, w: float, h: float) -> float:
    """How far the principal point lies from the picture's middle, as a share of its side
    (the larger of the two axes')."""
    return max(abs(K[0, 2] / w - 0.5), abs(K[1, 2] / h - 0.5))


SWAPPED_OFF, CENTRED = 0.25, 0.1  # principal point off-centre shares: see `_unswapped`


def _unswapped(cams: list[Camera], meta: dict[str, Any]) -> list[Camera]:
    """The cameras with an image size written as (height, width) turned back: one whose
    principal point lies more than SWAPPED_OFF of the picture off its middle as written and
    within CENTRED of it swapped (a script writing numpy's `image.shape[:2]`, which is
    height first, for OpenCV's width-first size). Listed in `import.size_swapped`, with the
    size as written, for camera_rig to warn."""
    guessed = set(meta.get("size_guessed") or ())
    out, swapped = [], {}
    for c in cams:
        w, h = c.size
        if c.name not in guessed and w != h and _off_centre(c.K, w, h) > SWAPPED_OFF \
                and _off_centre(c.K, h, w) < CENTRED:
            swapped[c.name] = [w, h]
            c = replace(c, size=(h, w))
        out.append(c)
    if swapped:
        meta["size_swapped"] = swapped
    return out


def size_swapped_note(file: str, rig: CameraRig) -> str:
    """What camera_rig says of the sizes `_unswapped` turned back."""
    said = rig.imported.get("size_swapped") or {}
    shown = ", ".join(f"{n!r} {w}x{h} -> {h}x{w}" for n, (w, h) in list(said.items())[:4])
    more = f" and {len(said) - 4} more" if len(said) > 4 else ""
    return (f"{file}: image size read as height x width for {shown}{more}: as written, the "
            "principal point lies at the picture's edge, swapped at its middle (a size "
            "written as an image's shape, height first); read width first (fix the file "
            "if the footage is of the size as written)")


def _rig(cams: list[Camera], p: Path, meta: dict[str, Any]) -> CameraRig:
    if len(cams) < 2:
        raise RigImportError(f"{p}: a rig needs at least two cameras, the file has {len(cams)}")
    from .rig_checks import camera_problems

    problems = [msg for c in cams for msg in camera_problems(c)]
    if problems:
        raise RigImportError(f"{p}: " + "; ".join(problems))
    cams = _unswapped(cams, meta)
    try:
        return CameraRig("calibrated", tuple(cams), imported=meta)
    except ValueError as exc:
        raise RigImportError(f"{p}: {exc}") from None


def _matrix(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(value, float)
        if (a.size != int(np.prod(shape)) and -1 not in shape) or a.size == 0 \
                or not np.isfinite(a).all():
            raise ValueError
        return a.reshape(shape)
    except (TypeError, ValueError):
        want = "" if -1 in shape else f"{'x'.join(map(str, shape))} "
        raise RigImportError(f"{where}: expected {want}finite numbers, got "
                             f"{short_repr(value, 80)}") from None


def _rotation(R: np.ndarray, where: str) -> np.ndarray:
    if not np.isfinite(R).all():  # NaN reaches the SVD below as a raw LinAlgError
        raise RigImportError(f"{where}: the rotation has values that are not finite numbers "
                             f"({np.array2string(np.asarray(R), precision=4)})")
    if abs(np.linalg.det(R) - 1.0) > 1e-3 or np.abs(R @ R.T - np.eye(3)).max() > 1e-3:
        raise RigImportError(f"{where}: not a rotation matrix (det {np.linalg.det(R):.4f})")
    u, _, vt = np.linalg.svd(R)  # re-orthonormalise the printed digits
    return u @ vt


def _rodrigues(v: Any, where: str) -> np.ndarray:
    import cv2

    if v is None:
        raise RigImportError(f"{where}: missing (a Rodrigues vector or a 3x3 matrix, "
                             "world -> camera)")
    a = np.asarray(_matrix(v, (-1,), where), float)
    if a.size == 9:
        return _rotation(a.reshape(3, 3), where)
    a = _matrix(a, (3,), where)
    turn = float(np.linalg.norm(a))
    if turn > 2 * np.pi:  # no calibration writes a turn past a whole one
        raise RigImportError(
            f"{where}: {short_repr(a.tolist(), 60)} turns by {turn:.4g} rad "
            f"({np.degrees(turn):.4g} deg) as a Rodrigues vector (axis x angle in radians, "
            "at most pi as calibrations write it): these look like Euler angles in "
            "degrees. Give the rotation as a Rodrigues vector or a 3x3 world -> camera "
            "matrix (e.g. scipy's Rotation.from_euler(order, angles, degrees=True)"
            ".as_rotvec())")
    return cv2.Rodrigues(a)[0]


# --- rotograph JSON ------------------------------------------------------------------

def _json_rig(p: Path, text: str, up: str) -> tuple[CameraRig, UnitRule | None]:
    """rotograph's rig JSON, or multical's calibration.json (`cameras` + `camera_poses`)."""
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise RigImportError(f"{p}: not valid JSON: {exc}") from None
    if not isinstance(d, dict):
        raise RigImportError(f"{p}: a JSON calibration is an object, got {type(d).__name__}")
    if d.get("format") is None and isinstance(d.get("cameras"), dict) \
            and isinstance(d.get("camera_poses"), dict):
        return _multical(p, d, up), STAGE
    if d.get("format") != RIG_FORMAT:
        keys = ", ".join(list(d)[:12])
        raise RigImportError(
            f"{p}: format is {d.get('format')!r}, expected {RIG_FORMAT!r} (the JSON holds: "
            f"{keys or 'nothing'}); rotograph reads its own rig JSON and multical's "
            "calibration.json (cameras + camera_poses)")
    try:
        return rig_from_dict(d), None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise RigImportError(f"{p}: {exc}") from None


# --- multical calibration.json ----------------------------------------------------------
# What multical (github.com/oliver-batchelor/multical, io/export_calib.py) writes:
# `cameras` {name: {model (standard | rational | thin_prism | tilted: OpenCV's 5, 8, 12,
# 14 coefficients), image_size [w, h], K, dist}} and `camera_poses`: per camera its
# world -> camera pose {R, T} (what its Calibration.projected applies to board points
# before projecting), keyed by the camera's name, or `<camera>_to_<master>` for the
# master camera's frame as world (export_relative; the master itself keyed by its name,
# R = I). multical's own import composes the graph the same way. Lengths are the board's
# unit (its boards.yaml: metres as a rule): `unit` decides as for TOML. The world is the
# master's (a camera at the origin), turned upright as `anchored_world` turns it.

def _multical(p: Path, d: dict, up: str) -> CameraRig:
    if up == "z":
        raise RigImportError(f"{p}: a multical calibration's world is its master camera's, "
                             "not a Z-up floor; leave up at auto (levelled by the cameras) "
                             "or y (the master's axes)")
    cams_in, poses_in = d["cameras"], d["camera_poses"]
    absolute: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    relative: list[tuple[str, str, np.ndarray, np.ndarray]] = []
    for key, pose in poses_in.items():
        where = f"{p} camera_poses {key!r}"
        if not isinstance(pose, dict):
            raise RigImportError(f"{where}: expected {{R, T}}, got {short_repr(pose, 60)}")
        R = _rotation(_matrix(pose.get("R"), (3, 3), f"{where} R"), where)
        T = _matrix(pose.get("T"), (3,), f"{where} T")
        if key in cams_in:
            absolute[key] = (R, T)
        elif "_to_" in key:
            src, dst = key.rsplit("_to_", 1)
            relative.append((src, dst, R, T))
        else:
            raise RigImportError(f"{where}: names no camera of `cameras` "
                                 f"({', '.join(cams_in)}) and is no '<camera>_to_<camera>'")
    # x_src = R x_dst + T: a camera posed in a posed camera's frame (the master's: R = I)
    changed = True
    while changed:
        changed = False
        for src, dst, R, T in relative:
            if src not in absolute and dst in absolute:
                Rd, Td = absolute[dst]
                absolute[src] = (R @ Rd, R @ Td + T)
                changed = True
    cams, skipped = [], []
    for name, c in cams_in.items():
        where = f"{p} cameras {name!r}"
        if name not in absolute:
            skipped.append(name)  # multical leaves out the poses it could not fit
            continue
        if not isinstance(c, dict):
            raise RigImportError(f"{where}: expected {{K, dist, image_size}}")
        K = _matrix(c.get("K"), (3, 3), f"{where} K")
        dist = _matrix(c.get("dist", [0.0] * 5), (-1,), f"{where} dist")
        w, h = _matrix(c.get("image_size"), (2,), f"{where} image_size")
        R, T = absolute[name]
        cams.append(Camera(str(name), K, R, T, (int(round(w)), int(round(h))),
                           _dist5(dist, where)))
    if not cams:
        raise RigImportError(f"{p}: no camera of `cameras` has a pose in `camera_poses`")
    extra = {"skipped_cameras": skipped} if skipped else {}
    # the master: R = I, T = 0 (to print precision: multical divides it by itself)
    master = next((c for c in cams if np.allclose(c.R, np.eye(3), atol=1e-9)
                   and np.allclose(c.t, 0.0, atol=1e-9)), None)
    if master is None or up == "y":
        return _rig(cams, p, _meta(p, "multical-json", False, **extra))
    cams, M, how = anchored_world(cams, master)
    meta = _meta(p, "multical-json", False, **extra)
    meta.update(world=f"that of its master camera {master.name!r}, {how}",
                world_rotation=M.tolist(), no_floor=True)
    return _rig(cams, p, meta)


# --- OpenCV / Pose2Sim / Sports2D / Anipose TOML -------------------------------------

def _toml_cameras(doc: dict[str, Any]) -> tuple[list[tuple[str, str, dict]], list[str]]:
    """(table shown in messages, default camera name, table) per camera table, and the
    cameras left out: Anipose / Pose2Sim put one table per camera at the top, Caliscope
    under `[cameras.<id>]` (with `ignore = true` and not yet calibrated cameras in it)."""
    tables, skipped = [], []
    nested = doc.get("cameras")
    if isinstance(nested, dict) and all(isinstance(v, dict) for v in nested.values()):
        for key, c in nested.items():
            name = f"cam_{key}"
            if c.get("ignore") is True or "matrix" not in c or "rotation" not in c:
                skipped.append(name)
            else:
                tables.append((f"cameras.{key}", name, c))
    for section, c in doc.items():
        if isinstance(c, dict) and "matrix" in c:  # not [metadata] and the like
            tables.append((section, section, c))
    return tables, skipped


def _opencv_toml(p: Path, text: str, up: str, lens: str = "auto") -> CameraRig:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RigImportError(f"{p}: not valid TOML: {exc}") from None
    cams = []
    tables, skipped = _toml_cameras(doc)
    for section, default_name, c in tables:
        where = f"{p} [{section}]"
        K = _matrix(c["matrix"], (3, 3), f"{where} matrix")
        # none, or an empty list (an ideal camera): no distortion
        dist = _matrix(c.get("distortions") or [0.0] * 4, (-1,), f"{where} distortions")
        R = _rodrigues(c.get("rotation"), f"{where} rotation")
        t = _matrix(c.get("translation"), (3,), f"{where} translation")
        if "size" not in c:
            raise RigImportError(f"{where}: no image size")
        w, h = _matrix(c["size"], (2,), f"{where} size")
        flag = c.get("fisheye")
        if flag is not None and not isinstance(flag, bool):
            raise RigImportError(f"{where}: fisheye = {flag!r}: expected true or false")
        # the file's word decides; a TOML without one is Pose2Sim's pinhole k1 k2 p1 p2
        model = _lens_model(flag, lens, dist, where, default="pinhole")
        cams.append(Camera(str(c.get("name", default_name)), K, R, t,
                           (int(round(w)), int(round(h))), _lens_dist(dist, model, where),
                           model))
    if not cams:
        raise RigImportError(f"{p}: no camera tables (with `matrix`) in this TOML"
                             + (f" (left out, ignored or not calibrated: {skipped})"
                                if skipped else ""))
    extra: dict[str, Any] = {"skipped_cameras": skipped} if skipped else {}
    said = toml_unit(doc)
    if said is not None:
        extra["unit_in_file"] = said
    anchor = world_anchor(cams) if up == "auto" else None
    if anchor is None:
        z_up = up in ("auto", "z")
        cams = [replace(c, R=_world(c.R, c.t, z_up)[0]) for c in cams]
        return _rig(cams, p, _meta(p, "opencv-toml", z_up, **extra))
    # A camera at the origin: the world is that camera's, as aniposelib's calibration and
    # FreeMoCap's (without a ground plane) leave it — not a Z-up floor.
    # Its picture's up is taken as +Y (a level camera gives an upright world).
    cams, M, how = anchored_world(cams, anchor)
    meta = _meta(p, "opencv-toml", False, **extra)
    where = "at the origin" if not np.any(anchor.t) else "near the origin, nearly unturned"
    meta.update(world=f"that of camera {anchor.name!r} ({where}), {how}",
                world_rotation=M.tolist(), no_floor=True)
    return _rig(cams, p, meta)


def toml_unit(doc: dict[str, Any]) -> tuple[str, str] | None:
    """(unit, how) when a TOML calibration's metadata says its length unit: FreeMoCap
    gives its charuco board's square in mm (`[metadata] charuco_square_size`, or
    `[metadata.board] square_length_mm` since 2.0), the unit of its translations. Its
    webcams on a desk are framed unlike an actor on a stage, which `auto` judges by."""
    meta = doc.get("metadata")
    board = meta.get("board") if isinstance(meta, dict) else None
    if isinstance(board, dict) and "square_length_mm" in board:
        return "mm", "the file's [metadata.board] square_length_mm (FreeMoCap)"
    if isinstance(meta, dict) and "charuco_square_size" in meta:
        return "mm", "the file's [metadata] charuco_square_size, in mm (FreeMoCap)"
    return None


ANCHOR_TURN_DEG = 10.0  # a Z-up camera this close to R = I would film the ceiling
ANCHOR_NEAR = 0.1  # of the cameras' spread


def world_anchor(cams: list[Camera]) -> Camera | None:
    """The camera whose frame is the file's world, if one is: translation 0 (FreeMoCap),
    or — as aniposelib's bundle adjustment leaves its first camera, which it starts at
    R = I, t = 0 and then moves with the others (real Anipose files: 0.3–1.2°, 30–80 mm
    off in a rig metres wide) — a camera turned under 10° from the world's axes and
    standing within a tenth of the rig's spread of the origin. Read as Z-up, such a camera
    would look straight up: no stage films its ceiling."""
    exact = next((c for c in cams if not np.any(c.t)), None)
    if exact is not None or len(cams) < 2:
        return exact
    spread = camera_spread(cams)
    for c in cams:
        turn = np.degrees(np.arccos(np.clip((np.trace(c.R) - 1) / 2, -1.0, 1.0)))
        if turn < ANCHOR_TURN_DEG and np.linalg.norm(c.center) < ANCHOR_NEAR * spread:
            return c
    return None


def _lens_model(flag: bool | None, lens: str, dist: np.ndarray, where: str,
                default: str | None) -> str:
    """The camera's lens model: the file's flag if it has one (a `lens` param that says
    otherwise is refused), else the `lens` param, else `default`; None as the default
    refuses 4 coefficients, which are either model's."""
    said = None if flag is None else ("fisheye" if flag else "pinhole")
    if said and lens != "auto" and lens != said:
        raise RigImportError(f"{where}: the file says the lens is {said}, the camera_rig's "
                             f"lens says {lens}; set lens to auto")
    model = said or (lens if lens != "auto" else default)
    if model is None:
        if dist.size != 4:
            return "pinhole"  # cv2.calibrateCamera / stereoCalibrate write 5 or more
        raise RigImportError(
            f"{where}: 4 distortion coefficients, which are cv2.fisheye's k1..k4 (what "
            "cv2.fisheye.calibrate / stereoCalibrate write) or the pinhole's k1 k2 p1 p2; the "
            "file does not say which: set the camera_rig's lens to fisheye or pinhole")
    return model


def _lens_dist(dist: np.ndarray, model: str, where: str) -> np.ndarray:
    if model == "fisheye":
        if dist.size != 4 or not np.isfinite(dist).all():
            raise RigImportError(f"{where}: a fisheye lens (cv2.fisheye) needs 4 distortion "
                                 f"coefficients k1..k4, got {dist.size}")
        return dist
    return _dist5(dist, where)


def _dist5(dist: np.ndarray, where: str) -> np.ndarray:
    """OpenCV's coefficients, at least 5. One or two are radial only (k1, k1 k2: COLMAP's
    and others' radial models), first in every convention; three could be k1 k2 k3 or
    k1 k2 p1, so they are refused naming both."""
    if not np.isfinite(dist).all():
        raise RigImportError(f"{where}: distortion coefficients that are not finite numbers "
                             f"({short_repr(dist.tolist(), 80)})")
    if dist.size == 3:
        raise RigImportError(f"{where}: 3 distortion coefficients are k1 k2 k3 (radial only) "
                             "or k1 k2 p1: write them as OpenCV's 5, k1 k2 p1 p2 k3 (e.g. "
                             "[k1, k2, 0, 0, k3] for a radial-only model)")
    if dist.size not in (1, 2, 4, 5, 8, 12, 14):
        raise RigImportError(f"{where}: distortion needs OpenCV's 4, 5, 8, 12 or 14 "
                             f"coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]]), "
                             f"or radial k1 [k2]; got {dist.size}")
    return np.concatenate([dist, np.zeros(5 - dist.size)]) if dist.size < 5 else dist


# --- Qualisys .qca.txt ----------------------------------------------------------------

def _qualisys(p: Path, text: str) -> CameraRig:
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

def _filestorage(p: Path, up: str, lens: str) -> tuple[CameraRig, UnitRule]:
    """An OpenCV FileStorage calibration: OpenCV's stereo layout or EasyMocap's."""
    import cv2

    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        keys = set(fs.root().keys()) if fs.isOpened() else set()
    finally:
        fs.release()
    if "names" not in keys and keys & STEREO_KEYS:
        return _opencv_stereo(p, up, lens), STEREO
    if JARVIS_KEYS <= keys:
        return _jarvis(p, up, lens), STAGE
    # OpenCV's stereo_calib sample's extrinsics.yml (R T R1 R2 P1 P2 Q) chosen, its
    # intrinsics.yml (M1 D1 M2 D2) beside it: the pair, as when that one is chosen
    partner = p.parent / f"{_STEREO_FILES.get(p.stem, '')}{p.suffix}"
    if "names" not in keys and {"R", "T"} <= keys and p.stem in _STEREO_FILES \
            and partner.is_file():
        return _opencv_stereo(p, up, lens), STEREO
    return _easymocap(p, up, lens), STAGE


def _easymocap(p: Path, up: str, lens: str = "auto") -> CameraRig:
    import cv2

    folder = p.parent
    # intri.yml + extri.yml (or .yaml / .xml, OpenCV FileStorage's other spellings)
    intri, extri = folder / f"intri{p.suffix}", folder / f"extri{p.suffix}"
    if p.stem not in ("intri", "extri"):  # a renamed pair: take the one given as both
        intri = extri = p
    missing = [str(f) for f in (intri, extri) if not f.exists()]
    if missing:
        raise RigImportError(f"{p}: EasyMocap calibrations are two files, intri.yml and "
                             f"extri.yml side by side; missing {missing}")
    fi = cv2.FileStorage(str(intri), cv2.FILE_STORAGE_READ)
    fe = cv2.FileStorage(str(extri), cv2.FILE_STORAGE_READ) if extri != intri else fi
    try:
        names, skipped = _easymocap_names(_fs_names(fi), _fs_names(fe) if fe is not fi
                                          else None, intri, extri)
        if not names:
            keys = fi.root().keys() if fi.isOpened() else []
            shown = ", ".join(keys[:12]) + (" …" if len(keys) > 12 else "")
            raise RigImportError(
                f"{intri}: an OpenCV FileStorage file without the `names` list of "
                f"EasyMocap's layout (it holds: {shown or 'nothing readable'}); rotograph "
                "reads EasyMocap's intri/extri files (names, K_<cam>, dist_<cam>, R_<cam> or "
                "Rot_<cam>, T_<cam>) and OpenCV's stereo layout (M1 D1 M2 D2 R T) — write "
                "the cameras in one of those layouts or as Pose2Sim TOML")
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
            model = _lens_model(None, lens, dist, where, default=None)
            cams.append(Camera(str(n), K, R, t, size, _lens_dist(dist, model, where), model))
    finally:
        fi.release()
        if fe is not fi:
            fe.release()
    extra = {"size_guessed": guessed} if guessed else {}
    if skipped:
        extra["skipped_cameras"] = skipped
    return _rig(cams, p, _meta(p, "easymocap-yml", z_up, **extra))


def _easymocap_names(intri: list[str], extri: list[str] | None, fi: Path, fe: Path
                     ) -> tuple[list[str], list[str]]:
    """The cameras both files hold (intri.yml's order) and why the others are left out.
    EasyMocap calibrates the intrinsics of every camera it has boards for and the
    extrinsics of the ones posed together: a real shoot's intri.yml listed 32 cameras, its
    extri.yml 11 of them (both sorted as strings, "1", "10", …)."""
    if extri is None or not intri or not extri:
        return intri or (extri or []), []
    both = [n for n in intri if n in set(extri)]
    if not both:
        raise RigImportError(f"{fi} and {fe} share no camera: intrinsics for {intri}, "
                             f"extrinsics for {extri}")
    return both, [n for n in intri + extri if n not in both]


# --- JARVIS (one OpenCV FileStorage YAML per camera) -----------------------------------
# JARVIS-MoCap's AcquisitionTool writes each camera's calibration as <camera>.yaml:
# `intrinsicMatrix`, `distortionCoefficients` (k1 k2 p1 p2 k3), `R`, `T` (millimetres, the
# board's unit). They are in MATLAB's row-vector convention, as JARVIS-HybridNet's own
# reprojection reads them (jarvis/utils/reprojection.py: a point row [X 1] times
# [R; T] times intrinsicMatrix): intrinsicMatrix is K transposed (cx, cy in its last row)
# and x_cam = R^T X + T, so OpenCV's R is the file's transposed. A file whose
# intrinsicMatrix is laid out as OpenCV's K (cx, cy in the last column) is read as
# OpenCV's (R, T as written). No image size is stored: twice the principal point is
# taken, listed in `import.size_guessed` (`camera_rig`'s image_fit and the footage's size
# then decide, as for an OpenCV stereo file). The world is the primary camera's (R = I,
# T = 0), turned upright as a camera-anchored TOML's; the cameras are the folder's files
# of this layout, named by file stem.

JARVIS_KEYS = {"intrinsicMatrix", "R", "T"}


def _jarvis(p: Path, up: str, lens: str) -> CameraRig:
    import cv2

    files = sorted(f for f in p.parent.iterdir()
                   if f.suffix.lower() == p.suffix.lower() and f.is_file())
    cams, guessed, layouts, others = [], [], set(), []
    for f in files:
        fs = cv2.FileStorage(str(f), cv2.FILE_STORAGE_READ)
        try:
            if not fs.isOpened() or not JARVIS_KEYS <= set(fs.root().keys()):
                others.append(f.name)
                continue
            where = f"{f} (JARVIS camera {f.stem!r})"
            Km = _matrix(_fs_mat(fs, "intrinsicMatrix", where), (3, 3),
                         f"{where} intrinsicMatrix")
            dist = _fs_mat(fs, "distortionCoefficients", where, optional=True)
            dist = np.zeros(5) if dist is None else dist.reshape(-1)
            Rm = _matrix(_fs_mat(fs, "R", where), (3, 3), f"{where} R")
            T = _matrix(_fs_mat(fs, "T", where), (3,), f"{where} T")
        finally:
            fs.release()
        matlab = np.allclose(Km[:2, 2], 0.0) and np.any(Km[2, :2])
        opencv = np.allclose(Km[2, :2], 0.0) and np.isclose(Km[2, 2], 1.0)
        if not (matlab or opencv):
            raise RigImportError(f"{where}: intrinsicMatrix is neither K transposed "
                                 "(MATLAB's, JARVIS') nor K (OpenCV's): "
                                 f"{np.array2string(Km, precision=3)}")
        layouts.add("matlab" if matlab else "opencv")
        K, R = (Km.T, _rotation(Rm.T, f"{where} R")) if matlab \
            else (Km, _rotation(Rm, f"{where} R"))
        size = (int(round(2 * K[0, 2])), int(round(2 * K[1, 2])))
        guessed.append(f.stem)
        model = _lens_model(None, lens, dist, where, default=None)
        cams.append(Camera(f.stem, K, R, T, size, _lens_dist(dist, model, where), model))
    if len(layouts) > 1:
        raise RigImportError(f"{p.parent}: the JARVIS files mix K and K-transposed "
                             "intrinsicMatrix layouts: write them all by one tool")
    extra: dict[str, Any] = {"size_guessed": guessed, "files": [f"{c.name}{p.suffix}"
                                                                for c in cams]}
    if others:
        extra["other_files"] = others
    anchor = world_anchor(cams) if up == "auto" else None
    if anchor is None:
        z_up = up == "z"
        cams = [replace(c, R=_world(c.R, c.t, z_up)[0]) for c in cams]
        meta = _meta(p, "jarvis-yaml", z_up, **extra)
        if up == "auto":
            meta.update(world="as in file (no camera at its origin: set up to z for a Z-up "
                              "floor)", no_floor=True)
        return _rig(cams, p, meta)
    cams, M, how = anchored_world(cams, anchor)
    meta = _meta(p, "jarvis-yaml", False, **extra)
    meta.update(world=f"that of camera {anchor.name!r} (the primary camera), {how}",
                world_rotation=M.tolist(), no_floor=True)
    return _rig(cams, p, meta)


# --- OpenCV stereo (cv2.stereoCalibrate's results in FileStorage) ----------------------
# OpenCV's stereo_calib sample writes intrinsics.yml (M1 D1 M2 D2) and extrinsics.yml (R T
# R1 R2 P1 P2 Q); other tools write K1/K2 and put all in one file. R, T take a point from
# the first camera's frame to the second's. No image size is stored unless a tool adds one
# (`image_size`/`imageSize`/`size`, or `image_width` + `image_height`); else it is taken
# as twice the principal point and listed. The world is the first camera's, turned so its
# picture's up is +Y (x, y, z) -> (x, -y, -z): a level first camera gives an upright world.

STEREO_KEYS = {"M1", "M2", "K1", "K2", "D1", "D2"}
STEREO_NAMES = ("left", "right")
CAMERA_TO_Y_UP = np.diag([1.0, -1.0, -1.0])
_STEREO_FILES = {"intrinsics": "extrinsics", "extrinsics": "intrinsics"}


LEVEL_MIN_CAMERAS = 3  # a stereo pair shares its tilt: its mean is no better than one


def anchored_world(cams: list[Camera], anchor: Camera
                   ) -> tuple[list[Camera], np.ndarray, str]:
    """The cameras in the world of `anchor` (a camera at the origin: a stereo pair's first,
    aniposelib's, FreeMoCap's and Kalibr's reference), turned upright, and that turn
    (world -> rotograph's world). Up (+Y) is the cameras' mean picture up when three or
    more agree on one — cameras round an actor each tilt down toward it and roll a little,
    which their mean levels out (the Pose2Sim demo's phones: 8.6 deg from the floor's
    normal, where cam01's own picture up is 29 deg off) — else the anchor's picture up
    ((x, y, z) -> (x, -y, -z) in its frame); the anchor looks along -Z. The third value
    says which up was taken."""
    up, how = -anchor.R[1], "its picture up as +Y"
    if len(cams) >= LEVEL_MIN_CAMERAS:
        mean = np.mean([-c.R[1] for c in cams], axis=0)
        back = -anchor.R[2] - (-anchor.R[2] @ mean) * mean / (mean @ mean)
        # agreeing ups (as detect_pose.cameras_up asks), the anchor not looking along them
        if np.linalg.norm(mean) > 0.5 and np.linalg.norm(back) > 0.1:
            up = mean / np.linalg.norm(mean)
            how = f"levelled: the {len(cams)} cameras' mean picture up as +Y"
    back = -anchor.R[2] - (-anchor.R[2] @ up) * up
    back /= np.linalg.norm(back)
    M = np.stack([np.cross(up, back), up, back])
    return [replace(c, R=c.R @ M.T) for c in cams], M, how


def _opencv_stereo(p: Path, up: str, lens: str) -> CameraRig:
    import cv2

    if up == "z":
        raise RigImportError(f"{p}: a stereo calibration's world is its first camera's, not "
                             "a Z-up floor; leave up at auto (the first camera's picture up "
                             "is +Y) or y (its axes as they are)")
    files = [p]
    other = _STEREO_FILES.get(p.stem)
    if other and (p.parent / f"{other}{p.suffix}").exists():
        files.append(p.parent / f"{other}{p.suffix}")
    stores = [cv2.FileStorage(str(f), cv2.FILE_STORAGE_READ) for f in files]

    def get(key: str, optional: bool = False) -> np.ndarray | None:
        for fs in stores:
            m = _fs_mat(fs, key, str(p), optional=True)
            if m is not None:
                return m
        if optional:
            return None
        shown = ", ".join(str(f) for f in files)
        raise RigImportError(f"{shown}: OpenCV's stereo layout needs {key} (the cameras' "
                             "M1/K1 D1 M2/K2 D2 and the pair's R T)")

    try:
        Ks = [_first(get(f"M{i}", True), get(f"K{i}", True)) for i in (1, 2)]
        for i, K in enumerate(Ks):
            if K is None:
                get(f"M{i + 1} (or K{i + 1})")  # refused, naming the key
        dists = [get(f"D{i}").reshape(-1) for i in (1, 2)]
        R12 = get("R")
        R12 = _rotation(R12, f"{p} R") if R12.size == 9 \
            else _rodrigues(R12.reshape(-1), f"{p} R")
        T12 = get("T").reshape(-1)
        if T12.size != 3:
            raise RigImportError(f"{p}: T has {T12.size} values, a translation has 3")
        sizes, guessed = [], []
        for i, K in enumerate(Ks):
            size = _stereo_size(get, i + 1)
            if size is None:
                size = (int(round(2 * K[0, 2])), int(round(2 * K[1, 2])))
                guessed.append(STEREO_NAMES[i])
            sizes.append(size)
        flag = get("fisheye", True)
        flag = None if flag is None else bool(flag.reshape(-1)[0])
    finally:
        for fs in stores:
            fs.release()
    poses = [(np.eye(3), np.zeros(3)), (R12, T12)]
    cams = []
    for i, (K, dist, size, (R, t)) in enumerate(zip(Ks, dists, sizes, poses, strict=True)):
        where = f"{p} camera {STEREO_NAMES[i]!r} (M{i + 1}/K{i + 1}, D{i + 1})"
        K = _matrix(K, (3, 3), f"{where} M{i + 1}")
        model = _lens_model(flag, lens, dist, where, default=None)
        cams.append(Camera(STEREO_NAMES[i], K, R, t, size, _lens_dist(dist, model, where),
                           model))
    turn = np.eye(3)
    if up == "auto":
        cams, turn, _ = anchored_world(cams, cams[0])  # two cameras: the first's up
    meta = _meta(p, "opencv-stereo", False, files=[str(f) for f in files])
    meta.update(world="the first camera's, its picture up as +Y" if up == "auto"
                else "the first camera's axes (+Y down)", world_rotation=turn.tolist(),
                no_floor=True)
    if guessed:
        meta["size_guessed"] = guessed
    return _rig(cams, p, meta)


def _first(*values: np.ndarray | None) -> np.ndarray | None:
    return next((v for v in values if v is not None), None)


def _stereo_size(get: Any, i: int) -> tuple[int, int] | None:
    for key in (f"image_size{i}", f"imageSize{i}", "image_size", "imageSize", "size"):
        m = get(key, True)
        if m is not None and m.size == 2:
            return int(m.reshape(-1)[0]), int(m.reshape(-1)[1])
    w, h = get("image_width", True), get("image_height", True)
    if w is not None and h is not None:
        return int(w.reshape(-1)[0]), int(h.reshape(-1)[0])
    return None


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
    elif node.isSeq() and node.size() and all(node.at(i).isReal() or node.at(i).isInt()
                                              for i in range(node.size())):
        m = np.array([[node.at(i).real() for i in range(node.size())]])
    if m is None:
        if optional:
            return None
        raise RigImportError(f"{where}: no {key}")
    return np.asarray(m, float)


# --- Kalibr camchain.yaml ---------------------------------------------------------------
# What `kalibr_calibrate_cameras` writes (and `kalibr_calibrate_imu_camera`'s
# camchain-imucam.yaml, the same with T_cam_imu added): plain YAML, one mapping per camera
# `cam0`, `cam1`, … with `camera_model` (pinhole | omni | ds | eucm), `intrinsics` (pinhole:
# [fu, fv, pu, pv]), `resolution` [w, h], `distortion_model` (radtan: k1 k2 r1 r2, OpenCV's
# k1 k2 p1 p2; equidistant: k1..k4, cv2.fisheye's Kannala-Brandt; none; fov: one w),
# `distortion_coeffs`, and for every camera but the first `T_cn_cnm1`: the 4x4 transform
# taking a point from camera n-1's frame to camera n's, in metres (Kalibr's targets are
# sized in metres). The world is cam0's, turned upright as `anchored_world` turns it;
# a camchain-imucam.yaml without the chain is posed through its T_cam_imu.

KALIBR_LENSES = {"radtan": "pinhole", "equidistant": "fisheye", "none": "pinhole"}


def is_kalibr(text: str) -> bool:
    return bool(re.search(r"^cam\d+\s*:", text, re.M)) and "intrinsics" in text \
        and "camera_model" in text


def _kalibr_transform(value: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    T = _matrix(value, (4, 4), where)
    return _rotation(T[:3, :3], where), T[:3, 3]


def _kalibr_camera(name: str, c: dict, lens: str, where: str) -> Camera:
    model, dmodel = c.get("camera_model", "pinhole"), c.get("distortion_model", "none")
    if model != "pinhole":
        raise RigImportError(
            f"{where}: camera_model {model!r} (Kalibr's omnidirectional / double-sphere / "
            "extended unified models) is not a lens rotograph projects; calibrate again with "
            "--models pinhole-radtan, or pinhole-equi for a fisheye")
    if dmodel not in KALIBR_LENSES:
        raise RigImportError(
            f"{where}: distortion_model {dmodel!r} is not one rotograph reads (radtan, "
            "equidistant, none); Kalibr's fov model has no OpenCV equivalent: calibrate "
            "again with --models pinhole-radtan, or pinhole-equi for a fisheye")
    said = KALIBR_LENSES[dmodel]
    if lens != "auto" and lens != said:
        raise RigImportError(f"{where}: the file says the lens is {said} ({dmodel}), the "
                             f"camera_rig's lens says {lens}; set lens to auto")
    fu, fv, pu, pv = _matrix(c.get("intrinsics"), (4,), f"{where} intrinsics")
    w, h = _matrix(c.get("resolution"), (2,), f"{where} resolution")
    dist = _matrix(c.get("distortion_coeffs") or [0.0] * 4, (-1,),
                   f"{where} distortion_coeffs")
    if dmodel == "none":
        dist = np.zeros(4)
    K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
    return Camera(name, K, np.eye(3), np.zeros(3), (int(round(w)), int(round(h))),
                  _lens_dist(dist, said, where), said)


def _kalibr(p: Path, text: str, up: str, lens: str) -> CameraRig:
    import yaml

    if up == "z":
        raise RigImportError(f"{p}: a Kalibr camera chain's world is its first camera's, not "
                             "a Z-up floor; leave up at auto (cam0's picture up is +Y) or y "
                             "(cam0's axes as they are)")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RigImportError(f"{p}: not valid YAML: {exc}") from None
    keys = sorted((k for k in (doc or {}) if re.fullmatch(r"cam\d+", str(k))),
                  key=lambda k: int(k[3:]))
    if not keys or not all(isinstance(doc[k], dict) for k in keys):
        raise RigImportError(f"{p}: no cam0, cam1, … camera mappings (Kalibr's camchain)")
    chained = all("T_cn_cnm1" in doc[k] for k in keys[1:])
    via_imu = not chained and all("T_cam_imu" in doc[k] for k in keys)
    if not chained and not via_imu:
        lacking = [k for k in keys[1:] if "T_cn_cnm1" not in doc[k]]
        raise RigImportError(f"{p}: {lacking} have no T_cn_cnm1 (their pose from the camera "
                             "before): a camchain.yaml of one camera's intrinsics poses no "
                             "rig; calibrate the cameras together")
    cams, R, t = [], np.eye(3), np.zeros(3)
    R_imu0, t_imu0 = (_kalibr_transform(doc[keys[0]]["T_cam_imu"], f"{p} cam0 T_cam_imu")
                      if via_imu else (np.eye(3), np.zeros(3)))
    for i, k in enumerate(keys):
        where = f"{p} {k}"
        cam = _kalibr_camera(k, doc[k], lens, where)
        if via_imu:  # x_n = T_n_imu T_0_imu^-1 x_0
            Rn, tn = _kalibr_transform(doc[k]["T_cam_imu"], f"{where} T_cam_imu")
            R, t = Rn @ R_imu0.T, tn - Rn @ R_imu0.T @ t_imu0
        elif i:  # x_n = T_cn_cnm1 x_(n-1)
            Rc, tc = _kalibr_transform(doc[k]["T_cn_cnm1"], f"{where} T_cn_cnm1")
            R, t = Rc @ R, Rc @ t + tc
        cams.append(replace(cam, R=R, t=t))
    turn, how = np.eye(3), "its axes (+Y down)"
    if up == "auto":
        cams, turn, how = anchored_world(cams, cams[0])
    meta = _meta(p, "kalibr-camchain", False, units="m",
                 posed="T_cam_imu (no T_cn_cnm1 chain)" if via_imu else "T_cn_cnm1 chain")
    meta.update(world=f"cam0's, {how}", world_rotation=turn.tolist(), no_floor=True)
    return _rig(cams, p, meta)


# --- Vicon .xcp -----------------------------------------------------------------------
# Vicon `.xcp` calibrations (Nexus / Shogun / CaraLive) -> a calibrated `CameraRig`.
#
# The layout read (what Vicon documents for XCP files, and what Pose2Sim's converter and
# other public readers use): an XML root holding `<Camera>` elements, each with
# `DEVICEID`, `USERID`, `DISPLAY_TYPE`, `SENSOR_SIZE` ("w h", pixels),
# `PIXEL_ASPECT_RATIO`, optionally `SKEW` and `SYSTEM`, and a `<KeyFrames>` list whose
# `<KeyFrame>` holds `POSITION` (the camera centre in the world, mm), `ORIENTATION` (a
# quaternion, x y z w: Vicon's documentation says the last value is the real part),
# `FOCAL_LENGTH` and `PRINCIPAL_POINT` (sensor pixels) and `VICON_RADIAL2`
# ("ViconRadial2 cx cy w0 w1 w2").
#
# Conventions (see docs/calibration.md for what is verified and what is not):
# - world -> camera rotation = the rotation matrix of `ORIENTATION`, camera centre =
#   `POSITION`, camera axes OpenCV's (x right, y down, z forward): the reading that
#   Pose2Sim's converter and two other public readers share;
# - K = [[f, skew, u], [0, f / PIXEL_ASPECT_RATIO, v], [0, 0, 1]];
# - Vicon's radial model maps an image point to its corrected (pinhole) place:
#   p_u = c + (1 + w0 r^2 + w1 r^4 + w2 r^6) (p_d - c), r = |p_d - c| in pixels (y
#   scaled by the aspect ratio), c the distortion centre. That is the inverse direction of
#   OpenCV's model and in pixels, so the coefficients cannot be copied; OpenCV's k1 k2 k3
#   p1 p2 are fitted to it over the sensor and the fit's worst residual is reported;
# - the world is Z-up (Vicon's default) and turned into rotograph's Y-up;
# - a file with video cameras (`SYSTEM="DV"` or a `VideoInputDevice` display type) keeps
#   only those (the marker cameras have no footage); the others are listed.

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
    skewed = bool(K[0, 1])  # OpenCV's lens functions leave a skew out of K: applied here
    back, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), np.eye(3) if skewed else K,
                                dist)
    back = back.reshape(-1, 2)
    if skewed:
        back = back @ K[:2, :2].T + K[:2, 2]
    return dist, float(np.abs(back - pd).max())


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


# --- OptiTrack Motive .mcal ---------------------------------------------------------
# The layout (public readers of Motive 3 files; no OptiTrack document could be read):
# `<Camera Serial=...>` holding `<Attributes ImagerPixelWidth ImagerPixelHeight>`,
# `<IntrinsicStandardCameraModel HorizontalFocalLength VerticalFocalLength LensCenterX
# LensCenterY k1 k2 k3 TangentialX TangentialY>` (OpenCV's pinhole + radial/tangential
# model; the plain `<Intrinsic>` is Motive's own model and is not used) and `<Extrinsic X Y
# Z OrientMatrix0..8>`. Convention: X Y Z = the camera centre in metres; OrientMatrix (row
# major) = the camera -> world rotation of a camera whose axes are x right, y up, z back
# (OpenGL's), so OpenCV's world -> camera is diag(1, -1, -1) M^T. What that rests on is in
# docs/calibration.md. The world is Motive's default, Y-up, and kept.

GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def _attr_floats(el: ET.Element, keys: tuple[str, ...], where: str) -> np.ndarray:
    try:
        vals = np.array([float(el.get(k, "nan")) for k in keys])
    except ValueError:
        raise RigImportError(f"{where}: {el.tag} has a value that is not a number") from None
    missing = [k for k, v in zip(keys, vals, strict=True) if not np.isfinite(v)]
    if missing:
        raise RigImportError(f"{where}: {el.tag} lacks {', '.join(missing)}")
    return vals


def _optitrack_mcal(p: Path, text: str) -> CameraRig:
    # the declaration names UTF-16, which the text no longer is once decoded
    text = re.sub(r"^\s*<\?xml[^>]*\?>", "", text)
    try:
        root = ET.fromstring(text.encode("utf-8"))
    except ET.ParseError as exc:
        raise RigImportError(f"{p}: not valid XML: {exc}") from None
    cams, skipped = [], []
    for i, cam in enumerate(root.iter("Camera")):
        name = cam.get("Serial") or f"cam{i + 1:02d}"
        where = f"{p} Camera {name!r}"
        intr, ext = cam.find("IntrinsicStandardCameraModel"), cam.find("Extrinsic")
        attrs = cam.find("Attributes")
        if intr is None or ext is None or attrs is None:
            skipped.append(name)  # e.g. a camera Motive kept but did not calibrate
            continue
        fx, fy, cx, cy = _attr_floats(intr, ("HorizontalFocalLength", "VerticalFocalLength",
                                             "LensCenterX", "LensCenterY"), where)
        k1, k2, k3, p1, p2 = _attr_floats(intr, ("k1", "k2", "k3", "TangentialX",
                                                 "TangentialY"), where)
        w, h = _attr_floats(attrs, ("ImagerPixelWidth", "ImagerPixelHeight"), where)
        centre = _attr_floats(ext, ("X", "Y", "Z"), where)
        M = _attr_floats(ext, tuple(f"OrientMatrix{k}" for k in range(9)), where).reshape(3, 3)
        R = GL_TO_CV @ _rotation(M, f"{where} OrientMatrix").T
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        cams.append(Camera(name, K, R, -R @ centre, (int(round(w)), int(round(h))),
                           np.array([k1, k2, p1, p2, k3])))
    if not cams:
        raise RigImportError(f"{p}: no <Camera> with IntrinsicStandardCameraModel, "
                             "Extrinsic and Attributes")
    extra = {"skipped_cameras": skipped} if skipped else {}
    return _rig(cams, p, _meta(p, "optitrack-mcal", False, **extra))
