"""Shared bits of the viewer panels: pointer in drawlist space, output lookup, drag state."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import dearpygui.dearpygui as dpg

from ...graph import Graph


def local_mouse(item: int | str) -> tuple[float, float]:
    """The pointer relative to an item's top-left corner, in pixels."""
    mx, my = dpg.get_mouse_pos(local=False)
    x0, y0 = dpg.get_item_rect_min(item)
    return mx - x0, my - y0


def inside(item: int | str) -> bool:
    x, y = local_mouse(item)
    w, h = dpg.get_item_rect_size(item)
    return 0 <= x < w and 0 <= y < h


def failure_note(g: Graph, nid: str | None) -> str:
    """Why a followed node has no value to show ('' if it has not failed): its own error,
    or the failed node upstream of it, so a viewer never says just 'select a node'."""
    if nid is None or nid not in g.nodes:
        return ""
    f = g.node_state(nid).failure
    if f is None:
        return ""
    if f.upstream is not None and f.upstream in g.nodes:
        root = g.node_state(f.upstream).failure
        return f"not run: {f.upstream} failed" + (f": {root.message}" if root else "")
    return f"failed: {f.message}"


def output_of_type(g: Graph, nid: str, *types: str) -> tuple[str, Any] | None:
    """(port ref, cached value) of the node's first output of one of `types`."""
    node = g.nodes.get(nid)
    if node is None or node.type is None:
        return None
    for t in types:
        for o in node.type.outputs:
            if o.type == t:
                ref = f"{nid}.{o.name}"
                return ref, g.value(ref)
    return None


def upstream_param(g: Graph, nid: str, name: str) -> str | None:
    """The node (this one, else the nearest ancestor) that declares a param `name`."""
    order = [nid] + sorted(g.ancestors(nid), key=lambda a: -len(g.ancestors(a)))
    for n in order:
        nt = g.nodes[n].type
        if nt is not None and nt.param(name) is not None:
            return n
    return None


class Same:
    """Compares by identity and keeps its object alive, so a change key holding it cannot
    be fooled by a new value that reuses a freed object's id()."""

    __slots__ = ("obj",)

    def __init__(self, obj: Any):
        self.obj = obj

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Same) and other.obj is self.obj

    def __hash__(self) -> int:
        return id(self.obj)


@dataclass
class Drag:
    """A pointer drag in progress: where it began and what it holds."""

    start: tuple[float, float]
    what: str  # e.g. "draw", "endpoint", "orbit", "point"
    data: Any = None
