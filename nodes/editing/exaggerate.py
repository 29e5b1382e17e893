"""Exaggerate motion (thesis §5.3): scale channel values about a centre.

The thesis multiplies the spline value by a scalar at each time step, about one axis, for
one joint or all of them at once: hip sway widens and the chest, shoulders and head follow
in a chain balance reaction; stride lengthens or shortens. Here the centre can be zero, the
rest pose or the channel's mean (so a sway widens without drifting), and the factor can
itself be a curve over time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.interpolate import PchipInterpolator

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip
from nodes.anim.channels import select_joints

AXES = ("x", "y", "z", "all")
CENTRES = ("mean", "zero", "rest")
CURVE_TIMES = ("normalised", "frames")


def factor_over_time(n_frames: int, factor: float, curve: Sequence[Sequence[float]] = (),
                     curve_time: str = "normalised") -> np.ndarray:
    """(F,) factor per frame: constant, or a monotone-cubic (PCHIP, no overshoot) curve
    through [t, factor] points, t in 0..1 of the clip or in frames; held beyond its ends."""
    if not curve:
        return np.full(n_frames, float(factor))
    pts = sorted((float(t), float(f)) for t, f in curve)
    t = np.array([p[0] for p in pts])
    f = np.array([p[1] for p in pts])
    if np.any(np.diff(t) <= 0):
        raise ValueError("factor curve points need distinct times")
    x = np.arange(n_frames, dtype=float)
    if curve_time == "normalised":
        x = x / max(n_frames - 1, 1)
    elif curve_time != "frames":
        raise ValueError(f"unknown curve time {curve_time!r} (one of {', '.join(CURVE_TIMES)})")
    if len(t) == 1:
        return np.full(n_frames, f[0])
    return PchipInterpolator(t, f, extrapolate=False)(np.clip(x, t[0], t[-1]))


def channel_mask(clip: Clip, axis: str, joints: str) -> np.ndarray:
    """(J, 3) bool: the channels of the chosen joints about the chosen axis (each joint's
    channel order says which of its three columns that axis is)."""
    if axis not in AXES:
        raise ValueError(f"unknown axis {axis!r} (one of {', '.join(AXES)})")
    mask = np.zeros((len(clip.skeleton), 3), dtype=bool)
    for j in select_joints(clip.skeleton, joints):
        if axis == "all":
            mask[j] = True
        else:
            mask[j, clip.skeleton.joints[j].order.upper().index(axis.upper())] = True
    return mask


def exaggerate_clip(clip: Clip, factor: float | np.ndarray = 1.5, axis: str = "z",
                    joints: str = "", centre: str = "mean", include_root: bool = False,
                    ) -> Clip:
    """Each chosen channel v becomes c + k (v - c), k the factor (scalar or per frame)."""
    if centre not in CENTRES:
        raise ValueError(f"unknown centre {centre!r} (one of {', '.join(CENTRES)})")
    k = np.broadcast_to(np.asarray(factor, float), (clip.n_frames,))
    mask = channel_mask(clip, axis, joints)
    ch = clip.channels
    # The rest pose is zero rotation on every joint, so for channels 'rest' is zero.
    c_rot = ch.mean(axis=0) if centre == "mean" else np.zeros(ch.shape[1:])
    scaled = c_rot + k[:, None, None] * (ch - c_rot)
    channels = np.where(mask[None], scaled, ch)
    root = clip.root
    if include_root:
        axes = [0, 1, 2] if axis == "all" else ["xyz".index(axis)]
        c_root = {"mean": root.mean(axis=0), "zero": np.zeros(3),
                  "rest": clip.skeleton.rest_positions[0]}[centre]
        root = root.copy()
        root[:, axes] = c_root[axes] + k[:, None] * (root[:, axes] - c_root[axes])
    return clip.replace(root=root, channels=channels)


# --- node -----------------------------------------------------------------------------------

def _compute(ctx: Context, inputs: dict, params: dict) -> dict:
    clip = inputs["clip"]
    try:
        k = factor_over_time(clip.n_frames, params["factor"], params["curve"] or [],
                             params["curve_time"])
        out = exaggerate_clip(clip, k, params["axis"], params["joints"], params["centre"],
                              params["include_root"])
    except (ValueError, TypeError) as exc:
        raise NodeError(str(exc)) from None
    files: list[str] = []
    if params["plot"]:
        from .curve_plots import plot_channels

        mask = channel_mask(clip, params["axis"], params["joints"])
        with ctx.outputs() as written:
            plot_channels(clip, out, mask,
                          written.temp(written.path(f"{ctx.node_id}_exaggerate", ".png")),
                          title=f"exaggerate x{params['factor']:g} about {params['centre']}")
        files = written.files
    return {"clip": out, "files": files}


EXAGGERATE = NodeType(
    name="editing.exaggerate",
    category="editing",
    doc="Multiply channel values about a centre, about one axis of the chosen joints or all "
        "of them (hip sway, stride); the factor may be a curve over time (thesis §5.3).",
    inputs=(Input("clip", "clip", doc="motion to exaggerate"),),
    outputs=(Output("clip", "clip"),
             Output("files", "files", doc="the PNG picture, when `plot` is on")),
    params=(
        Param("factor", "float", 1.5, min=0.0, max=5.0, widget="slider",
              doc="multiplier (ignored when the curve has points)"),
        Param("axis", "choice", "z", choices=AXES,
              doc="which of each joint's channels (by its channel order); all = all three"),
        Param("joints", "str", "", doc="comma-separated joint names or globs; empty = all"),
        Param("centre", "choice", "mean", choices=CENTRES,
              doc="scale about the channel's mean, zero, or the rest pose"),
        Param("curve", "curve", [], doc="factor over time: [t, factor] points"),
        Param("curve_time", "choice", "normalised", choices=CURVE_TIMES,
              doc="curve t in 0..1 of the clip, or in output frames"),
        Param("include_root", "bool", False, doc="scale the root translation on that axis too"),
        Param("plot", "bool", False, doc="write a PNG of the channels before/after"),
    ),
    compute=_compute, writes_files=lambda p: p["plot"],
    bypass={"clip": "clip"},
)

NODE_TYPES = [EXAGGERATE]
