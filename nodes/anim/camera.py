"""Pinhole cameras in OpenCV's convention, placed in the world of docs/design.md §5 "World frame".

World: +Y up, metres. Camera frame (OpenCV): x right, y down, z forward. A camera maps a
world point X to pixels by x_cam = R @ X + t, then OpenCV's lens distortion `dist`
(k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]], as `cv2.projectPoints`), then K.
`undistort` is the inverse (`cv2.undistortPoints`): real image pixels -> the pixels an
ideal pinhole camera with the same K would see, which is what the linear maths (DLT,
rays, the constrained fit's Jacobian) works in. A camera whose `model` is "fisheye" has
OpenCV's fisheye lens instead (`cv2.fisheye`: the angle off the axis, not the pinhole
radius, is what the four coefficients k1..k4 bend; Anipose, Caliscope and
`cv2.fisheye.calibrate` write it): `project` and `undistort` use `cv2.fisheye`'s, and
every other step works on the undistorted pinhole pixels as for any lens. `front`/`side`
build the thesis's two cameras at right angles aimed at the focal point (the world origin
by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

LENS_MODELS = ("pinhole", "fisheye")


@dataclass(frozen=True, eq=False)
class Camera:
    name: str
    K: np.ndarray  # (3, 3) intrinsics
    R: np.ndarray  # (3, 3) world -> camera rotation
    t: np.ndarray  # (3,) world -> camera translation
    size: tuple[int, int]  # (width, height) pixels
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))  # OpenCV distortion
    model: str = "pinhole"  # or "fisheye": cv2.fisheye's k1..k4 (LENS_MODELS)

    def __post_init__(self) -> None:
        if self.model not in LENS_MODELS:
            raise ValueError(f"camera {self.name!r}: lens model {self.model!r} is not one of "
                             f"{LENS_MODELS}")
        if self.model == "fisheye" and np.asarray(self.dist).size != 4:
            raise ValueError(f"camera {self.name!r}: a fisheye lens has 4 coefficients "
                             f"(k1..k4), got {np.asarray(self.dist).size}")

    @property
    def fisheye(self) -> bool:
        return self.model == "fisheye"

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix K [R | t]."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def center(self) -> np.ndarray:
        """Camera position in world coordinates."""
        return -self.R.T @ self.t

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view."""
        return float(np.rad2deg(2 * np.arctan2(self.size[0] / 2, self.K[0, 0])))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ self.R.T + self.t

    @property
    def distorted(self) -> bool:
        # a fisheye with k = 0 still bends: its image radius is the angle, not tan(angle)
        return self.fisheye or bool(np.any(self.dist))

    def project(self, points: np.ndarray, distort: bool = True) -> np.ndarray:
        """(..., 3) world points -> (..., 2) pixels, through the lens distortion unless
        `distort` is False (the ideal pinhole image)."""
        pts = np.asarray(points, float)
        cam = self.to_camera(pts.reshape(-1, 3))
        if distort and self.distorted and len(cam):
            return self._distorted_pixels(cam).reshape(pts.shape[:-1] + (2,))
        uvw = cam @ self.K.T
        return (uvw[:, :2] / uvw[:, 2:3]).reshape(pts.shape[:-1] + (2,))

    def _distorted_pixels(self, cam: np.ndarray) -> np.ndarray:
        import cv2

        # points on or behind the image plane have no image; keep them finite but far
        # off (the pinhole maths mirrors them too) so callers' depth tests decide
        z = np.where(np.abs(cam[:, 2]) < 1e-12, 1e-12, cam[:, 2])
        xy = cam[:, :2] / z[:, None]
        if self.fisheye:
            return self._fisheye_pixels(xy)
        # The lens polynomial holds only over the calibrated picture; far outside it, it
        # can fold back and put an off-screen point on screen. Past `_corner_radius` the
        # image continues radially (linear in the radius) from that circle.
        r = np.linalg.norm(xy, axis=1)
        r_lim = self._corner_radius
        far = r > r_lim
        xy_used = np.where(far[:, None], xy * (r_lim / np.maximum(r, 1e-300))[:, None], xy)
        obj = np.concatenate([xy_used, np.ones((len(xy), 1))], axis=1)
        px, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                  self._lens_K, self.dist)
        px = self._skewed(px.reshape(-1, 2))
        if far.any():
            c = self.K[:2, 2]
            px[far] = c + (px[far] - c) * (r[far] / r_lim)[:, None]
        return px

    def _fisheye_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Normalised pinhole points (N, 2) -> fisheye pixels. The angle off the axis is
        below 90 degrees for any point in front, so the lens polynomial (in the angle) needs
        no limit as the pinhole one does far outside the picture."""
        import cv2

        obj = np.concatenate([xy, np.ones((len(xy), 1))], axis=1).reshape(-1, 1, 3)
        px, _ = cv2.fisheye.projectPoints(obj, np.zeros(3), np.zeros(3), self._lens_K,
                                          self._fisheye_k())
        return self._skewed(px.reshape(-1, 2))

    @property
    def skewed(self) -> bool:
        """Whether K has a skew term (Bouguet's alpha_c, MATLAB's, Qualisys', Vicon's
        SKEW), which OpenCV's lens functions leave out of their camera matrix."""
        return bool(self.K[0, 1])

    @property
    def _lens_K(self) -> np.ndarray:
        """The camera matrix OpenCV's lens functions are given: K itself, or with a skew
        the identity (they would drop it: the pixels are made from K here instead)."""
        return np.eye(3) if self.skewed else self.K

    def _skewed(self, xy: np.ndarray) -> np.ndarray:
        """Pixels from OpenCV's lens functions given `_lens_K`: as they are, or, with a
        skew, the distorted normalised points they gave taken through the whole K."""
        if not self.skewed:
            return xy
        return xy @ self.K[:2, :2].T + self.K[:2, 2]

    def _fisheye_k(self) -> np.ndarray:
        return np.asarray(self.dist, float).reshape(4, 1)

    def radial_curve(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The pinhole lens's radial map sampled: normalised true radii r (0..10], their
        distorted radii g(r), and the radius where g stops growing (a fold; inf if none)."""
        k = np.concatenate([np.asarray(self.dist, float).reshape(-1), np.zeros(8)])
        r = np.linspace(0.0, 10.0, 4001)[1:]
        r2 = r * r
        radial = (1 + k[0] * r2 + k[1] * r2 ** 2 + k[4] * r2 ** 3) \
            / (1 + k[5] * r2 + k[6] * r2 ** 2 + k[7] * r2 ** 3)
        g = r * radial
        turns = np.flatnonzero((np.diff(g) <= 0) | (radial[1:] <= 0) | ~np.isfinite(g[1:]))
        return r, g, float(r[turns[0]]) if len(turns) else np.inf

    @cached_property
    def _corner_radius(self) -> float:
        """Normalised radius up to which the lens model is used as it is: 1.25x the
        picture's corners, but never past the radius where the radial polynomial stops
        growing (a fold). Kept per camera (a camera is never changed in place): sampling
        the lens curve was most of a projection's cost."""
        r, g, fold = self.radial_curve()
        w, h = self.size
        corners = (np.array([[0, 0], [w, 0], [0, h], [w, h]], float) - self.K[:2, 2]) \
            / np.diag(self.K)[:2]
        pinhole = float(np.linalg.norm(corners, axis=1).max())
        # the corners' true (undistorted) radius: g(r) = pinhole radius, on the rising part
        rising = r < fold
        reach = r[rising][g[rising] >= pinhole]
        corner = float(reach[0]) if len(reach) else pinhole
        return min(1.25 * corner, 0.98 * fold)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """(..., 2) image pixels -> (..., 2) ideal pinhole pixels (same K); NaN stays NaN."""
        px = np.asarray(pixels, float)
        if not self.distorted:
            return px.copy()
        flat = px.reshape(-1, 2)
        out = np.full_like(flat, np.nan)
        ok = np.isfinite(flat).all(axis=1)
        if ok.any():
            import cv2

            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
            src = flat[ok]
            if self.skewed:  # OpenCV would read the pixels without the skew: normalise here
                src = np.linalg.solve(self.K[:2, :2], (src - self.K[:2, 2]).T).T
            if self.fisheye:
                out[ok] = cv2.fisheye.undistortPoints(
                    src.reshape(-1, 1, 2), self._lens_K, self._fisheye_k(), P=self.K,
                    criteria=crit).reshape(-1, 2)
                return out.reshape(px.shape)
            out[ok] = cv2.undistortPoints(src.reshape(-1, 1, 2), self._lens_K, self.dist,
                                          P=self.K, criteria=crit).reshape(-1, 2)
        return out.reshape(px.shape)

    def ray(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Back-project (..., 2) image pixels (lens distortion removed first) to world rays:
        (origin (3,), unit directions (..., 3))."""
        px = self.undistort(pixels)
        h = np.concatenate([px.reshape(-1, 2), np.ones((px.reshape(-1, 2).shape[0], 1))], axis=1)
        d = np.linalg.solve(self.K, h.T).T @ self.R  # camera dir -> world dir (R^T d)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return self.center, d.reshape(px.shape[:-1] + (3,))

    def to_dict(self) -> dict:
        d = {"name": self.name, "K": self.K.tolist(), "R": self.R.tolist(),
             "t": self.t.tolist(), "size": list(self.size), "dist": self.dist.tolist()}
        if self.fisheye:  # a pinhole camera's dict (and rig files, cache keys) as before
            d["model"] = self.model
        return d

    @staticmethod
    def from_dict(d: dict) -> Camera:
        return Camera(d["name"], np.array(d["K"], float), np.array(d["R"], float),
                      np.array(d["t"], float), (int(d["size"][0]), int(d["size"][1])),
                      np.array(d.get("dist", [0.0] * 5), float),
                      str(d.get("model", "pinhole")))

    def content_key(self) -> bytes:
        return repr(self.to_dict()).encode()


# How a calibration made at one image size is used on footage of another size:
# centre: the footage is the calibrated image cropped (or padded) equally on both sides,
#   so the principal point moves by half the difference; origin: cropped at the right and
#   bottom only (principal point kept); scale: the footage is the whole calibrated image
#   resampled (K scaled per axis); error: refuse.
SIZE_FITS = ("centre", "origin", "scale", "error")  # default origin: see docs/calibration.md


def fit_camera(cam: Camera, size: tuple[int, int], how: str = "origin") -> tuple[Camera, str]:
    """The camera as it sees footage of `size` (w, h) px; returns it and what was done
    ('' when the sizes agree). See `SIZE_FITS`."""
    w, h = int(size[0]), int(size[1])
    W, H = cam.size
    if (w, h) == (W, H):
        return cam, ""
    if how not in SIZE_FITS:
        raise ValueError(f"image size fit must be one of {SIZE_FITS}, got {how!r}")
    said = f"camera {cam.name!r} calibrated at {W}x{H} px, footage {w}x{h} px"
    if how == "error":
        raise ValueError(f"{said}; set the rig's image_fit to centre, origin or scale")
    if W != H and abs(w / H - 1) < 0.01 and abs(h / W - 1) < 0.01:
        # no crop or resample turns portrait into landscape: the footage (or the
        # calibration) was turned by 90 degrees, and any fit would solve wrongly
        raise ValueError(f"{said}: the footage is the calibrated picture turned by 90 "
                         "degrees; turn the footage back, or use a calibration of the "
                         "turned camera")
    sx, sy = w / W, h / H
    if how != "scale" and abs(sx - sy) < 0.02 and abs(sx - 1) > 0.1:
        # a crop that keeps the aspect and loses (or pads) a tenth of both sides is a
        # resampled copy: kept as a crop, every ray is off by the scale (metres)
        raise ValueError(f"{said}: that is the calibrated picture resampled by {sx:.3g}, "
                         f"not a crop of it (image_fit {how}); set the rig's image_fit to "
                         "scale (or use a calibration made at the footage's size)")
    K = cam.K.copy()
    if how == "centre":
        K[0, 2] += (w - W) / 2
        K[1, 2] += (h - H) / 2
        did = f"{said}: centred crop, principal point moved by ({(w - W) / 2:+g}, " \
              f"{(h - H) / 2:+g}) px"
    elif how == "origin":
        did = f"{said}: cropped at the right/bottom, principal point kept"
    else:
        K[0] *= sx
        K[1] *= sy
        # pixel centres sit at integers: a pixel x of the calibrated image is at
        # (x + 0.5) * s - 0.5 in the resampled one
        K[0, 2] += (sx - 1) * 0.5
        K[1, 2] += (sy - 1) * 0.5
        did = f"{said}: image rescaled by ({sx:.4f}, {sy:.4f})"
    return replace(cam, K=K, size=(w, h)), did


def picture_turns(cam: Camera) -> int:
    """How many quarter turns (clockwise, 0-3) the camera's picture is turned from upright:
    where the world's up (+Y) points in it, to the nearest quarter (2: upside down, as a
    camera hung from a ceiling; 1 or 3: a phone on its side). 0 when the camera looks
    nearly straight up or down (no up in its picture)."""
    up = np.asarray(cam.R, float)[:2, 1]  # world +Y in the camera's x (right), y (down)
    if np.linalg.norm(up) < 0.3:
        return 0
    return int(round(math.atan2(up[0], -up[1]) / (math.pi / 2))) % 4


def intrinsics(fov_deg: float, size: tuple[int, int]) -> np.ndarray:
    """Square pixels, principal point at the image centre, horizontal field of view."""
    w, h = size
    f = (w / 2) / np.tan(np.deg2rad(fov_deg) / 2)
    return np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])


def look_at(name: str, position: np.ndarray, target: np.ndarray, K: np.ndarray,
            size: tuple[int, int], up: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> Camera:
    """A camera at `position` aimed at `target` with world +Y up in the picture."""
    pos = np.asarray(position, float)
    z = np.asarray(target, float) - pos
    z /= np.linalg.norm(z)
    x = np.cross(-np.asarray(up, float), z)  # image y points down (-up), x = y × z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return Camera(name, K, R, -R @ pos, size)


def front_camera(distance: float = 4.0, fov_deg: float = 50.0, size: tuple[int, int] = (1280, 720),
                 focal_point: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0)
                 ) -> Camera:
    """On the +Z axis looking toward -Z: image u grows with +X."""
    fp = np.asarray(focal_point, float)
    return look_at("front", fp + [0, 0, distance], fp, intrinsics(fov_deg, size), size)


def side_camera(distance: float = 4.0, fov_deg: float = 50.0, size: tuple[int, int] = (1280, 720),
                focal_point: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0)
                 ) -> Camera:
    """On the -X axis looking toward +X: image u grows with +Z."""
    fp = np.asarray(focal_point, float)
    return look_at("side", fp + [-distance, 0, 0], fp, intrinsics(fov_deg, size), size)


def orbit_camera(name: str, angle_deg: float, distance: float = 4.0, height: float = 0.0,
                 fov_deg: float = 50.0, size: tuple[int, int] = (1280, 720),
                 focal_point: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0)
                 ) -> Camera:
    """A camera on a circle about the vertical axis; 0° is the front camera, 90° the side."""
    a = np.deg2rad(angle_deg)
    fp = np.asarray(focal_point, float)
    pos = fp + [-distance * np.sin(a), height, distance * np.cos(a)]
    return look_at(name, pos, fp, intrinsics(fov_deg, size), size)
