"""The footage under a trace, found from what the trace itself names (display-free).

Each view of a trace names its footage (`views[view].source`, relative to the trace
file's folder). The viewer shows that file: through the graph's own video node reading it
when there is one (and through the sync node downstream of it, so the frames are on the
synchronised clock the trace was drawn on), else opened directly. Only a view that names
no footage falls back to a video input of that exact name on the trace's consumers."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph.context import resolve_path
from nodes.rotoscope.video_source import FootageError, open_source

_opened: dict[tuple[str, Any], Any] = {}  # footage opened by the viewer, by path + identity


def trace_keys(value: Any) -> dict[int, Any]:
    """{frame: TraceKey} of a trace output."""
    if not isinstance(value, Mapping):
        return {}
    return {int(k): v for k, v in value.items() if hasattr(v, "segments")}


def trace_views(value: Any) -> dict[str, Any]:
    """{view: ViewInfo} of a trace output, in the trace's order (views only drawn in keys
    are added with no info)."""
    meta = getattr(value, "meta", None)
    views = dict(meta.get("views", {})) if isinstance(meta, Mapping) else {}
    for key in trace_keys(value).values():
        for v in key.segments:
            views.setdefault(v, None)
    return views


def trace_file_node(g: Any, nid: str) -> str | None:
    """The trace's origin: this node or the nearest upstream one with a trace `file`."""
    order = [nid] + sorted(g.ancestors(nid), key=lambda a: -len(g.ancestors(a)))
    for n in order:
        nt = g.nodes[n].type
        if nt is not None and nt.param("file") is not None and any(
                o.type == "trace" for o in nt.outputs):
            return n
    return None


def trace_folder(g: Any, nid: str) -> Path:
    """Where the trace's relative footage paths start: its file's folder, else the graph's."""
    origin = trace_file_node(g, nid)
    f = g.nodes[origin].params.get("file") if origin else ""
    return resolve_path(Path(g.base_dir), f).parent if f else Path(g.base_dir)


def _files(value: Any) -> list[str]:
    inner = getattr(value, "source", value)  # a synced view wraps its source
    try:
        return [str(Path(f).resolve()) for f in inner.files()]
    except (AttributeError, TypeError, OSError):
        return []


def graph_footage(g: Any, path: Path) -> Any:
    """A video output of the graph reading `path`; a synced one (sync's clock) first."""
    want = str(path.resolve())
    found = []
    for n in g.topological():
        nt = g.nodes[n].type
        for o in nt.outputs if nt else ():
            if o.type != "video":
                continue
            v = g.value(f"{n}.{o.name}")
            if v is not None and want in _files(v):
                found.append(v)
    synced = [v for v in found if hasattr(v, "offset")]
    return (synced or found or [None])[0]


def open_footage(path: Path) -> Any:
    """The file opened directly (kept while it is unchanged); None if it cannot be read."""
    try:
        ident = os.stat(path).st_mtime_ns
    except OSError:
        ident = None
    key = (str(path), ident)
    if key not in _opened:
        try:
            _opened[key] = open_source(str(path))
        except (FootageError, OSError, ValueError):
            _opened[key] = None
    return _opened[key]


def footage_for(g: Any, nid: str, value: Any) -> dict[str, Any]:
    """{view: frame source} for the trace shown at node `nid` (see the module doc)."""
    out: dict[str, Any] = {}
    folder = trace_folder(g, nid)
    for view, info in trace_views(value).items():
        source = getattr(info, "source", "") if info is not None else ""
        if source:
            path = resolve_path(folder, source)
            v = graph_footage(g, path)
            out[view] = v if v is not None else open_footage(path)
        else:
            out[view] = _named_input(g, nid, view)
    return {k: v for k, v in out.items() if v is not None}


def footage_paths(g: Any, nid: str, value: Any) -> dict[str, str]:
    """{view: resolved path} the trace names (tests and the status line)."""
    folder = trace_folder(g, nid)
    return {v: str(resolve_path(folder, i.source)) for v, i in trace_views(value).items()
            if i is not None and i.source}


def _named_input(g: Any, nid: str, view: str) -> Any:
    """A video input called `view` exactly, on this node or a node downstream of it."""
    for n in [nid] + sorted(g.descendants(nid)):
        src = g.source_of(f"{n}.{view}")
        nt = g.nodes[n].type
        if src is not None and nt is not None and any(
                i.name == view and i.type == "video" for i in nt.inputs):
            return g.value(src)
    return None


def video_frame(value: Any, n: int) -> np.ndarray | None:
    """One frame (H, W, 3) BGR uint8 from a frame source, clamped to its range."""
    if value is None or not hasattr(value, "frame"):
        return None
    count = int(getattr(value, "n_frames", 0) or len(value))
    if count <= 0:
        return None
    first = int(getattr(value, "first", 0) or 0)
    try:
        return np.asarray(value.frame(min(max(int(n), first, 0), count - 1)))
    except Exception:  # a broken source shows no image rather than stopping the viewer
        return None
