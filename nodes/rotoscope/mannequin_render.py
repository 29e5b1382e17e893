"""A tiny ray caster for the sample footage: capsule mannequin, taped floor, ChArUco board.

Written by hand because it is ~100 lines of numpy: no rendering library is installed and
OpenCV only draws 2D. Rays are cast per pixel at `supersample`x resolution and averaged
down (cv2.INTER_AREA) so edges are anti-aliased and joints can be located to sub-pixel.
Only pixels inside each capsule's projected bounding box are tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodes.anim.camera import Camera

LIGHT = np.array([0.35, 0.85, 0.55]) / np.linalg.norm([0.35, 0.85, 0.55])
FLOOR_RGB = np.array([0.50, 0.48, 0.45])
TAPE_RGB = np.array([0.95, 0.93, 0.80])
WALL_TOP, WALL_BOTTOM = np.array([0.80, 0.82, 0.86]), np.array([0.62, 0.64, 0.68])


@dataclass(frozen=True)
class Capsule:
    a: np.ndarray  # (3,) one end of the axis, world metres
    b: np.ndarray  # (3,) other end (equal to `a` for a sphere)
    radius: float
    rgb: tuple[float, float, float]


def _hit_capsule(ro: np.ndarray, rd: np.ndarray, cap: Capsule) -> tuple[np.ndarray, np.ndarray]:
    """Ray distances (N,) (inf where missed) and unit normals (N, 3); rays share origin ro."""
    a, b, r = np.asarray(cap.a, float), np.asarray(cap.b, float), cap.radius
    ba, oa = b - a, ro - a
    baba, baoa, oaoa = ba @ ba, ba @ oa, oa @ oa
    bard, rdoa = rd @ ba, rd @ oa
    t = np.full(rd.shape[0], np.inf)
    if baba > 1e-12:  # cylinder body (Quilez's ray-capsule)
        A = baba - bard * bard
        B = baba * rdoa - baoa * bard
        C = baba * oaoa - baoa * baoa - r * r * baba
        h = B * B - A * C
        ok = (h >= 0) & (A > 1e-12)
        tb = np.where(ok, (-B - np.sqrt(np.maximum(h, 0))) / np.where(ok, A, 1), np.inf)
        y = baoa + tb * bard
        body = ok & (y > 0) & (y < baba) & (tb > 0)
        t[body] = tb[body]
    for centre in (a, b):  # the two end spheres
        oc = ro - centre
        Bs = rd @ oc
        hs = Bs * Bs - (oc @ oc - r * r)
        ts = np.where(hs >= 0, -Bs - np.sqrt(np.maximum(hs, 0)), np.inf)
        ts = np.where(ts > 0, ts, np.inf)
        t = np.minimum(t, ts)
    p = ro + rd * np.where(np.isfinite(t), t, 0)[:, None]
    pa = p - a
    s = np.clip(pa @ ba / baba, 0, 1) if baba > 1e-12 else np.zeros(len(t))
    n = pa - s[:, None] * ba
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return t, n


class SceneRenderer:
    """Renders one camera; the static background (floor, wall) is computed once."""

    def __init__(self, camera: Camera, supersample: int = 2, floor_cross: bool = True):
        self.camera = camera
        self.ss = supersample
        w, h = camera.size
        W, H = w * supersample, h * supersample
        us = (np.arange(W) + 0.5) / supersample - 0.5
        vs = (np.arange(H) + 0.5) / supersample - 0.5
        grid = np.stack(np.meshgrid(us, vs), axis=-1)
        self.origin, dirs = camera.ray(grid)
        self.dirs = dirs.reshape(-1, 3)
        self.shape = (H, W)
        self.background = self._background(floor_cross)

    def _background(self, floor_cross: bool) -> np.ndarray:
        H, W = self.shape
        ro, rd = self.origin, self.dirs
        rows = np.repeat(np.linspace(0, 1, H), W)[:, None]
        img = WALL_TOP * (1 - rows) + WALL_BOTTOM * rows
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = np.where(rd[:, 1] < -1e-9, -ro[1] / rd[:, 1], np.inf)
        floor = tf < 12.0
        p = ro + rd * np.where(floor, tf, 0)[:, None]
        shade = FLOOR_RGB * (0.85 + 0.15 * np.exp(-0.1 * (p[:, :1] ** 2 + p[:, 2:] ** 2)))
        img = np.where(floor[:, None], shade, img)
        if floor_cross:  # the thesis's taped cross on the floor at the focal point
            tape = floor & (((np.abs(p[:, 2]) < 0.025) & (np.abs(p[:, 0]) < 1.0))
                            | ((np.abs(p[:, 0]) < 0.025) & (np.abs(p[:, 2]) < 1.0)))
            img[tape] = TAPE_RGB
        self.floor_t = np.where(floor, tf, np.inf)
        return img.reshape(H, W, 3)

    def _box(self, cap: Capsule) -> tuple[int, int, int, int] | None:
        ends = np.array([cap.a, cap.b], float)
        depth = self.camera.to_camera(ends)[:, 2]
        if np.any(depth <= cap.radius):
            return None
        px = self.camera.project(ends) * self.ss
        pad = self.camera.K[0, 0] * self.ss * cap.radius / depth.min() + 2
        H, W = self.shape
        x0, y0 = np.floor(px.min(axis=0) - pad).astype(int)
        x1, y1 = np.ceil(px.max(axis=0) + pad).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        return None if x0 >= x1 or y0 >= y1 else (x0, y0, x1, y1)

    def render(self, capsules: list[Capsule], base: np.ndarray | None = None) -> np.ndarray:
        """BGR uint8 image at the camera's size."""
        import cv2

        H, W = self.shape
        img = (self.background if base is None else base).copy()
        zbuf = self.floor_t.reshape(H, W).copy()
        dirs = self.dirs.reshape(H, W, 3)
        for cap in capsules:
            box = self._box(cap)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            rd = dirs[y0:y1, x0:x1].reshape(-1, 3)
            t, n = _hit_capsule(self.origin, rd, cap)
            t = t.reshape(y1 - y0, x1 - x0)
            near = t < zbuf[y0:y1, x0:x1]
            if not near.any():
                continue
            lam = np.clip(n @ LIGHT, 0, 1).reshape(t.shape)
            colour = np.asarray(cap.rgb)[None, None] * (0.38 + 0.62 * lam[..., None])
            sub = img[y0:y1, x0:x1]
            sub[near] = colour[near]
            zbuf[y0:y1, x0:x1][near] = t[near]
        small = cv2.resize(img, self.camera.size, interpolation=cv2.INTER_AREA)
        rgb = np.clip(small * 255 + 0.5, 0, 255).astype(np.uint8)
        return rgb[..., ::-1].copy()  # OpenCV writes BGR

    def with_plane_texture(self, texture_rgb: np.ndarray, corners3d: np.ndarray) -> np.ndarray:
        """Background with a flat textured quad (e.g. a ChArUco board) pasted on it.

        corners3d: (4, 3) world corners of the texture's (0,0), (w,0), (w,h), (0,h)."""
        import cv2

        th, tw = texture_rgb.shape[:2]
        # Texel centres sit at integer coordinates, so the texture's outer edges are at -0.5.
        src = np.float32([[0, 0], [tw, 0], [tw, th], [0, th]]) - 0.5
        dst = (self.camera.project(np.asarray(corners3d, float)) + 0.5) * self.ss - 0.5
        Hm = cv2.getPerspectiveTransform(src, np.float32(dst))
        H, W = self.shape
        warped = cv2.warpPerspective(texture_rgb.astype(np.float32), Hm, (W, H),
                                     flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.ones((th, tw), np.float32), Hm, (W, H),
                                   flags=cv2.INTER_LINEAR)[..., None]
        return self.background * (1 - mask) + warped * mask


