"""Bounding-volume scale — node `rotoscope.bounding_volume_scale` (thesis §3.2.1–3.2.2).

Per keyframe, the configured (solved) figure's bounding volume is compared with the
actor's in the view frame; the ratio (view units per metre) scales view coordinates to
world units and places the figure's root. Both volumes are axis-aligned boxes around the
same points — the joint and tip of every link traced at that keyframe — so analogous
volumes are compared, as the thesis asks. The ratio is that of the boxes' diagonals: a
linear measure of the same box that stays defined when a pose is flat (a box volume of
zero would make the cube-root ratio meaningless).

Mode `fixed` uses one scale for the whole clip (`units_per_m`, e.g. the actor's known
height in pixels over the figure's height). Metric segments (perspective / calibrated
triangulation) already carry the root in metres: the pose passes through and the ratio is
only reported (≈ 1 when the skeleton's proportions match the actor's).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from nodegraph import LOCAL, Input, NodeType, Output, Param
from nodes.anim.motion import Pose, forward_kinematics
from nodes.anim.segments import Segments3D

from .analytic_solve import Observations, observations, plan_for, root_positions


def _diagonal(points: np.ndarray) -> float:
    if len(points) < 2:
        return float("nan")
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


Figure = tuple[np.ndarray, np.ndarray]  # (J, 3) joints and (J, 3) tips of one pose


def pose_figure(pose: Pose) -> Figure:
    joints, tips = forward_kinematics(pose.skeleton, pose.root, pose.quats, with_tips=True)
    return joints[0], tips[0]


def pose_figures(poses: Sequence[Pose]) -> list[Figure]:
    """`pose_figure` of each pose, bit for bit (`forward_kinematics` places a frame the
    same whatever frames it places with it): all poses of one skeleton in one pass."""
    out: list[Figure | None] = [None] * len(poses)
    groups: dict[int, list[int]] = {}
    for i, pose in enumerate(poses):
        groups.setdefault(id(pose.skeleton), []).append(i)
    for idx in groups.values():
        sk = poses[idx[0]].skeleton
        joints, tips = forward_kinematics(sk, np.array([poses[i].root for i in idx]),
                                          np.array([poses[i].quats for i in idx]),
                                          with_tips=True)
        for n, i in enumerate(idx):
            out[i] = (joints[n], tips[n])
    return out  # type: ignore[return-value]


def figure_points(pose: Pose, links: Sequence[str], figure: Figure | None = None
                  ) -> np.ndarray:
    """(2n, 3) joints and tips of the named links in the solved pose (metres); `figure`:
    the pose's forward kinematics when already made."""
    sk = pose.skeleton
    joints, tips = figure if figure is not None else pose_figure(pose)
    idx = [sk.index(n) for n in links]
    return np.concatenate([joints[idx], tips[idx]])


def actor_points(seg: Segments3D, links: Sequence[str]) -> np.ndarray:
    return np.concatenate([seg.segments[n] for n in links]) if links else np.zeros((0, 3))


def volume_ratio(pose: Pose, seg: Segments3D, figure: Figure | None = None) -> float:
    """View units per metre at this keyframe (NaN when fewer than one link is traced)."""
    links = [n for n in pose.skeleton.links if n in seg.segments]
    return _diagonal(actor_points(seg, links)) / _diagonal(figure_points(pose, links, figure))


def _scaled(obs: Observations, scale: float) -> Observations:
    return replace(obs, starts=obs.starts / scale, ends=obs.ends / scale,
                   root=obs.root / scale, metric=True)


