"""An orbiting pinhole camera for 3D viewers (display-free): +Y up, u right, v down."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Orbit:
    yaw: float = 35.0  # degrees about +Y; 0 looks from +Z (the front camera)
    pitch: float = 15.0  # degrees above the horizon
    distance: float = 5.0  # metres
    target: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.9, 0.0]))
    fov: float = 45.0  # vertical field of view, degrees

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """(camera centre, world->camera rotation rows: right, down, forward)."""
        y, p = np.radians(self.yaw), np.radians(self.pitch)
        back = np.array([np.cos(p) * np.sin(y), np.sin(p), np.cos(p) * np.cos(y)])
        centre = self.target + self.distance * back
        fwd = -back
        right = np.cross(fwd, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right) or 1.0
        down = np.cross(fwd, right)
        return centre, np.stack([right, down, fwd])

    def project(self, pts: np.ndarray, size: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixels and (N,) depth of world points for a view of `size` (w, h)."""
        centre, R = self.basis()
        cam = (np.asarray(pts, float).reshape(-1, 3) - centre) @ R.T
        w, h = size
        f = 0.5 * h / np.tan(np.radians(self.fov) / 2)
        z = np.maximum(cam[:, 2], 1e-3)
        uv = np.stack([f * cam[:, 0] / z + w / 2, f * cam[:, 1] / z + h / 2], axis=1)
        return uv, cam[:, 2]

    def fit(self, pts: np.ndarray) -> None:
        """Aim at the points' bounding box and back off until it fills most of the view."""
        pts = np.asarray(pts, float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not len(pts):
            return
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.target = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.1)
        self.distance = radius / np.tan(np.radians(self.fov) / 2) * 1.3

    def orbit(self, dx: float, dy: float) -> None:
        self.yaw = (self.yaw - 0.4 * dx) % 360
        self.pitch = float(np.clip(self.pitch + 0.4 * dy, -85, 85))

    def pan(self, dx: float, dy: float) -> None:
        _, R = self.basis()
        k = self.distance / 600.0
        self.target = self.target - R[0] * dx * k - R[1] * dy * k

    def zoom(self, steps: float) -> None:
        self.distance = float(np.clip(self.distance * 0.9 ** steps, 0.3, 200.0))


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / (np.dot(ab, ab) or 1.0), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))
