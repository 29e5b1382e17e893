"""Node `output.export_csv`: motion as CSV for spreadsheets and plotting.

Two tables (the `table` param picks one or both):
- channels: `frame, time, <root>.Xposition, <root>.Yposition, <root>.Zposition`, then
  `<joint>.<axis>rotation` for each joint in its own channel order (degrees, as the clip
  holds them: unwrapped). Positions in the chosen unit.
- positions: `frame, time, <joint>.x, <joint>.y, <joint>.z` world joint positions (FK).
One header row, no comment lines, so any CSV reader takes it as it is.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import Param
from nodes.anim import Clip
from nodes.anim.bvh import unit_scale

from .common import export_node


def channel_header(clip: Clip) -> list[str]:
    skel = clip.skeleton
    root = skel.joints[0].name
    cols = ["frame", "time"] + [f"{root}.{a}position" for a in "XYZ"]
    for j in skel.joints:
        cols += [f"{j.name}.{a}rotation" for a in j.order]
    return cols


def channels_table(clip: Clip, unit: str = "m") -> tuple[list[str], np.ndarray]:
    """(header, (F, 5 + 3J) values): frame, time, root position, every joint's channels."""
    F = clip.n_frames
    values = np.concatenate([np.arange(F)[:, None], clip.times[:, None],
                             clip.root / unit_scale(unit), clip.channels.reshape(F, -1)], axis=1)
    return channel_header(clip), values


def positions_table(clip: Clip, unit: str = "m") -> tuple[list[str], np.ndarray]:
    """(header, (F, 2 + 3J) values): frame, time and world joint positions."""
    F = clip.n_frames
    pos = clip.positions() / unit_scale(unit)
    header = ["frame", "time"] + [f"{n}.{a}" for n in clip.skeleton.names for a in "xyz"]
    values = np.concatenate([np.arange(F)[:, None], clip.times[:, None], pos.reshape(F, -1)],
                            axis=1)
    return header, values


def csv_text(header: list[str], values: np.ndarray) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in values:
        # frame as an integer, the rest with round-trip precision
        w.writerow([str(int(row[0]))] + [repr(float(v)) for v in row[1:]])
    return buf.getvalue()


def _tables(clip: Clip, path: Path, params: Mapping[str, Any]) -> dict[Path, str]:
    files = {}
    if params["table"] in ("channels", "both"):
        files[path] = csv_text(*channels_table(clip, params["unit"]))
    if params["table"] in ("positions", "both"):
        target = path if params["table"] == "positions" else \
            path.with_name(f"{path.stem}_positions{path.suffix}")
        files[target] = csv_text(*positions_table(clip, params["unit"]))
    return files


EXPORT_CSV = export_node(
    "output.export_csv",
    doc="Write motion as CSV with a header row: the channels per frame (root position and "
        "each joint's Euler channels) and/or world joint positions.",
    render=_tables, ext=".csv", suffixes=(".csv",), files_doc="written .csv paths",
    params=(Param("table", "choice", "channels", choices=("channels", "positions", "both"),
                  doc="both: <name>.csv and <name>_positions.csv"),
            Param("unit", "choice", "m", choices=("m", "cm"))))

NODE_TYPES = [EXPORT_CSV]
