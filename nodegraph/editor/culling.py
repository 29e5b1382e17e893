"""Which nodes of a big graph the node editor draws (display-free).

Dear PyGui's node editor submits every shown node to imnodes on every frame (about 55 µs
a node on llvmpipe, measured: 2,000 nodes cost ~110 ms a frame), so above CULL_ABOVE
nodes the editor builds and shows only the nodes in or near the view, and the nodes
linked to those (so a link leaving the screen is drawn to its real end). Everything here
is in document units; the panel turns the view into them."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import chain, islice

import numpy as np

from ..graph import Graph

CULL_ABOVE = 250  # a graph of at most this many nodes is drawn whole (and gets the minimap)
NEIGHBOURS_MAX = 100  # nodes outside the view drawn because a node in view links to them
DEFAULT_SIZE = (200.0, 130.0)  # a node never measured, of a type never measured


@dataclass
class NodeIndex:
    """The graph's nodes as arrays, made again when the graph changes (not per frame)."""

    ids: list[str]
    row: dict[str, int]
    pos: np.ndarray  # (N, 2) document positions
    size: np.ndarray  # (N, 2) drawn sizes in document units (measured, else estimated)
    links_of: dict[str, list[tuple[str, str]]] = field(default_factory=dict)
    made_for: tuple[Graph | None, int] = (None, -1)  # the graph and its structure_version


def build_index(g: Graph, measured: dict[str, tuple[float, float]],
                by_type: dict[str, tuple[float, float]]) -> NodeIndex:
    """`measured`: node -> its last drawn size; `by_type`: type -> a drawn node's size (the
    estimate for a node of that type not drawn yet)."""
    ids = list(g.nodes)
    pos = np.array([g.nodes[n].pos for n in ids], float).reshape(-1, 2)
    size = np.array([measured.get(n) or by_type.get(g.nodes[n].type_name) or DEFAULT_SIZE
                     for n in ids], float).reshape(-1, 2)
    links_of: dict[str, list[tuple[str, str]]] = {}
    for src, dst in g.links():
        a, b = src.partition(".")[0], dst.partition(".")[0]
        links_of.setdefault(a, []).append((src, dst))
        if b != a:
            links_of.setdefault(b, []).append((src, dst))
    return NodeIndex(ids, {n: i for i, n in enumerate(ids)}, pos, size, links_of,
                     (g, g.structure_version))


def current_index(index: NodeIndex, g: Graph, measured: dict[str, tuple[float, float]],
                  by_type: dict[str, tuple[float, float]]) -> NodeIndex:
    """The index for the graph as it is now: `index` with the positions read again when
    no node or link was added or removed since it was built (a param, a flag, a move:
    ~2 ms at 20,000 nodes), else built again (~60 ms)."""
    if index.made_for[0] is not g or index.made_for[1] != g.structure_version:
        return build_index(g, measured, by_type)
    pos = np.fromiter(chain.from_iterable(n.pos for n in g.nodes.values()), float,
                      2 * len(index.ids)).reshape(-1, 2)
    return dataclasses.replace(index, pos=pos)  # a new object: the drawn set is chosen again


def bounds(index: NodeIndex,
           ids: Iterable[str] | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(min corner, max corner) of these nodes' rectangles (default: all)."""
    rows = list(range(len(index.ids))) if ids is None else \
        [index.row[n] for n in ids if n in index.row]
    if not rows:
        return None
    return index.pos[rows].min(axis=0), (index.pos[rows] + index.size[rows]).max(axis=0)


def overlapping(index: NodeIndex, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mask of the nodes whose rectangle overlaps the box lo..hi."""
    if not index.ids:
        return np.zeros(0, bool)
    p, q = index.pos, index.pos + index.size
    return np.all((q >= lo) & (p <= hi), axis=1)


def wanted(index: NodeIndex, view_lo: np.ndarray, view_hi: np.ndarray, margin: float,
           shown: set[str]) -> list[str]:
    """The nodes to draw, nearest the view's centre first: those within `margin` of the
    view, those already shown still within twice that (no flicker at the edge), and up to
    NEIGHBOURS_MAX nodes linked to a node in the view."""
    view_lo, view_hi = np.asarray(view_lo, float), np.asarray(view_hi, float)
    near = overlapping(index, view_lo - margin, view_hi + margin)
    if shown:
        keep = overlapping(index, view_lo - 2 * margin, view_hi + 2 * margin)
        rows = [index.row[n] for n in shown if n in index.row]
        near[rows] |= keep[rows]
    centre = (view_lo + view_hi) / 2
    dist = np.abs(index.pos + index.size / 2 - centre).max(axis=1)
    picked = [index.ids[i] for i in np.flatnonzero(near)[np.argsort(dist[near], kind="stable")]]
    in_view = overlapping(index, view_lo, view_hi)
    chosen = set(picked)
    extra: dict[str, float] = {}
    for i in np.flatnonzero(in_view):
        for src, dst in islice(index.links_of.get(index.ids[i], ()), 20 * NEIGHBOURS_MAX):
            for ref in (src, dst):
                other = ref.partition(".")[0]
                if other not in chosen and other in index.row:
                    extra[other] = float(dist[index.row[other]])
        if len(extra) > 20 * NEIGHBOURS_MAX:
            break  # a fan of thousands: the nearest of the first ones are enough
    picked += sorted(extra, key=extra.__getitem__)[:NEIGHBOURS_MAX]
    return picked


def merge_selection(selection: list[str], before: list[str], now: list[str],
                    undrawn: set[str]) -> list[str] | None:
    """The editor's selection after the node editor reported `now` (selected among the
    drawn nodes) where it reported `before` last frame; `undrawn`: the nodes that stopped
    being drawn since. None: the user changed nothing (a node leaving the view drops out
    of the node editor's selection but stays selected). A click replaces the selection
    (nodes selected out of view are dropped, as on screen); a Ctrl+click or box that only
    adds keeps them."""
    expected = [n for n in before if n not in undrawn]
    back = [n for n in now if n not in before and n in selection]  # drawn again, selected
    if set(now) == set(expected) | set(back):
        return None
    if set(expected) <= set(now):
        return list(dict.fromkeys(selection + now))
    return list(now)
