"""The `path` port value: a ground path Q(u) through control points [x, z] on the floor (a
uniform cubic B-spline, the thesis's default, or a Catmull-Rom spline through the points),
and its arclength parameterisation (thesis §4.4)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, CubicHermiteSpline, make_interp_spline

BSPLINE, CATMULL_ROM = "bspline", "catmull_rom"
CHORD, FORWARD = "chord_length", "forward_difference"


@dataclass(frozen=True, eq=False)
class Path:
    """A ground path Q(u), u in [0, 1], from control points [x, z] (metres)."""

    points: np.ndarray  # (N, 2) control points [x, z]
    kind: str = BSPLINE
    closed: bool = False

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] < 2:
            raise ValueError(f"a path needs at least 2 control points, got {pts.shape[0]}")
        if self.closed and pts.shape[0] < 3:
            raise ValueError("a closed path needs at least 3 control points")
        if not np.all(np.isfinite(pts)):
            raise ValueError("path control points must be finite")
        if self.kind not in (BSPLINE, CATMULL_ROM):
            raise ValueError(f"path kind must be {BSPLINE!r} or {CATMULL_ROM!r}, got {self.kind!r}")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)

    @staticmethod
    def from_json(points: Any, kind: str = BSPLINE, closed: bool = False) -> Path:
        """From the `points` param: a list of [x, z] pairs."""
        try:
            pts = np.array(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"path points must be [x, z] pairs, got {points!r}") from None
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"path points must be a list of [x, z] pairs, got shape {pts.shape}")
        return Path(pts, kind, closed)

    def to_json(self) -> dict:
        return {"points": self.points.tolist(), "kind": self.kind, "closed": self.closed}

    def content_key(self) -> bytes:
        return repr(self.to_json()).encode()

    @cached_property
    def _spline(self) -> tuple[Any, float]:
        """(scipy piecewise curve of the raw parameter, raw parameter span)."""
        return (_bspline(self.points, self.closed) if self.kind == BSPLINE
                else _catmull_rom(self.points, self.closed))

    def evaluate(self, u: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Q(u) (or its derivative with respect to u) for u in [0, 1]: (..., 2)."""
        curve, span = self._spline
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        value = curve(u * span, nu=derivative) if derivative else curve(u * span)
        return value * span**derivative


def _bspline(points: np.ndarray, closed: bool) -> tuple[BSpline, float]:
    n = points.shape[0]
    if closed:
        # Periodic uniform cubic: wrap the first three control points, uniform knots.
        coef = np.vstack([points, points[:3]])
        knots = np.arange(n + 7, dtype=np.float64) - 3.0
        return BSpline(knots, coef, 3, extrapolate="periodic"), float(n)
    k = min(3, n - 1)
    # Clamped uniform knots: the curve starts at the first point and ends at the last.
    inner = np.arange(1, n - k, dtype=np.float64)
    span = float(n - k)
    knots = np.concatenate([np.zeros(k + 1), inner, np.full(k + 1, span)])
    return BSpline(knots, points, k), span


def _catmull_rom(points: np.ndarray, closed: bool) -> tuple[CubicHermiteSpline, float]:
    # Catmull-Rom is the cubic Hermite spline whose tangents are half the neighbour chords.
    if closed:
        pts = np.vstack([points, points[:1]])
        tang = 0.5 * (np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0))
        tang = np.vstack([tang, tang[:1]])
    else:
        pts = points
        tang = np.empty_like(pts)
        tang[1:-1] = 0.5 * (pts[2:] - pts[:-2])
        tang[0] = pts[1] - pts[0]
        tang[-1] = pts[-1] - pts[-2]
    x = np.arange(pts.shape[0], dtype=np.float64)
    return CubicHermiteSpline(x, pts, tang), float(pts.shape[0] - 1)


@dataclass(frozen=True, eq=False)
class ArclengthMap:
    """Position and unit tangent on a path at given arclengths s (metres from its start)."""

    path: Path
    method: str = CHORD
    samples: int = 2048

    def __post_init__(self) -> None:
        if self.method not in (CHORD, FORWARD):
            raise ValueError(f"arclength method must be {CHORD!r} or {FORWARD!r}")
        if self.samples < 8:
            raise ValueError("arclength tables need at least 8 samples")

    @cached_property
    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward differencing: u_j, Q(u_j) and s_j = sum of |Q(u_j) - Q(u_j-1)|."""
        u = np.linspace(0.0, 1.0, self.samples)
        q = self.path.evaluate(u)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        return u, q, s

    @property
    def length(self) -> float:
        return float(self.table[2][-1])

    @cached_property
    def _chord_curve(self) -> BSpline:
        # Guenter & Parent's chord-length reparameterisation: knots proliferated so the
        # speed is nearly constant between them; the curve's parameter is then arclength.
        _, q, s = self.table
        keep = np.concatenate([[True], np.diff(s) > 1e-12])  # drop repeated points
        return make_interp_spline(s[keep], q[keep], k=3)

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (M, 2), unit tangents (M, 2)) at arclengths s (clipped to the path)."""
        s = np.clip(np.asarray(s, dtype=np.float64).ravel(), 0.0, self.length)
        if self.method == CHORD:
            curve = self._chord_curve
            pos, tan = curve(s), curve(s, nu=1)
        else:
            u_tab, _, s_tab = self.table
            u = np.interp(s, s_tab, u_tab)  # u = A^-1(s) by table lookup
            pos, tan = self.path.evaluate(u), self.path.evaluate(u, derivative=1)
        norm = np.linalg.norm(tan, axis=1, keepdims=True)
        return pos, tan / np.where(norm > 1e-12, norm, 1.0)
