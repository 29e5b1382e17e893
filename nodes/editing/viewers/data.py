"""Drawable geometry of the editing stage's values, for its viewers (display-free).

Figures come from the packs' own forward kinematics (nodes.anim.motion); timing curves,
paths and footprints are read through the attributes their types expose."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from nodes.anim.motion import forward_kinematics


@dataclass
class Figure:
    """Joint positions per displayed frame and the bones joining them."""

    frames: list[int]
    positions: np.ndarray  # (K, J, 3) metres
    parents: np.ndarray  # (J,) parent index, -1 for the root
    names: list[str]
    keyed: bool = True  # keyframe poses (limb tweaks apply) rather than a dense clip


def figure_of(value: Any) -> Figure | None:
    """A Figure from a PoseSet, a Keyed/mapping of Poses, or a Clip; None otherwise."""
    if value is None:
        return None
    skel = getattr(value, "skeleton", None)
    if skel is None and isinstance(value, Mapping):
        skel = getattr(value, "meta", None)
        if not hasattr(skel, "parents"):
            first = next(iter(value.values()), None)
            skel = getattr(first, "skeleton", None)
    if skel is None or not hasattr(skel, "parents"):
        return None
    names = list(getattr(skel, "names", []))
    parents = np.asarray(skel.parents)
    if hasattr(value, "channels") and hasattr(value, "positions"):  # a Clip
        pos = np.asarray(value.positions(), float)
        return Figure(list(range(pos.shape[0])), pos, parents, names, keyed=False)
    if isinstance(value, Mapping):
        frames = sorted(int(k) for k in value)
        if not frames:
            return None
        if hasattr(value, "positions"):
            pos = np.asarray(value.positions(), float)
        else:
            roots = np.array([value[k].root for k in frames], float).reshape(-1, 3)
            quats = np.array([value[k].quats for k in frames], float)
            pos = np.asarray(forward_kinematics(skel, roots, quats), float)
        return Figure(frames, pos, parents, names)
    return None


@dataclass
class ChannelCurves:
    times: np.ndarray  # (F,) seconds
    channels: np.ndarray  # (F, J, 3) degrees
    names: list[str]


def clip_curves(value: Any) -> ChannelCurves | None:
    ch = getattr(value, "channels", None)
    if ch is None or getattr(value, "skeleton", None) is None:
        return None
    ch = np.asarray(ch, float)
    fps = float(getattr(value, "fps", 30.0))
    return ChannelCurves(np.arange(ch.shape[0]) / fps, ch, list(value.skeleton.names))


@dataclass
class TimingPlot:
    t: np.ndarray  # output seconds
    u: np.ndarray  # motion seconds
    knot_t: np.ndarray  # output time of each keyframe knot (Fig. 5.2 boxes)
    knot_u: np.ndarray
    labels: list[str]
    slopes: list[float]
    ticks: np.ndarray  # motion time of each output frame (the spacing chart)
    keys: np.ndarray | None = None  # motion time of each keyframe (knots move around them)
    key_labels: tuple[Any, ...] = ()  # the curve's own labels (None for unlabelled keys)


def timing_plot(value: Any) -> TimingPlot | None:
    """Plot data of a timing value on its own clock (output -> this node's motion clock,
    the clock its knots live on; an inner re-timing is not applied)."""
    if not (hasattr(value, "evaluate") and hasattr(value, "knot_times")):
        return None
    ev = getattr(value, "evaluate_own", value.evaluate)
    t = np.asarray(value.times, float)
    u = np.asarray(ev(t), float)
    dense = np.linspace(0.0, float(t[-1]) if len(t) else 0.0, max(200, len(t) * 4))
    raw_labels = tuple(getattr(value, "labels", ()))
    labels = [str(lb) if lb is not None else "" for lb in raw_labels]
    knot_t = np.asarray(value.knot_times, float)
    keys = getattr(value, "motion_keys", None)
    return TimingPlot(dense, np.asarray(ev(dense), float), knot_t,
                      np.asarray(getattr(value, "knot_motion", ev(knot_t)), float),
                      labels, [float(s) for s in getattr(value, "slopes", ())], u,
                      None if keys is None else np.asarray(keys, float), raw_labels)


def path_polyline(value: Any, n: int = 200) -> tuple[np.ndarray, np.ndarray] | None:
    """(curve (n, 2) [x, z], control points (N, 2)) of a path value."""
    if not hasattr(value, "evaluate") or not hasattr(value, "points"):
        return None
    curve = np.asarray(value.evaluate(np.linspace(0.0, 1.0, n)), float).reshape(n, -1)[:, :2]
    return curve, np.asarray(value.points, float).reshape(-1, 2)


def footprint_points(value: Any) -> np.ndarray:
    """(N, 2) ground [x, z] of footprints: a list (or an object's .prints) of arrays or of
    objects/dicts with a position ([x, z], or [x, y, z])."""
    items = getattr(value, "prints", value)
    try:
        items = list(items or ())
    except TypeError:
        return np.zeros((0, 2))
    pts = []
    for fp in items:
        p = getattr(fp, "position", fp)
        if isinstance(fp, Mapping):
            p = fp.get("position", fp.get("pos"))
        try:
            a = np.asarray(p, float).ravel()
        except (TypeError, ValueError):
            continue
        if a.size >= 3:
            pts.append([a[0], a[2]])
        elif a.size == 2:
            pts.append(a)
    return np.array(pts, float).reshape(-1, 2)


def frame_rate(value: Any) -> float | None:
    """A value's own frames per second (a clip, footage), if it has one."""
    fps = getattr(value, "fps", None)
    try:
        return float(fps) if fps and float(fps) > 0 else None
    except (TypeError, ValueError):
        return None
