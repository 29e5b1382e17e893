"""Generic viewer edits as new param values (display-free): per-index lists, picking the
nearest point, and `curve` params ([x, y] points). The editor writes them with set_param.

Each returns a fresh JSON value, so the engine's SetParam command can undo it."""

from __future__ import annotations

from typing import Any

import numpy as np


def set_list_item(values: Any, index: int, value: float, n: int,
                  neutral: float = 1.0) -> list[float]:
    """A per-interval list with one entry set, padded to n with `neutral`."""
    out = [float(v) for v in (values or [])] if isinstance(values, list) else []
    out += [neutral] * (n - len(out))
    out[index] = float(value)
    return out


def nearest(points: np.ndarray, p: np.ndarray, radius: float) -> int | None:
    """Index of the point nearest p within radius, else None."""
    pts = np.asarray(points, float).reshape(-1, 2)
    if not len(pts):
        return None
    d = np.linalg.norm(pts - np.asarray(p, float), axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= radius else None


# --- curve params ([x, y] points, e.g. an effect's factor over time) -------------
CURVE_GAP = 1e-3  # dragged points keep this far from their neighbours (distinct x)


def curve_points(value: Any) -> list[list[float]]:
    """A curve param's points as [x, y] floats, sorted by x (bad entries dropped)."""
    pts = []
    for q in value or []:
        try:
            pts.append([float(q[0]), float(q[1])])
        except (TypeError, ValueError, IndexError):
            continue
    return sorted(pts, key=lambda p: p[0])


def curve_add(points: Any, default_y: float = 1.0) -> list[list[float]]:
    """One more point: in the middle of the widest x gap, on the polyline; an empty curve
    gets the two ends of 0..1."""
    pts = curve_points(points)
    if not pts:
        return [[0.0, default_y], [1.0, default_y]]
    if len(pts) == 1:
        x, y = pts[0]
        return [pts[0], [x + 1.0, y]] if x < 1.0 else [[x - 1.0, y], pts[0]]
    gaps = [b[0] - a[0] for a, b in zip(pts[:-1], pts[1:], strict=True)]
    i = int(np.argmax(gaps))
    a, b = pts[i], pts[i + 1]
    pts.insert(i + 1, [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
    return pts


def curve_remove(points: Any, index: int) -> list[list[float]]:
    pts = curve_points(points)
    if 0 <= index < len(pts):
        del pts[index]
    return pts


def curve_move(points: Any, index: int, p: tuple[float, float]) -> list[list[float]]:
    """Point `index` moved to p, its x kept between its neighbours' (the order holds)."""
    pts = curve_points(points)
    x = float(p[0])
    if index > 0:
        x = max(x, pts[index - 1][0] + CURVE_GAP)
    if index < len(pts) - 1:
        x = min(x, pts[index + 1][0] - CURVE_GAP)
    pts[index] = [round(x, 4), round(float(p[1]), 4)]
    return pts
