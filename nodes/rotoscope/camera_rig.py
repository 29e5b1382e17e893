"""Node `rotoscope.camera_rig`: the cameras for triangulation (the rig type is nodes.anim.rig)."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

from nodegraph import NodeError, NodeType, Output, Param, file_identity
from nodes.anim.camera import Camera
from nodes.anim.rig import METHODS, CameraRig, two_view_rig

from .rig_checks import check_rig, lens_fold
from .rig_import import LENSES, SIZE_FITS, UNITS, UPS, read_rig, size_swapped_note
from .rig_units import unit_warning


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    method = params["method"]
    if method == "calibrated":
        if not params["file"]:
            raise NodeError("a calibrated rig needs a rig file or calibration (rotograph.rig "
                            "JSON, Pose2Sim/OpenCV TOML, Qualisys .qca.txt, EasyMocap "
                            "intri.yml, OpenCV stereo .yml, Kalibr camchain.yaml, multical "
                            "calibration.json, Vicon .xcp or OptiTrack .mcal)")
        try:
            rig = read_rig(params["file"], params.get("up", "auto"),
                           params.get("unit", "auto"), params.get("lens", "auto"))
            check_rig(rig)
        except (OSError, ValueError, KeyError, TypeError, IndexError, ArithmeticError,
                RecursionError) as exc:
            raise NodeError(f"cannot use calibration {params['file']}: {exc}") from None
        warn_lens_folds(ctx, params["file"], rig.cameras)
        said = unit_warning(params["file"], rig.imported)
        if said:
            ctx.warn(said)
        if rig.imported.get("no_floor"):
            ctx.warn(no_floor_note(params["file"], rig))
        if rig.imported.get("size_swapped"):
            ctx.warn(size_swapped_note(params["file"], rig))
        cams = _renamed(rig.cameras, params.get("rename") or {})
        imported = dict(rig.imported)
        if imported.get("size_guessed"):  # by the names the views know them by
            new = {a.name: b.name for a, b in zip(rig.cameras, cams, strict=True)}
            imported["size_guessed"] = [new.get(n, n) for n in imported["size_guessed"]]
        fits = view_fits(params.get("view_fits") or {}, [c.name for c in cams])
        try:
            rig = CameraRig("calibrated", cams, rig.focal_point,
                            params.get("image_fit", "origin"), imported, fits)
        except ValueError as exc:
            raise NodeError(f"{params['file']}: {exc}") from None
        return {"rig": rig, "report": rig_report(rig)}
    size = (int(params["width"]), int(params["height"]))
    rig = two_view_rig(method, float(params["distance"]), float(params["fov"]), size,
                       focal_point=tuple(params["focal_point"]))
    return {"rig": rig, "report": rig_report(rig)}


def no_floor_note(file: str, rig: CameraRig) -> str:
    """What a calibration whose world is one camera's frame means downstream: its y = 0
    is that camera's height, not the floor, so editing.floor_contact would lift the figure
    by about that height and call it a bad solve."""
    return (f"{file}: this calibration has no floor (its world is {rig.imported['world']}): "
            "y = 0 is that camera's height, so editing.floor_contact will lift the figure "
            "by about that height onto it (expected here, not a bad solve); calibrate with "
            "a board laid on the floor for a world with a floor")


def warn_lens_folds(ctx: Any, file: str, cams: tuple[Camera, ...]) -> None:
    """A warning per camera whose distortion folds inside the picture: points past that
    radius triangulate wrongly, so a wrong model (another system's coefficients, in
    another order, read as OpenCV's) shows as bad results only far downstream."""
    for cam in cams:
        fold = lens_fold(cam)
        if fold is not None:
            coeffs = ", ".join(f"{v:g}" for v in cam.dist)
            ctx.warn(f"{file}: camera {cam.name!r}: its {cam.model} distortion ({coeffs}) "
                     f"folds back {fold:.0f} px from the principal point, inside the "
                     f"{cam.size[0]}x{cam.size[1]} picture: detections past it undistort "
                     "to wrong places. Check the coefficients (OpenCV's order is k1, k2, "
                     "p1, p2, k3) and the lens model (`lens`), or calibrate again")


def _json_object(given: Any, param: str, shape: str) -> dict:
    """A JSON-object param as a dict (text is parsed: a graph edited by hand, --set)."""
    if isinstance(given, str):
        try:
            given = json.loads(given) if given.strip() else {}
        except json.JSONDecodeError as exc:
            raise NodeError(f"{param}: not JSON ({exc})") from None
    if not isinstance(given, dict):
        raise NodeError(f"{param}: expected {shape}")
    return given


def _renamed(cams: tuple[Camera, ...], rename: Any) -> tuple[Camera, ...]:
    """The cameras with the `rename` param's names ({name in the file: view name})."""
    rename = _json_object(rename, "rename", "{name in the file: view name}")
    names = [c.name for c in cams]
    unknown = sorted(set(rename) - set(names))
    if unknown:
        raise NodeError(f"rename names cameras the file does not have: {unknown} "
                        f"(it has {names})")
    return tuple(replace(c, name=str(rename.get(c.name, c.name))) for c in cams)


def view_fits(given: Any, names: list[str]) -> dict[str, str]:
    """The `view_fits` param ({view name: centre|origin|scale|error}) checked against the
    rig's camera names (after `rename`) and the fits there are."""
    given = _json_object(given, "view_fits", '{view name: fit}, e.g. {"cam02": "scale"}')
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise NodeError(f"view_fits names views the rig has no camera for: {unknown} (its "
                        f"cameras: {names}); name them as the rig does (after rename)")
    bad = {v: f for v, f in given.items() if f not in SIZE_FITS}
    if bad:
        v, f = next(iter(bad.items()))
        raise NodeError(f"view_fits: view {v!r}: {f!r} is no image fit; use one of "
                        f"{', '.join(SIZE_FITS)}")
    return {str(v): str(f) for v, f in given.items()}


def rig_report(rig: CameraRig) -> dict[str, Any]:
    """Per camera: size, focal lengths, principal point, distortion, centre (world m)."""
    cams = [{"camera": c.name, "size": list(c.size), "fx": float(c.K[0, 0]),
             "fy": float(c.K[1, 1]), "cx": float(c.K[0, 2]), "cy": float(c.K[1, 2]),
             "dist": c.dist.tolist(), "center": c.center.tolist(),
             "fov_deg": c.fov_deg, **({"lens": c.model} if c.fisheye else {})}
            for c in rig.cameras]
    fits = {"view_fits": dict(rig.view_fits)} if rig.view_fits else {}
    return {"method": rig.method, "image_fit": rig.image_fit, **fits, "cameras": cams,
            "import": rig.imported}


CAMERA_RIG = NodeType(
    name="rotoscope.camera_rig", category="rotoscope",
    doc="Cameras for triangulation: orthogonal or perspective front/side pair from "
        "distance and field of view, or any number of calibrated cameras from a rig "
        "file or another system's calibration (Pose2Sim/OpenCV TOML, Qualisys, "
        "EasyMocap, Vicon, OptiTrack), turned into rotograph's Y-up world.",
    inputs=(),
    outputs=(Output("rig", "camera_rig"),
             Output("report", "report", doc="per camera: K, distortion, centre; import")),
    params=(
        Param("method", "choice", "perspective", choices=METHODS,
              doc="orthogonal: thesis view frame in pixels; perspective: distance + FOV; "
                  "calibrated: rig file"),
        Param("distance", "float", 4.0, min=0.1, max=100.0, doc="camera to focal point, m"),
        Param("fov", "float", 50.0, min=1.0, max=170.0, doc="horizontal field of view, deg"),
        Param("width", "int", 1280, min=1, max=16384, doc="image width, px"),
        Param("height", "int", 720, min=1, max=16384, doc="image height, px"),
        Param("focal_point", "vec3", [0.0, 0.0, 0.0],
              doc="the point both cameras aim at (the taped cross), world metres"),
        Param("file", "path", "", widget="file",
              doc="calibrated: rotograph.rig JSON, Pose2Sim/Sports2D/Anipose TOML, "
                  "Qualisys .qca.txt, EasyMocap intri.yml, OpenCV stereo .yml, Kalibr "
                  "camchain.yaml, multical calibration.json, Vicon .xcp or OptiTrack .mcal "
                  "(read by content)"),
        Param("up", "choice", "auto", choices=UPS,
              doc="calibrated: the file's up axis; auto: Z for TOML/EasyMocap/Qualisys/Vicon "
                  "(turned to rotograph's +Y by (x, y, z) -> (x, z, -y)), Y for rig JSON"),
        Param("unit", "choice", "auto", choices=tuple(UNITS),
              doc="calibrated TOML / EasyMocap / multical: the file's length unit (Pose2Sim "
                  "writes m, Anipose its board's unit, usually mm); auto: the unit in which "
                  "an actor where the views meet fills a capture's share of the picture "
                  "(warned unless m). Other formats say their own"),
        Param("lens", "choice", "auto", choices=LENSES,
              doc="calibrated: the lens model of cameras whose file does not say it (an "
                  "OpenCV FileStorage file with 4 distortion coefficients: cv2.fisheye's "
                  "k1..k4 or the pinhole's k1 k2 p1 p2); auto: what the file says, else "
                  "pinhole for TOML and 5+ coefficients, else refused"),
        Param("rename", "json", {}, widget="multiline",
              doc="calibrated: {camera name in the file: view name}, so the cameras "
                  "match the footage's views (e.g. {\"cam_01\": \"cam01\"})"),
        Param("image_fit", "choice", "origin", choices=SIZE_FITS,
              doc="calibrated: footage of another size than the calibration: centre = "
                  "cropped equally each side (principal point shifts), origin = cropped "
                  "right/bottom, scale = resampled, error = refuse; every view but those "
                  "view_fits names"),
        Param("view_fits", "json", {}, widget="multiline",
              doc="calibrated: views fitted otherwise than image_fit says, {view name: "
                  "fit} (e.g. {\"cam02\": \"scale\"}: an anamorphic camera's squeezed "
                  "footage beside cropped ones)"),
    ),
    compute=_compute,
    fingerprint=lambda params: file_identity(params["file"]),
)


NODE_TYPES = [CAMERA_RIG]