def place_root(pose: Pose, seg: Segments3D, mode: str = "per_keyframe",
               units_per_m: float = 0.0, figure: Figure | None = None
               ) -> tuple[Pose, dict[str, Any]]:
    """Scale the view frame to world units and move the root there; returns the placed
    pose and {scale, root, ratio}. Metric segments pass through. `figure`: the pose's
    forward kinematics when already made (`pose_figures`)."""
    ratio = volume_ratio(pose, seg, figure)
    info: dict[str, Any] = {"ratio": ratio, "units": seg.units}
    if seg.units != "px":
        info.update(scale=1.0, root=pose.root.tolist())
        return pose, info
    scale = float(units_per_m) if mode == "fixed" else ratio
    if not np.isfinite(scale) or scale <= 0:
        info.update(scale=None, root=pose.root.tolist(), note="no scale: root left at rest")
        return pose, info
    plan = plan_for(pose.skeleton)
    obs = _scaled(observations(plan, [seg]), scale)
    rel = root_positions(plan, obs, pose.quats[None, 0], np.full((1, 3), np.nan))[0]
    if np.isnan(rel).any():
        info.update(scale=scale, root=pose.root.tolist(), note="no root mark or root link")
        return pose, info
    root = seg.origin + rel  # the view frame is centred on the focal point
    info.update(scale=scale, root=root.tolist())
    return Pose(pose.skeleton, pose.frame, root, pose.quats, dict(pose.provenance)), info


def fixed_scale_from_height(actor_height_units: float, figure_height_m: float) -> float:
    """Units per metre from the actor's height in the view frame and the figure's height."""
    return float(actor_height_units) / float(figure_height_m)


# --- node ------------------------------------------------------------------

def _key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    pose, seg = inputs["poses"], inputs["segments"]
    if seg is None:
        return {"poses": pose, "entries": None}
    placed, info = place_root(pose, seg, params["mode"], params["units_per_m"])
    return {"poses": placed, "entries": info}


def _keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: the same per key, the poses' forward kinematics made in one pass."""
    poses, segs = inputs["poses"], inputs["segments"]
    placed = [k for k in keys if segs is not None and segs.get(k) is not None]
    figures = dict(zip(placed, pose_figures([poses[k] for k in placed]), strict=True))
    out = {}
    for k in keys:
        if k not in figures:
            out[k] = {"poses": poses[k], "entries": None}
            continue
        pose, info = place_root(poses[k], segs[k], params["mode"], params["units_per_m"],
                                figures[k])
        out[k] = {"poses": pose, "entries": info}
    return out


def _finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    # The report is made of each key's entry as computed with its pose (placing a root
    # again here was half the node's time, and serial when the keys run in chunks).
    entries = keyed["entries"]
    per_key = {int(k): entries[k] for k in inputs["poses"] if entries.get(k) is not None}
    ratios = [v["ratio"] for v in per_key.values() if np.isfinite(v["ratio"])]
    return {"report": {"mode": params["mode"], "per_key": per_key,
                       "ratio_median": float(np.median(ratios)) if ratios else None,
                       "ratio_min": float(np.min(ratios)) if ratios else None,
                       "ratio_max": float(np.max(ratios)) if ratios else None}}


BOUNDING_VOLUME_SCALE = NodeType(
    name="rotoscope.bounding_volume_scale", category="rotoscope",
    doc="Scale the view frame to world units by comparing the solved figure's bounding "
        "volume with the actor's at each keyframe, and place the root (thesis §3.2.1).",
    inputs=(Input("poses", "poseset", keyed=True),
            Input("segments", "segments3d", keyed=True)),
    outputs=(Output("poses", "poseset"),
             Output("entries", "scale_entries", doc="each keyframe's report entry (internal)"),
             Output("report", "report", keyed=False)),
    params=(
        Param("mode", "choice", "per_keyframe", choices=("per_keyframe", "fixed"),
              doc="per_keyframe: ratio at each key; fixed: one scale for the clip"),
        Param("units_per_m", "float", 0.0, min=0.0, max=1e6,
              doc="fixed mode: view units (pixels) per metre"),
    ),
    keying=LOCAL, compute_key=_key, compute_keys=_keys, finish=_finish,
    bypass={"poses": "poses"},
)


NODE_TYPES = [BOUNDING_VOLUME_SCALE]
PORT_TYPES = [("scale_entries", None)]
