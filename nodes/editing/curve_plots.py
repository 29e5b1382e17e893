"""Pictures of the editing curves (PNG, for the command line and reports).

matplotlib is imported inside the functions (the registry imports every node module at
start-up) and used through its object API with the Agg canvas: no pyplot global state.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from nodes.anim import Clip
    from nodes.anim.timing import TimingCurve

    from .fine_tune import FineTuneResult


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | os.PathLike) -> Path:
    """Write atomically: a failed render never leaves half a PNG over the old one."""
    from nodegraph.fileio import atomic_open

    path = Path(path)
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png")
    return path


def _label(lb: int | None, i: int) -> str:
    return str(lb) if lb is not None else ("start" if i == 0 else "end")


def plot_timing_curve(curve: TimingCurve, path: str | os.PathLike, title: str = "") -> Path:
    """Fig. 5.2 redrawn: (a) the timing curve with its keyframe knot boxes, (b) the knot
    spacing curve, (c) the spacing chart: one tick per output frame along the motion."""
    fps = curve.fps
    fig = _figure(10, 8)
    ax, kx, sx = (fig.add_subplot(3, 1, i, **({"sharex": None} if i == 1 else {}))
                  for i in (1, 2, 3))
    ax.set_position([0.08, 0.42, 0.88, 0.52])
    kx.set_position([0.08, 0.24, 0.88, 0.12])
    sx.set_position([0.08, 0.06, 0.88, 0.10])
    t = np.linspace(0.0, curve.duration, max(400, curve.n_frames * 4))
    u = curve.evaluate_own(t)
    mfps = fps  # the timing node re-times at the clip's own frame rate
    rate = curve.motion_duration / max(curve.duration, 1e-12)
    ax.plot(t * fps, t * rate * mfps, ls="--", lw=0.8, color="0.6", label="identity")
    ax.plot(t * fps, u * mfps, color="C0", lw=1.8, label="timing curve")
    for i, (kt, km, lb) in enumerate(zip(curve.knot_times, curve.knot_motion, curve.labels,
                                         strict=True)):
        ax.text(kt * fps, km * mfps, _label(lb, i), ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "square,pad=0.25", "fc": "white", "ec": "C3"})
    for a, b in curve.holds_out:
        ax.axvspan(a * fps, b * fps, color="C1", alpha=0.2)
    ax.set_ylabel("motion clock (input frames)")
    ax.set_title(title or "timing curve: knot boxes labelled by keyframe")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    idx = np.arange(len(curve.knot_times))
    scale = curve.duration / max(curve.motion_duration, 1e-12)
    kx.plot(idx, curve.motion_keys * scale * fps, ls="--", color="0.6", lw=0.8)
    kx.plot(idx, curve.knot_times * fps, marker="s", color="C3", lw=1.2)
    kx.set_xticks(idx, [_label(lb, i) for i, lb in enumerate(curve.labels)], fontsize=7)
    kx.set_ylabel("knot (output frame)", fontsize=8)
    kx.grid(alpha=0.3)
    ticks = curve.frame_positions() * mfps
    sx.hlines(0, 0, curve.motion_duration * mfps, color="k", lw=1)
    sx.vlines(ticks, -0.3, 0.3, color="C0", lw=0.8)
    for i, (mk, lb) in enumerate(zip(curve.motion_keys, curve.labels, strict=True)):
        sx.plot(mk * mfps, 0, "o", ms=11, mfc="white", mec="C3")
        sx.text(mk * mfps, 0, _label(lb, i), ha="center", va="center", fontsize=6)
    sx.set_ylim(-1, 1)
    sx.set_yticks([])
    sx.set_xlabel("spacing chart: one tick per output frame along the motion (input frames)")
    return _save(fig, path)


def plot_channels(before: Clip, after: Clip, mask: np.ndarray, path: str | os.PathLike,
                  title: str = "", max_channels: int = 8) -> Path:
    """Channels before (dashed) and after (solid) for the masked (J, 3) channels."""
    fig = _figure(10, 5)
    ax = fig.add_subplot(1, 1, 1)
    joints, axes = np.nonzero(mask)
    for n, (j, a) in enumerate(zip(joints[:max_channels], axes[:max_channels], strict=True)):
        joint = before.skeleton.joints[j]
        name = f"{joint.name}.{joint.order.upper()[a]}"
        ax.plot(before.times * before.fps, before.channels[:, j, a], ls="--", lw=1,
                color=f"C{n % 10}")
        ax.plot(after.times * after.fps, after.channels[:, j, a], lw=1.6, color=f"C{n % 10}",
                label=name)
    ax.set_xlabel("frame")
    ax.set_ylabel("degrees")
    ax.set_title(title or "channels before (dashed) and after (solid)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_fine_tune(result: FineTuneResult, before: Clip, timing: TimingCurve,
                   path: str | os.PathLike, max_channels: int = 4) -> Path:
    """The channels with the largest peak loss: keys, plain B-spline, fine-tuned curve."""
    from nodes.anim.channels import channel_names, flat_channels

    rows = sorted(result.report["channels"], key=lambda r: -r["lost_before"])[:max_channels]
    fig = _figure(10, 2.6 * max(len(rows), 1))
    names = channel_names(before.skeleton)
    fb, fa = flat_channels(before), flat_channels(result.clip)
    frames_out = timing.source_frames(before.times)
    key_frames = np.asarray(result.report["key_frames"])
    for i, row in enumerate(rows or [None]):
        ax = fig.add_subplot(max(len(rows), 1), 1, i + 1)
        if row is None:
            ax.text(0.5, 0.5, "no peaks to restore", ha="center", transform=ax.transAxes)
            continue
        c = names.index(row["channel"])
        ax.plot(frames_out, fb[:, c], ls="--", color="0.5", label="B-spline")
        ax.plot(frames_out, fa[:, c], color="C0", label="fine-tuned")
        ax.plot(key_frames, result.values[:, c], "o", mfc="none", mec="k", label="keys")
        peaks = np.array(row["keys"])
        sel = np.searchsorted(key_frames, peaks)
        ax.plot(peaks, result.values[sel, c], "*", color="C3", ms=10, label="restored")
        ax.set_title(f"{row['channel']}: lost {row['lost_before']:.2f} -> "
                     f"{row['lost_after']:.2g}", fontsize=9)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7)
    fig.axes[-1].set_xlabel("source frame")
    fig.tight_layout()
    return _save(fig, path)

