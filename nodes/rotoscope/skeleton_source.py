"""Skeleton sources — node `rotoscope.skeleton`: the default humanoid or a BVH hierarchy.

An imported skeleton is mapped onto what an animator can trace:
- a joint whose bone to its tip has zero length is not a link (Skeleton.links skips it);
- a joint with no motion in the file (every rotation channel constant) is not traced: it
  stays at its rest rotation. A constant non-zero rotation on a leaf is frozen into its end
  site so the figure keeps the file's shape; on an inner joint it is dropped and reported;
- near-vertical upward links (within 30° of +Y at rest: pelvis, spine, neck, head) take a
  hand-entered twist, as in the thesis.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim.motion import Clip
from nodes.anim.skeleton import Skeleton, humanoid17

MOTION_TOL_DEG = 1e-3  # peak-to-peak below this is "no motion"
TWIST_CONE_DEG = 30.0  # links this close to straight up take a hand-entered twist


def traceable_mapping(skeleton: Skeleton, clip: Clip | None = None
                      ) -> tuple[Skeleton, Clip | None, dict[str, Any]]:
    """Mark untraceable joints; returns the mapped skeleton, the clip re-expressed on it
    (frozen joints at rest) and a report {traced, not_traced: {joint: reason}, twist_links}."""
    reasons: dict[str, str] = {}
    frozen: dict[int, np.ndarray] = {}
    joints = list(skeleton.joints)
    lengths = np.linalg.norm(skeleton.tip_offsets, axis=1)
    has_children = {j.parent for j in joints}
    for i, j in enumerate(joints):
        if lengths[i] < 1e-9:
            reasons[j.name] = "zero-length bone"
        if clip is None or not len(clip.channels):
            continue
        ch = clip.channels[:, i]
        if np.ptp(ch, axis=0).max() < MOTION_TOL_DEG:
            reasons.setdefault(j.name, "no motion in the file")
            const = ch[0]
            if np.abs(const).max() > MOTION_TOL_DEG:
                if i in has_children:
                    reasons[j.name] += f" (constant rotation {np.round(const, 2).tolist()} dropped)"
                else:
                    frozen[i] = const
    for i, j in enumerate(joints):
        kw: dict[str, Any] = {}
        if j.name in reasons:
            kw["traceable"] = False
        if i in frozen and j.end_site is not None:
            r = Rotation.from_euler(j.order, frozen[i], degrees=True)
            kw["end_site"] = tuple(float(v) for v in r.apply(j.end_site))
        if lengths[i] > 1e-9 and j.name not in reasons:
            up = skeleton.tip_offsets[i][1] / lengths[i]
            kw["twist_link"] = bool(up > np.cos(np.deg2rad(TWIST_CONE_DEG))) or j.twist_link
        joints[i] = dataclasses.replace(j, **kw)
    mapped = Skeleton(name=skeleton.name, joints=tuple(joints), unit_scale=skeleton.unit_scale)
    new_clip = None
    if clip is not None:
        channels = clip.channels.copy()
        for i in frozen:
            channels[:, i] = 0.0
        new_clip = Clip(mapped, clip.fps, clip.root, channels)
    report = {"skeleton": mapped.name, "joints": len(mapped), "traced": mapped.links,
              "not_traced": reasons,
              "twist_links": [j.name for j in mapped.joints if j.twist_link and j.traceable]}
    return mapped, new_clip, report


def load_skeleton(source: str, file: str = "", scale: float = 0.0
                  ) -> tuple[Skeleton, dict[str, Any]]:
    """`source` "humanoid17" or "bvh" (with `file`; `scale` metres per unit, 0 = cm)."""
    if source == "humanoid17":
        sk, _, report = traceable_mapping(humanoid17())
        return sk, report
    from nodes.anim.bvh import read_bvh

    sk, clip = read_bvh(file, scale=scale or None)
    mapped, _, report = traceable_mapping(sk, clip)
    return mapped, report


# --- node ------------------------------------------------------------------

def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    from nodegraph import NodeError

    if params["source"] == "bvh" and not params["file"]:
        raise NodeError("source 'bvh' needs a BVH file")
    try:
        sk, report = load_skeleton(params["source"], params["file"], float(params["scale"]))
    except (OSError, ValueError) as exc:
        raise NodeError(f"cannot import skeleton: {exc}") from exc
    return {"skeleton": sk, "report": report}


def _node_types() -> list:
    from nodegraph import NodeType, Output, Param, file_identity

    return [NodeType(
        name="rotoscope.skeleton", category="rotoscope",
        doc="The articulated figure: the default 17-link humanoid or any BVH hierarchy, "
            "mapped to traceable links (zero-length or motionless joints are not traced).",
        inputs=(),
        outputs=(Output("skeleton", "skeleton"), Output("report", "report")),
        params=(
            Param("source", "choice", "humanoid17", choices=("humanoid17", "bvh")),
            Param("file", "path", "", widget="file", doc="BVH file (source 'bvh')"),
            Param("scale", "float", 0.0, min=0.0, max=100.0,
                  doc="metres per BVH unit; 0 = centimetres (CMU walk_05_01: 0.056444)"),
        ),
        compute=_compute,
        fingerprint=lambda params: file_identity(params["file"]),
    )]


NODE_TYPES = _node_types()
