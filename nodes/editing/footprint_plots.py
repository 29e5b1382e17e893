"""Pictures of footprints (PNG, for the command line and reports): the path, the root's
track and the prints from above."""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Any

import numpy as np

from nodes.anim import Clip
from nodes.anim.footprints import Footprints

SIDE_COLOURS = {"left": "tab:blue", "right": "tab:red", "": "tab:gray"}


def penetration_points(prints: Footprints, clip: Clip) -> np.ndarray:
    """[x, z] (k, 2) of each penetrating foot at the frame nearest its deepest point."""
    if not prints.penetrations:
        return np.zeros((0, 2))
    pos = clip.positions()
    names = [j.name for j in clip.skeleton.joints]
    frames = [min(clip.n_frames - 1, int(round(p.frame))) for p in prints.penetrations]
    return np.array([pos[f, names.index(p.foot), [0, 2]]
                     for f, p in zip(frames, prints.penetrations, strict=True)])


def footprint_figure(prints: Footprints, path: Any = None, clip: Clip | None = None) -> Any:
    """A matplotlib Figure, top down, of the path, the root's track and the footprints
    (left blue, right red, with a legend). Seen from above (+Y): z runs up the page and x
    to the LEFT, so a walker's left foot is drawn on its left. Close it when done."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse, Patch

    fig, ax = plt.subplots(figsize=(7.5, 8), dpi=100, layout="constrained")
    handles: list[Any] = []
    if path is not None:
        q = path.evaluate(np.linspace(0, 1, 512))
        handles += ax.plot(q[:, 0], q[:, 1], color="0.55", lw=1.0, label="path")
        handles += ax.plot(path.points[:, 0], path.points[:, 1], "+", color="0.55", ms=6,
                           label="path control points")
        handles += ax.plot(q[:1, 0], q[:1, 1], "^", color="0.3", ms=8, label="path start")
    if clip is not None:
        handles += ax.plot(clip.root[:, 0], clip.root[:, 2], color="tab:green", lw=0.8,
                           label="root track")
    for p in prints.prints:
        ax.add_patch(Ellipse(p.position, 0.10, 0.26, angle=-p.heading, lw=0.6,
                             facecolor=SIDE_COLOURS[p.side], edgecolor="black",
                             alpha=0.75 if p.at_keyframe else 0.3))
    sides = {p.side for p in prints.prints}
    for side in ("left", "right", ""):
        if side in sides:
            handles.append(Patch(facecolor=SIDE_COLOURS[side], edgecolor="black", alpha=0.75,
                                 label=f"{side or 'unsided'} foot"))
    if any(not p.at_keyframe for p in prints.prints):
        handles.append(Patch(facecolor="0.5", alpha=0.3, label="contact between keyframes"))
    if clip is not None and prints.penetrations:
        xz = penetration_points(prints, clip)
        handles += ax.plot(xz[:, 0], xz[:, 1], "x", color="black", ms=5, mew=1.0,
                           label="floor penetration")
    ax.set_title(f"Footprints from above: {len(prints.prints)} prints, "
                 f"{len(prints.penetrations)} floor penetration(s)")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.invert_xaxis()  # the view from above: +x is to the left when +z is up
    ax.set_xlabel("x (m), growing to the left")
    ax.set_ylabel("z (m)")
    ax.grid(True, lw=0.3)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize="small",
                   frameon=False)
    return fig


def plot_footprints(prints: Footprints, filename: str | FsPath, path: Any = None,
                    clip: Clip | None = None) -> FsPath:
    """Write footprint_figure as a PNG, atomically."""
    import matplotlib.pyplot as plt

    fig = footprint_figure(prints, path, clip)
    from nodegraph.fileio import atomic_open

    out = FsPath(filename)
    try:
        with atomic_open(out, "wb") as fh:  # a failed render leaves the old picture
            fig.savefig(fh, format="png")
    finally:
        plt.close(fig)
    return out