JOINT_RGB = (0.12, 0.12, 0.14)
LEFT_RGB, RIGHT_RGB, BODY_RGB = (0.85, 0.35, 0.25), (0.25, 0.45, 0.85), (0.80, 0.72, 0.55)
_RADII = {"Hips": 0.085, "Spine": 0.10, "Chest": 0.11, "Neck": 0.045, "Head": 0.095,
          "Arm": 0.045, "ForeArm": 0.038, "Hand": 0.032, "UpLeg": 0.065, "Leg": 0.05,
          "Foot": 0.04}


def _radius(name: str) -> float:
    for key in ("ForeArm", "UpLeg", "Arm", "Leg", "Hand", "Foot"):
        if name.endswith(key):
            return _RADII[key]
    return _RADII.get(name, 0.05)


def mannequin_capsules(link_names: list[str], joints: np.ndarray, tips: np.ndarray
                       ) -> list[Capsule]:
    """Capsules along each link (left red, right blue) with a dark ball at every joint end.

    joints/tips: (L, 3) world positions of each link's joint and tip, in link_names order.
    The dark balls give the tracker a blob to follow at every segment endpoint."""
    caps = []
    for name, a, b in zip(link_names, joints, tips, strict=True):
        rgb = LEFT_RGB if name.startswith("Left") else RIGHT_RGB if name.startswith("Right") \
            else BODY_RGB
        r = _radius(name)
        caps.append(Capsule(a, b, r, rgb))
    for name, a, b in zip(link_names, joints, tips, strict=True):
        r = _radius(name)
        torso = name in ("Hips", "Spine", "Chest", "Neck")  # thin dark bands, not big balls
        ball = 0.055 if name == "Head" else (1.04 if torso else 1.2) * r
        caps.append(Capsule(a, a, ball, JOINT_RGB))
        if name.endswith(("Hand", "Foot")):
            caps.append(Capsule(b, b, 1.1 * r, JOINT_RGB))
    return caps
