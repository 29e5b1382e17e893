"""Camera rigs for triangulation: the `camera_rig` port value and its file format.

A rig names the triangulation method and holds one `Camera` per view:
- `orthogonal`: the thesis's two views at right angles ("front" and "side"); the cameras
  only fix each view's size and the pixel where the focal point appears.
- `perspective`: the same two views, each camera given by its distance to the focal
  point and its field of view (the thesis's inverse-perspective remedy).
- `calibrated`: any number of cameras (intrinsics, lens distortion + pose), e.g. from a
  ChArUco or chessboard calibration, read from a rig file
  `{"format": "rotograph.rig", "version": 1, "cameras": [Camera.to_dict()]}` or from another
  system's calibration (`rig_import.read_rig`: Pose2Sim/OpenCV TOML, Qualisys, EasyMocap,
  Vicon, OptiTrack).
  `image_fit` says how a camera calibrated at one image size is used on footage of another
  (`camera.SIZE_FITS`), for every view but those `view_fits` names ({view: fit}: a rig of
  one anamorphic camera, resampled, beside cropped ones); `imported` records where an
  imported rig came from and the world rotation applied to it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .camera import Camera, fit_camera, front_camera, side_camera

METHODS = ("orthogonal", "perspective", "calibrated")
RIG_FORMAT, RIG_VERSION = "rotograph.rig", 1


@dataclass(frozen=True, eq=False)
class CameraRig:
    method: str
    cameras: tuple[Camera, ...]
    focal_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    image_fit: str = "origin"
    imported: dict[str, Any] = field(default_factory=dict)
    view_fits: Mapping[str, str] = field(default_factory=dict)  # a view's own image_fit

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown triangulation method {self.method!r}; use one of {METHODS}")
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        if self.method == "orthogonal" and not {"front", "side"} <= set(names):
            raise ValueError("an orthogonal rig needs views named 'front' and 'side'")

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def fit_of(self, view: str) -> str:
        """How the camera of `view` is fitted to footage of another size (`SIZE_FITS`)."""
        return self.view_fits.get(view, self.image_fit)

    def camera(self, name: str) -> Camera:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"rig has no camera {name!r} (has {self.names})")

    @property
    def metric(self) -> bool:
        """Whether triangulated points come out in metres (else view-frame pixels)."""
        return self.method != "orthogonal"

    def content_key(self) -> bytes:
        # image_fit changes what the cameras see of other-sized footage: part of the key
        # (view_fits only when given: a rig without them keys as before)
        fits = (dict(sorted(self.view_fits.items())),) if self.view_fits else ()
        return repr((self.method, [c.to_dict() for c in self.cameras],
                     self.focal_point.tolist(), self.image_fit, *fits)).encode()


def two_view_rig(method: str = "perspective", distance: float = 4.0, fov_deg: float = 50.0,
                 size: tuple[int, int] = (1280, 720),
                 focal_point: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> CameraRig:
    """The thesis's front/side pair, equidistant from and aimed at the focal point."""
    fp = np.asarray(focal_point, float)
    cams = (front_camera(distance, fov_deg, size, fp), side_camera(distance, fov_deg, size, fp))
    return CameraRig(method, cams, fp)


def rig_to_dict(rig: CameraRig) -> dict[str, Any]:
    out = {"format": RIG_FORMAT, "version": RIG_VERSION, "method": rig.method,
           "focal_point": rig.focal_point.tolist(), "image_fit": rig.image_fit,
           "cameras": [c.to_dict() for c in rig.cameras]}
    if rig.view_fits:
        out["view_fits"] = dict(rig.view_fits)
    if rig.imported:
        out["import"] = rig.imported
    return out


