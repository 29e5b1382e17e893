"""The editing viewers' edits as new param values (display-free): solve overrides from the
3D view, knot offsets and per-key controls from the curves view, path control points.
Each returns a fresh value, written with one SetParam (one undo step)."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from nodegraph.editor.viewers.edits import set_list_item
from nodes.anim.timing import OFFSET_LIMIT


def set_override(overrides: Any, frame: int, link: str, euler_deg: np.ndarray) -> dict[str, Any]:
    """solve.overrides: {frame: {link: [x, y, z]}} Euler offsets in degrees."""
    out = copy.deepcopy(overrides) if isinstance(overrides, dict) else {}
    out.setdefault(str(int(frame)), {})[link] = [round(float(a), 4) for a in euler_deg]
    return out


def add_point(points: Any, p: tuple[float, float]) -> list[list[float]]:
    """Insert a path control point where it lengthens the polyline least."""
    pts = [list(map(float, q)) for q in (points or [])]
    new = [float(p[0]), float(p[1])]
    if len(pts) < 2:
        return pts + [new]
    a = np.array(pts)
    best, where = np.inf, len(pts)
    for i in range(len(pts) + 1):
        trial = np.insert(a, i, new, axis=0)
        length = float(np.linalg.norm(np.diff(trial, axis=0), axis=1).sum())
        if length < best:
            best, where = length, i
    pts.insert(where, new)
    return pts


def move_point(points: Any, index: int, p: tuple[float, float]) -> list[list[float]]:
    pts = [list(map(float, q)) for q in points]
    pts[index] = [float(p[0]), float(p[1])]
    return pts


def delete_point(points: Any, index: int, keep: int = 2) -> list[list[float]]:
    pts = [list(map(float, q)) for q in points]
    if len(pts) > keep:
        del pts[index]
    return pts


def knot_offset(keys: Any, i: int, u: float, limit: float = OFFSET_LIMIT) -> float:
    """The knot offset that puts keyframe i's knot at motion time u: a fraction of the
    half-interval on the side it moved to (timing_curve: knot = key + offset * half)."""
    k = np.asarray(keys, float)
    if not 0 < i < len(k) - 1:
        return 0.0  # the end keys have no knot to move
    d = float(u) - k[i]
    half = 0.5 * ((k[i + 1] - k[i]) if d > 0 else (k[i] - k[i - 1]))
    return float(np.clip(d / half, -limit, limit)) if half > 0 else 0.0


def knot_motion(keys: Any, i: int, offset: float) -> float:
    """Motion time of keyframe i's knot at an offset (the inverse of knot_offset)."""
    k = np.asarray(keys, float)
    half = 0.5 * ((k[i + 1] - k[i]) if offset > 0 else (k[i] - k[i - 1]))
    return float(k[i] + offset * half)


def set_per_key(values: Any, labels: Any, index: int, value: float, n: int,
                neutral: float = 0.0) -> list[float] | dict[str, float]:
    """A per-keyframe control (timing knots/eases) with keyframe `index` set: a
    {keyframe: value} object stays one (keyed by the keyframe's label), else a list of n."""
    if isinstance(values, dict) and values:
        label = list(labels)[index] if index < len(list(labels)) else None
        if label is not None and str(label) != "":
            out = {str(k): v for k, v in values.items()}
            out[str(label)] = float(value)
            return out
        # an unlabelled key cannot be named in the object form: switch to the list form
        names = [str(lb) if lb is not None else None for lb in labels]
        values = [float(values.get(nm, neutral)) if nm is not None else neutral
                  for nm in names[:n]]
    return set_list_item(values, index, value, n, neutral)
