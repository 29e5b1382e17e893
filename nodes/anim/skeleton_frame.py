"""Up axis and length unit of a skeleton from another tool, and conversion to ours.

rotograph works in Y-up metres with the figure facing +Z. Other tools write other frames:
Blender's BVH exporter (it has no axis option) writes Z-up metres with the figure facing
-Y; CMU's ASF-converted BVH files use 1/0.45 inch units, 3ds Max's inches. Both are read
off the rest pose:

- up: "Z" when the rest pose's extent along file Z is more than `Z_UP_RATIO` times its
  extent along Y (a standing figure is far taller than deep), else "Y" (BVH's own
  convention). Other frames ("-Y", "-Z", "X", "-X") are never guessed; give them.
- facing (with up "auto"): the figure is turned to face +Z, its left (joints named
  Left…, …_L, l…) on +X. Blender's Z-up BVH faces -Y, but Z-up files facing +Y are
  written too (the left leg on file -X): those are turned a half turn more about the up
  axis, so the figure does not stand backwards (its front — +Z — is what a heading, a
  face heading and a link's twist are measured from). A figure without paired left and
  right joints is not turned.
- unit: of metres, centimetres, millimetres, inches and CMU units, the one that makes the rest
  figure's height closest (by ratio) to `TYPICAL_HEIGHT_M`.

The conversion is a proper rotation M taking the file's up to +Y (and, for Z-up, the
file's -Y forward to +Z). Offsets and root positions are multiplied by M; a joint's local
rotation R becomes M R Mᵀ, which for Euler channels is exact: M maps each rotation axis
onto a signed world axis, so the channel letters are renamed and angles negated where
the axis flips (Z-up "ZXY" -> "YXZ" with the Y angle negated, and so on).
"""

from __future__ import annotations

import math

import numpy as np

from .units import FIGURE_UNITS as UNITS

TYPICAL_HEIGHT_M = 1.7
Z_UP_RATIO = 1.5

# file axes -> rotograph axes (rows: rotograph x, y, z); each a rotation (det +1)
UP_MATRICES = {
    "Y": np.eye(3),
    "Z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),  # (x, y, z) -> (x, z, -y)
    "-Y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "X": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-X": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}
UP_CHOICES = ("auto", *UP_MATRICES)


def detect_up(points: np.ndarray) -> str:
    """"Z" or "Y" for rest-pose points (N, 3) in file axes (see the module doc)."""
    points = np.asarray(points, float).reshape(-1, 3)
    if not len(points):
        return "Y"
    ext = np.ptp(points, axis=0)
    return "Z" if ext[2] > Z_UP_RATIO * ext[1] else "Y"


HALF_TURN = np.diag([-1.0, 1.0, -1.0])  # about +Y: facing -Z -> +Z


def faces_back(points: np.ndarray, names: list[str]) -> bool:
    """Whether rest points (N, 3) in rotograph's axes (Y up) show a figure facing -Z: its
    left joints' mean lies on -X of its right joints' (forward = left x up), clearly (the
    forward within 45° of -Z)."""
    from .joint_names import side_and_base

    sides = [side_and_base(n)[0] for n in names]
    left = [p for p, s in zip(points, sides, strict=True) if s == "left"]
    right = [p for p, s in zip(points, sides, strict=True) if s == "right"]
    if not left or not right:
        return False
    forward = np.cross(np.mean(left, axis=0) - np.mean(right, axis=0), [0.0, 1.0, 0.0])
    norm = float(np.hypot(forward[0], forward[2]))
    return norm > 1e-9 and forward[2] < -np.cos(np.pi / 4) * norm


def detect_unit(height: float) -> tuple[str, float]:
    """(name, metres per unit) whose figure height is closest to a person's."""
    if not (math.isfinite(height) and height > 0):
        return "cm", UNITS["cm"]
    name = min(UNITS, key=lambda u: abs(math.log(height * UNITS[u] / TYPICAL_HEIGHT_M)))
    return name, UNITS[name]


def up_matrix(up: str) -> np.ndarray:
    try:
        return UP_MATRICES[up.upper()]
    except KeyError:
        raise ValueError(f"unknown up axis {up!r}; use one of {', '.join(UP_CHOICES)}") from None


def convert_order(order: str, M: np.ndarray) -> tuple[str, np.ndarray]:
    """Euler order letters and per-angle signs of M R Mᵀ for R = Rotation(order, angles)."""
    letters, signs = [], []
    for a in order.upper():
        col = M[:, "XYZ".index(a)]
        k = int(np.argmax(np.abs(col)))
        letters.append("XYZ"[k])
        signs.append(float(np.sign(col[k])))
    return "".join(letters), np.array(signs)