def rig_from_dict(d: dict[str, Any]) -> CameraRig:
    if d.get("format") != RIG_FORMAT:
        raise ValueError(f"not a rig file: format is {d.get('format')!r}, expected {RIG_FORMAT!r}")
    if int(d.get("version", 0)) > RIG_VERSION:
        raise ValueError(f"rig file version {d['version']} is newer than supported "
                         f"({RIG_VERSION}); update rotograph")
    cams = tuple(_camera_from_dict(c) for c in d.get("cameras", []))
    if len(cams) < 2:
        raise ValueError(f"a rig needs at least two cameras, the file has {len(cams)}")
    return CameraRig(d.get("method", "calibrated"), cams,
                     np.asarray(d.get("focal_point", [0.0, 0.0, 0.0]), float),
                     str(d.get("image_fit", "origin")), dict(d.get("import") or {}),
                     {str(k): str(v) for k, v in dict(d.get("view_fits") or {}).items()})


def _camera_from_dict(c: dict[str, Any]) -> Camera:
    """A camera as K, R, t (Camera.to_dict) or as a 3x4 projection matrix "P"."""
    if "P" not in c:
        return Camera.from_dict(c)
    import cv2

    P = np.asarray(c["P"], float).reshape(3, 4)
    K, R, centre = cv2.decomposeProjectionMatrix(P)[:3]
    K = K / K[2, 2]
    centre = centre[:3, 0] / centre[3, 0]
    return Camera(str(c["name"]), K, R, -R @ centre, (int(c["size"][0]), int(c["size"][1])),
                  np.asarray(c.get("dist", [0.0] * 5), float), str(c.get("model", "pinhole")))


MAX_RIG_BYTES = 16 * 2**20


def read_rig(path: str | Path) -> CameraRig:
    from nodegraph.fileio import read_bounded_text

    return rig_from_dict(json.loads(read_bounded_text(path, MAX_RIG_BYTES, "rig file")))


def write_rig(rig: CameraRig, path: str | Path) -> Path:
    from nodegraph.fileio import atomic_write

    return atomic_write(path, json.dumps(rig_to_dict(rig), indent=1))


def project_segments(rig: CameraRig, joints: np.ndarray, tips: np.ndarray,
                     links: list[int], names: list[str]) -> dict[str, dict[str, np.ndarray]]:
    """The stick figure a perfect animator would draw: per view, link -> (2, 2) pixels.

    `joints`/`tips` are (J, 3) world positions (forward_kinematics(with_tips=True)).
    Orthogonal rigs take view-frame points (see `orthographic_project`); the others world
    points, projected through the pinhole cameras."""
    out: dict[str, dict[str, np.ndarray]] = {}
    ends = np.stack([joints[links], tips[links]], axis=1)  # (L, 2, 3)
    for cam in rig.cameras:
        px = project_view(rig, cam, ends)
        out[cam.name] = {names[j]: px[k] for k, j in enumerate(links)}
    return out


def focal_pixel(rig: CameraRig, cam: Camera) -> np.ndarray:
    """Where the focal point appears in this view: the origin of the thesis's window frame."""
    return cam.project(rig.focal_point[None])[0]


def orthographic_project(rig: CameraRig, cam: Camera, points: np.ndarray) -> np.ndarray:
    """View-frame points (relative to the focal point, one unit per pixel) -> pixels, by
    the thesis's right-angle views (no perspective): image axes follow the camera's own x
    (right) and y (down) axes, centred on the focal point's pixel."""
    return focal_pixel(rig, cam) + np.asarray(points, float) @ cam.R[:2].T


def project_view(rig: CameraRig, cam: Camera, points: np.ndarray) -> np.ndarray:
    """Points -> this camera's pixels as the rig reads them: an orthogonal rig's points
    are view-frame points (`orthographic_project`), every other rig's are world points
    through the camera's lens."""
    return orthographic_project(rig, cam, points) if rig.method == "orthogonal" \
        else cam.project(points)


