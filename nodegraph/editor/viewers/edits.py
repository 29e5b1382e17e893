"""Viewer edits as new param values (display-free); the editor writes them with set_param.

Each returns a fresh JSON value, so the engine's SetParam command can undo it."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

TRACE_FORMAT = "rotograph.trace"


def trace_param(node_type: Any) -> str | None:
    """The json param holding a node's inline stick trace (widget 'trace', else by name)."""
    params = [p for p in node_type.params if p.type == "json"]
    for p in params:
        if p.widget == "trace":
            return p.name
    for p in params:
        if p.name in ("trace", "keys", "keyframes", "json"):
            return p.name
    return None


def empty_trace(views: dict[str, tuple[int, int]], skeleton: str = "") -> dict[str, Any]:
    return {"format": TRACE_FORMAT, "version": 1, "skeleton": skeleton,
            "views": {v: {"source": "", "size": list(s)} for v, s in views.items()},
            "keyframes": []}


def set_segment(doc: Any, frame: int, view: str, link: str, seg: np.ndarray,
                views: dict[str, tuple[int, int]] | None = None) -> dict[str, Any]:
    """The trace document with one link's segment (2, 2) set at a keyframe (made if new)."""
    out = copy.deepcopy(doc) if isinstance(doc, dict) and doc else empty_trace(views or {})
    keys = out.setdefault("keyframes", [])
    key = next((k for k in keys if int(k.get("frame", -1)) == int(frame)), None)
    if key is None:
        key = {"frame": int(frame), "segments": {}, "twist": {}, "root": {}}
        keys.append(key)
        keys.sort(key=lambda k: int(k["frame"]))
    seg_list = [[float(seg[0][0]), float(seg[0][1])], [float(seg[1][0]), float(seg[1][1])]]
    key.setdefault("segments", {}).setdefault(view, {})[link] = seg_list
    prov = key.get("provenance", {}).get(view, {})
    prov.pop(link, None)  # a drawn segment is traced, not a suggestion
    if views:
        for v, size in views.items():
            out.setdefault("views", {}).setdefault(v, {"source": "", "size": list(size)})
    return out


def accept_suggestions(doc: Any, frame: int) -> dict[str, Any]:
    """Mark every interpolated/tracked segment of a keyframe as traced (Enter)."""
    out = copy.deepcopy(doc)
    for key in out.get("keyframes", []):
        if int(key.get("frame", -1)) == int(frame):
            key.pop("provenance", None)
    return out


def set_twist(doc: Any, frame: int, link: str, degrees: float) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    for key in out.get("keyframes", []):
        if int(key.get("frame", -1)) == int(frame):
            key.setdefault("twist", {})[link] = float(degrees)
    return out


def set_override(overrides: Any, frame: int, link: str, euler_deg: np.ndarray) -> dict[str, Any]:
    """solve.overrides: {frame: {link: [x, y, z]}} Euler offsets in degrees."""
    out = copy.deepcopy(overrides) if isinstance(overrides, dict) else {}
    out.setdefault(str(int(frame)), {})[link] = [round(float(a), 4) for a in euler_deg]
    return out


def set_list_item(values: Any, index: int, value: float, n: int,
                  neutral: float = 1.0) -> list[float]:
    """A per-interval list (timing slopes) with one entry set, padded to n with `neutral`."""
    out = [float(v) for v in (values or [])] if isinstance(values, list) else []
    out += [neutral] * (n - len(out))
    out[index] = float(value)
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


def nearest(points: np.ndarray, p: np.ndarray, radius: float) -> int | None:
    """Index of the point nearest p within radius, else None."""
    pts = np.asarray(points, float).reshape(-1, 2)
    if not len(pts):
        return None
    d = np.linalg.norm(pts - np.asarray(p, float), axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= radius else None


KNOT_LIMIT = 0.95  # nodes/editing/timing_curve.py OFFSET_LIMIT: |offset| of the half-interval


def knot_offset(keys: Any, i: int, u: float, limit: float = KNOT_LIMIT) -> float:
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


# --- curve params ([x, y] points, e.g. editing.exaggerate's factor over time) -------------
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