def ideal_trace_key(rig: CameraRig, skeleton: Any, frame: int, root: np.ndarray,
                    quats: np.ndarray, px_per_m: float = 1.0, twist_for: str = "twist_links"
                    ) -> Any:
    """The `TraceKey` a perfect animator would draw for a pose: every link in every view,
    the root mark, and the pose's own twist for the twist links (`twist_for="all"`: every
    link). Orthogonal rigs project world * `px_per_m` through the right-angle views."""
    from .motion import forward_kinematics
    from .rotations import link_twists
    from .trace import TraceKey

    joints, tips = forward_kinematics(skeleton, root, quats, with_tips=True)
    joints, tips = joints[0], tips[0]
    if rig.method == "orthogonal":  # the view frame: centred on the focal point, in pixels
        joints = (joints - rig.focal_point) * px_per_m
        tips = (tips - rig.focal_point) * px_per_m
    links = list(skeleton.link_indices)
    segs = project_segments(rig, joints, tips, links, skeleton.names)
    roots = {c.name: (orthographic_project(rig, c, joints[:1]) if rig.method == "orthogonal"
                      else c.project(joints[:1]))[0] for c in rig.cameras}
    tw = link_twists(skeleton, np.asarray(quats, float).reshape(1, -1, 4))[0]
    chosen = {n: float(tw[i]) for i, n in zip(links, skeleton.links, strict=True)
              if twist_for == "all" or skeleton.joints[i].twist_link}
    return TraceKey(frame=int(frame), segments=segs, twist=chosen, root=roots)


# --- the rig against the footage ------------------------------------------------------

def check_views(rig: CameraRig, views: Sequence[str], what: str = "the trace") -> None:
    """Every view of the trace must be a camera of the rig, and two of them at least."""
    views = list(views)
    unknown = [v for v in views if v not in rig.names]
    if views and not unknown and len(set(views)) == 1:
        raise ValueError(f"{what} has one view, {views[0]!r}; triangulation needs two views "
                         "of the rig's cameras (" + ", ".join(rig.names) + "): add a second "
                         "camera's video, or solve the one view with rotoscope.single_view (its "
                         "rig input takes this rig: the camera gives the picture plane)")
    if unknown or len(set(views) & set(rig.names)) < 2 and views:
        common = sorted(set(views) & set(rig.names))
        raise ValueError(f"the rig's cameras {rig.names} do not match {what}'s views {views}"
                         + (f": no camera for {unknown}" if unknown else "")
                         + ("" if len(common) >= 2 else
                            f" (triangulation needs two views the rig films, has {common})")
                         + "; rename the views or the rig's cameras so they agree")


def fit_rig(rig: CameraRig, sizes: Mapping[str, tuple[int, int]]) -> tuple[CameraRig, list[str]]:
    """The rig's cameras fitted to the footage sizes of the views (by name), each by its
    view's fit (`fit_of`); returns the rig and one line per camera changed."""
    if rig.method != "calibrated" or not sizes:
        return rig, []
    cams, notes = [], []
    guessed = set(rig.imported.get("size_guessed") or ())
    for cam in rig.cameras:
        size = sizes.get(cam.name)
        if size is None:
            cams.append(cam)
            continue
        if cam.name in guessed and tuple(size) != cam.size:
            # the file gave no image size (twice the principal point stood in for it):
            # the footage's is the best word on it, K kept — no crop or scale to undo
            cams.append(replace(cam, size=(int(size[0]), int(size[1]))))
            notes.append(f"camera {cam.name!r}: its calibration gives no image size "
                         f"(guessed {cam.size[0]}x{cam.size[1]} from the principal point); "
                         f"the footage's {size[0]}x{size[1]} px taken, K kept")
            continue
        c, note = fit_camera(cam, tuple(size), rig.fit_of(cam.name))
        cams.append(c)
        if note:
            notes.append(note)
    if not notes:
        return rig, []
    return replace(rig, cameras=tuple(cams)), notes


def view_sizes(trace_meta: Any) -> dict[str, tuple[int, int]]:
    """{view: (w, h)} from a trace's meta (`{"views": {name: ViewInfo}}`), if it has sizes."""
    views = trace_meta.get("views", {}) if isinstance(trace_meta, Mapping) else {}
    out = {}
    for name, info in views.items():
        size = getattr(info, "size", None)
        if size is None and isinstance(info, Mapping):
            size = info.get("size")
        if size is not None and len(size) == 2 and min(size) > 0:
            out[str(name)] = (int(size[0]), int(size[1]))
    return out
