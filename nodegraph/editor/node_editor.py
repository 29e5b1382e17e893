"""The node editor panel: nodes and links mirrored from the Graph, edits sent to the state.

On a big graph (more than culling.CULL_ABOVE nodes) only the nodes in or near the view
are built and shown, a few each frame (nearest the centre first), and only the links
between shown nodes exist: Dear PyGui draws every shown node every frame. The document
is never touched by this: a node not drawn keeps its position, params and links."""

from __future__ import annotations

import time
from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from . import culling, theme
from .state import EditorState
from .viewers.base import Same

ZOOM_MIN, ZOOM_MAX, ZOOM_STEP = 0.25, 2.0, 1.15
BASE_FONT = 14  # the editor's font size at zoom 1
FRAME_MARGIN = 30.0
DEFAULT_NODE_SIZE = culling.DEFAULT_SIZE  # a node not drawn yet
MOVE_PX = 1.5  # a node this far (grid px) from where the view put it was dragged
BUILD_BUDGET_S = 0.025  # node items built per frame at most this long (the rest next frame)
MAX_BUILT = 2500  # hidden node items kept for panning back; beyond, the farthest are deleted
VIEW_MARGIN_PX = 48.0  # nodes this far (screen px) beyond the canvas's edges are drawn too
CANVAS_INSET = 8.0  # grid (0, 0) sits this far inside the canvas before any pan (measured)


class NodeEditorPanel:
    def __init__(self, state: EditorState, parent: int | str):
        self.state = state
        self.parent = parent
        self.editor = dpg.add_node_editor(parent=parent, callback=self._on_link,
                                          delink_callback=self._on_delink,
                                          minimap_location=dpg.mvNodeMiniMap_Location_BottomRight)
        # The view (never the document): grid position = document position * zoom + offset.
        # DPG's node editor has no zoom and no pan API; zooming moves the nodes on the grid
        # and swaps the font, and the document's positions are read back through the view.
        self.zoom = 1.0
        self.offset = np.zeros(2)
        self.fonts: dict[int, int] = {}  # pixel size -> font (set by the editor)
        self._zoom_themes: dict[float, int] = {}
        self._minimap = False
        self._frames = 0
        with dpg.handler_registry():
            dpg.add_mouse_wheel_handler(callback=self._wheel)
        self._graph_seen: Any = None
        self._version_seen = -1
        self._pos_version = -1
        self._dpg_selection: list[str] = []
        self._undrawn: set[str] = set()  # stopped being drawn since the last poll
        self._shown_views: dict[str, Any] = {}
        self._origin: np.ndarray | None = None  # screen point of grid (0, 0), last render
        self.node_items: dict[str, int] = {}  # node id -> dpg node (built: shown or hidden)
        self._item_node: dict[int, str] = {}
        self.shown: set[str] = set()  # built nodes drawn (show=True)
        self._built_as: dict[str, Any] = {}  # node id -> (type name, ports) it was built with
        self._styled: dict[str, float] = {}  # node id -> zoom its font and theme are for
        self.attr_ref: dict[int, str] = {}  # dpg attribute -> "node.port"
        self.ref_attr: dict[str, int] = {}
        self._attrs_of: dict[str, list[int]] = {}  # node id -> its dpg attributes
        self.link_items: dict[int, str] = {}  # dpg link -> destination "node.port"
        self._link_at: dict[str, tuple[str, int]] = {}  # destination -> (source, dpg link)
        self.status_items: dict[str, tuple[int, int, int]] = {}  # node -> text, bar, tooltip
        self._node_themes: dict[tuple[str, float], int] = {}  # (category, zoom) -> theme
        self._measured: dict[str, tuple[float, float]] = {}  # node -> drawn size (doc units)
        self._by_type: dict[str, tuple[float, float]] = {}  # type -> a drawn node's size
        self.index = culling.build_index(state.graph, {}, {})
        self.culling = False  # only part of the graph is built (a big graph)
        self.waiting = 0  # nodes wanted in the view not built yet (built over the next frames)
        self._culled_for: Any = None  # the view and index the drawn set was chosen for
        self._states_for: Any = None  # what the node badges were last updated from
        self._fresh: set[str] = set()  # shown this frame: their badges are due
        self._unmeasured: set[str] = set()  # shown, size not read yet (after their render)
        self._pressed = False  # the left button went down since moves were last looked for
        self._mouse: np.ndarray | None = None  # the pointer at the last render
        self._panning: bool | None = None  # a middle-drag: begun over the canvas (None: up)

    # --- mirror the graph ------------------------------------------------------------
    def refresh(self) -> None:
        g = self.state.graph
        if Same(g) != self._graph_seen:
            self._clear()
            self._graph_seen, self._version_seen, self._pos_version = Same(g), -1, -1
        if g.version != self._version_seen:
            self._sync_structure()
            self._version_seen = g.version
        if g.version != self._pos_version and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            self._place_all()  # undo of a move, or a paste
            self._pos_version = g.version
        self._cull()
        self._update_states()
        self._frames += 1
        if self._frames % 15 == 1:  # the node sizes settle a frame after a change
            self._measure()
            self._update_minimap()

    def after_render(self) -> None:
        """Read where grid (0, 0) is on screen (DPG's own pan moves it) from a node drawn in
        the frame just rendered: nothing has moved since, so its rect and position agree.
        The nodes drawn for the first time are measured (framing uses their sizes)."""
        if self._unmeasured:
            self._measure(self._unmeasured & self.shown)
            self._unmeasured = set()
        before = self._origin
        for nid in self.shown:
            item = self.node_items[nid]
            w, h = dpg.get_item_rect_size(item)
            if w > 0 and h > 0:
                self._origin = np.asarray(dpg.get_item_rect_min(item), float) - \
                    dpg.get_item_pos(item)
                break
        self._pan_anywhere(before)

    def _pan_anywhere(self, before: np.ndarray | None) -> None:
        """imnodes pans only on a middle-drag begun with the canvas hovered, and a node's
        tooltip open under the pointer is another window (measured: no pan): a middle-drag
        begun over the canvas pans the view whenever imnodes did not (by the nodes' grid
        offset, as the zoom moves them)."""
        mouse = np.asarray(dpg.get_mouse_pos(local=False), float)
        last, self._mouse = self._mouse, mouse
        if not dpg.is_mouse_button_down(dpg.mvMouseButton_Middle):
            self._panning = None
            return
        if self._panning is None:  # pressed: a drag begun over the canvas only
            self._panning = self.hovered()
            return
        if not self._panning or last is None or before is None or self._origin is None:
            return
        moved = mouse - last
        if moved.any() and np.abs(self._origin - before).max() < 0.5:  # imnodes did not pan
            self.offset = self.offset + moved
            self._place_all()

    def _clear(self) -> None:
        """A new graph: every item goes (links first: DPG crashes deleting a linked node)."""
        for link in list(self.link_items):
            dpg.delete_item(link)
        dpg.delete_item(self.editor, children_only=True)
        dpg.clear_selected_nodes(self.editor)  # (by pool slot: new nodes would inherit it)
        for d in (self.node_items, self._item_node, self._built_as, self._styled, self.attr_ref,
                  self.ref_attr, self._attrs_of, self.link_items, self._link_at,
                  self.status_items, self._shown_views, self._measured):
            d.clear()
        self.shown.clear()
        self._dpg_selection = []
        self._origin = None
        self._culled_for = self._states_for = None

    def _sync_structure(self) -> None:
        """After an edit: nodes deleted or changed lose their items, links are brought in
        line with the graph, and the index is brought up to date (made again only when
        nodes or links were added or removed)."""
        g = self.state.graph
        self.index = culling.current_index(self.index, g, self._measured, self._by_type)
        for dst, (src, _) in list(self._link_at.items()):  # first: a linked node must not go
            if g.source_of(dst) != src:
                self._drop_link(dst)
        for nid in [n for n in self.node_items if n not in g.nodes or
                    self._built_as[n] != self._shape(n)]:
            self._destroy(nid)
        for nid in self.shown:
            self._add_links(nid)

    def _shape(self, nid: str) -> Any:
        """What a node's items are built from: its type and (for a type this install lacks)
        the ports its links name."""
        node = self.state.graph.nodes[nid]
        return (node.type_name, node.type is None and tuple(self._kept_ports(nid)))

    # --- which nodes are drawn -------------------------------------------------------
    def _cull(self) -> None:
        idx = self.index
        lo, hi = self.view_rect()
        key = (Same(idx), self.zoom, tuple(np.round(lo)), tuple(np.round(hi)))
        if key == self._culled_for and not self.waiting:
            return  # the view has not moved: the drawn set stands
        self._culled_for = key
        if len(idx.ids) <= culling.CULL_ABOVE:
            want = idx.ids
            self.culling = False
        else:
            self.culling = True
            want = culling.wanted(idx, lo, hi, VIEW_MARGIN_PX / self.zoom, self.shown)
            if not want:  # keep one node drawn: the pan is read from it
                want = list(self.shown)[:1] or [idx.ids[int(np.argmin(
                    np.abs(idx.pos - (lo + hi) / 2).max(axis=1)))]]
        wanted = set(want)
        for nid in [n for n in self.shown if n not in wanted]:
            self._hide(nid)
        t0, waiting = time.perf_counter(), 0
        for nid in want:
            if nid in self.shown:
                continue
            if nid in self.node_items:
                self._show(nid)
            elif time.perf_counter() - t0 < BUILD_BUDGET_S:
                self._build(nid)
            else:
                waiting += 1
        self.waiting = waiting
        if len(self.node_items) > MAX_BUILT:
            self._forget_far()

    def view_rect(self) -> tuple[np.ndarray, np.ndarray]:
        """The canvas in document units (before any render: as DPG opens, unpanned)."""
        c0, c1 = self.canvas_rect()
        if np.any(c1 - c0 < 50):
            c1 = c0 + np.array([1200.0, 500.0])  # not laid out yet
        origin = self._origin if self._origin is not None else c0 + CANVAS_INSET
        return self.to_doc(c0 - origin), self.to_doc(c1 - origin)

    def _forget_far(self) -> None:
        """Delete the hidden node items farthest from the view (panning back rebuilds them)."""
        lo, hi = self.view_rect()
        centre = (lo + hi) / 2
        hidden = [n for n in self.node_items if n not in self.shown]
        hidden.sort(key=lambda n: -float(np.abs(self.index.pos[self.index.row[n]] - centre).max())
                    if n in self.index.row else 0.0)
        for nid in hidden[:len(self.node_items) - int(MAX_BUILT * 0.8)]:
            self._destroy(nid)

    def _show(self, nid: str) -> None:
        item = self.node_items[nid]
        grid = self.to_grid(self.state.graph.nodes[nid].pos)
        dpg.set_item_pos(item, [float(grid[0]), float(grid[1])])  # DPG forgets it when hidden
        if self._styled.get(nid) != self.zoom:
            self._style(nid)
        dpg.configure_item(item, show=True)
        self.shown.add(nid)
        self._fresh.add(nid)
        self._unmeasured.add(nid)
        self._add_links(nid)

    def _hide(self, nid: str) -> None:
        for dst in [d for d, _ in self._links_of_node(nid)]:
            self._drop_link(dst)
        dpg.configure_item(self.node_items[nid], show=False)
        self.shown.discard(nid)
        self._undrawn.add(nid)
        self._unselect(nid)

    def _unselect(self, nid: str) -> None:
        """imnodes keeps its selection by pool slot, and a node shown later takes a hidden
        one's slot (selected, measured): a selected node that stops being drawn clears the
        node editor's selection. The editor's own selection keeps it."""
        if nid in self._dpg_selection:
            dpg.clear_selected_nodes(self.editor)
            self._dpg_selection = []

    def _destroy(self, nid: str) -> None:
        if nid in self.shown:
            self._hide(nid)
        item = self.node_items.pop(nid)
        dpg.delete_item(item)
        del self._item_node[item]
        for attr in self._attrs_of.pop(nid, ()):
            self.ref_attr.pop(self.attr_ref.pop(attr), None)
        for d in (self._built_as, self._styled, self.status_items, self._shown_views):
            d.pop(nid, None)
        self._undrawn.add(nid)
        self._unselect(nid)

    def _links_of_node(self, nid: str) -> list[tuple[str, str]]:
        """(destination, source) of the drawn links touching a node."""
        return [(dst, src) for src, dst in self.index.links_of.get(nid, ())
                if dst in self._link_at]

    def _add_links(self, nid: str) -> None:
        """The node's links to other shown nodes (each drawn once, whichever end shows last)."""
        for src, dst in self.index.links_of.get(nid, ()):
            if dst in self._link_at:
                continue
            a, b = self.ref_attr.get(src), self.ref_attr.get(dst)
            if a is None or b is None or src.partition(".")[0] not in self.shown or \
                    dst.partition(".")[0] not in self.shown:
                continue
            link = dpg.add_node_link(a, b, parent=self.editor)
            self.link_items[link] = dst
            self._link_at[dst] = (src, link)

    def _drop_link(self, dst: str) -> None:
        _, link = self._link_at.pop(dst)
        self.link_items.pop(link, None)
        dpg.delete_item(link)

    def _measure(self, ids: set[str] | None = None) -> None:
        """Drawn sizes (document units) into the index: the culling and framing use them."""
        for nid in self.shown if ids is None else ids:
            w, h = dpg.get_item_rect_size(self.node_items[nid])
            if w > 0 and h > 0 and nid in self.index.row:
                size = (w / self.zoom, h / self.zoom)
                self._measured[nid] = size
                self._by_type[self.state.graph.nodes[nid].type_name] = size
                self.index.size[self.index.row[nid]] = size

    # --- the view: zoom and offset over the document's positions ----------------------
    def to_grid(self, pos: Any) -> np.ndarray:
        return np.asarray(pos, float) * self.zoom + self.offset

    def to_doc(self, grid: Any) -> np.ndarray:
        return (np.asarray(grid, float) - self.offset) / self.zoom

    def _place_all(self) -> None:
        g = self.state.graph
        for nid in self.shown:
            item = self.node_items[nid]
            want = self.to_grid(g.nodes[nid].pos)
            x, y = dpg.get_item_pos(item)
            if max(abs(x - want[0]), abs(y - want[1])) > 0.5:
                dpg.set_item_pos(item, [float(want[0]), float(want[1])])

    def grid_origin(self) -> np.ndarray | None:
        """The screen point of grid (0, 0) in the last rendered frame (it moves with DPG's
        own pan); None before a node has been drawn."""
        return None if self._origin is None else self._origin.copy()

    def canvas_rect(self) -> tuple[np.ndarray, np.ndarray]:
        """The canvas on screen: the node editor reports no position, so its child window's
        (placed in the primary window, which sits at the viewport's corner)."""
        lo = np.asarray(dpg.get_item_pos(self.parent), float) + 8
        return lo, lo + np.asarray(dpg.get_item_rect_size(self.editor), float)

    def set_view(self, zoom: float, offset: Any) -> None:
        """A view change: nodes re-placed and the font swapped, the document untouched."""
        self.zoom = float(np.clip(zoom, ZOOM_MIN, ZOOM_MAX))
        self.offset = np.asarray(offset, float)
        self._place_all()
        self._apply_zoom_style()

    def zoom_at(self, screen_xy: Any, factor: float) -> None:
        """Zoom about a screen point: the document point under it stays under it."""
        origin = self.grid_origin()
        if origin is None:
            return
        g_c = np.asarray(screen_xy, float) - origin
        doc_c = self.to_doc(g_c)
        z = float(np.clip(self.zoom * factor, ZOOM_MIN, ZOOM_MAX))
        self.set_view(z, g_c - doc_c * z)

    def node_rects(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each node's rectangle in document units (drawn size, else its type's, else a
        default), drawn or not."""
        idx = self.index
        return {nid: (idx.pos[i], idx.pos[i] + idx.size[i]) for i, nid in enumerate(idx.ids)
                if nid in self.state.graph.nodes}

    def frame(self, ids: list[str] | None = None) -> bool:
        """Fit these nodes (default: all) in the canvas: a view change, never an edit."""
        box = culling.bounds(self.index, ids)
        origin = self.grid_origin()
        if box is None or origin is None:
            return False
        lo, hi = box
        c0, c1 = self.canvas_rect()
        if np.any(c1 - c0 < 50):
            return False  # not laid out yet
        span = np.maximum(hi - lo, 1.0)
        room = np.maximum(c1 - c0 - 2 * FRAME_MARGIN, 50.0)
        several = ids is None and len(self.index.ids) > 1 or ids is not None and len(ids) > 1
        z = float(np.clip(min(room / span), ZOOM_MIN, 1.0 if several else ZOOM_MAX))
        centre_screen = (c0 + c1) / 2
        g_c = centre_screen - origin
        self.set_view(z, g_c - (lo + hi) / 2 * z)
        return True

    def hovered(self) -> bool:
        c0, c1 = self.canvas_rect()
        p = np.asarray(dpg.get_mouse_pos(local=False), float)
        return bool(np.all(p >= c0) and np.all(p < c1))

    def _wheel(self, sender: Any, steps: float) -> None:
        if steps and self.hovered():
            self.zoom_at(dpg.get_mouse_pos(local=False), ZOOM_STEP ** float(steps))

    def _apply_zoom_style(self) -> None:
        """Fonts and node styles follow the zoom (bound per node: a node's own theme and
        font win over its editor's, measured); a hidden node is restyled when shown."""
        for nid in self.shown:
            self._style(nid)
        key = round(self.zoom, 2)
        style = self._zoom_themes.get(key)
        if style is None:
            with dpg.theme() as style:
                with dpg.theme_component(dpg.mvAll):
                    dpg.add_theme_style(dpg.mvNodeStyleVar_GridSpacing, max(4.0, 24.0 * key),
                                        category=dpg.mvThemeCat_Nodes)
                    dpg.add_theme_style(dpg.mvNodeStyleVar_LinkThickness, max(1.0, 3.0 * key),
                                        category=dpg.mvThemeCat_Nodes)
            self._zoom_themes[key] = style
        dpg.bind_item_theme(self.editor, style)

    def _style(self, nid: str) -> None:
        """A node's title colour (its category's) and its zoomed font and spacing."""
        nt = self.state.graph.nodes[nid].type
        category = nt.category if nt is not None else ""
        item = self.node_items[nid]
        key = (category, round(self.zoom, 2))
        style = self._node_themes.get(key)
        if style is None:
            rgb = self.state.graph.registry.categories().get(category) or theme.OTHER_CATEGORY
            style = _node_theme(rgb, key[1])
            self._node_themes[key] = style
        dpg.bind_item_theme(item, style)
        if self.fonts:
            want = BASE_FONT * self.zoom
            dpg.bind_item_font(item, self.fonts[min(self.fonts, key=lambda s: abs(s - want))])
        self._styled[nid] = self.zoom

    def _update_minimap(self) -> None:
        """The built-in minimap, only while the graph is larger than the canvas, and not
        on a graph drawn in part (it would show only the drawn nodes)."""
        box = culling.bounds(self.index)
        if box is None or self.culling:
            want = False
        else:
            c0, c1 = self.canvas_rect()
            want = bool(np.any((box[1] - box[0]) * self.zoom > (c1 - c0)))
        if want != self._minimap:
            self._minimap = want
            dpg.configure_item(self.editor, minimap=want)

    def _build(self, nid: str) -> None:
        node = self.state.graph.nodes[nid]
        nt = node.type
        grid = self.to_grid(node.pos)
        with dpg.node(label=nid, parent=self.editor, pos=[float(grid[0]), float(grid[1])]) as item:
            self.node_items[nid] = item
            self._item_node[item] = nid
            self._built_as[nid] = self._shape(nid)
            self._style(nid)
            with dpg.node_attribute(attribute_type=dpg.mvNode_Attr_Static):
                kind = node.type_name.rsplit(".", 1)[-1] if nid != node.type_name else ""
                dpg.add_text(kind, color=(170, 170, 180))
                text = dpg.add_text("dirty")
                bar = dpg.add_progress_bar(default_value=0.0, width=110, height=6, show=False)
                with dpg.tooltip(text):
                    tip_text = dpg.add_text("", wrap=360)
                self.status_items[nid] = (text, bar, tip_text)
            ports = ([(i.name, i.type, True) for i in nt.inputs] +
                     [(o.name, o.type, False) for o in nt.outputs]) if nt else \
                self._kept_ports(nid)
            for name, ptype, is_input in ports:
                kind = dpg.mvNode_Attr_Input if is_input else dpg.mvNode_Attr_Output
                with dpg.node_attribute(attribute_type=kind) as attr:
                    label = f"{name} : {ptype}" if is_input else f"{ptype} : {name}"
                    dpg.add_text(label, indent=0 if is_input else 20)
                ref = f"{nid}.{name}"
                self.attr_ref[attr], self.ref_attr[ref] = ref, attr
                self._attrs_of.setdefault(nid, []).append(attr)
        self.shown.add(nid)
        self._fresh.add(nid)
        self._unmeasured.add(nid)
        self._add_links(nid)

    def _kept_ports(self, nid: str) -> list[tuple[str, str, bool]]:
        """A node of a type this install lacks: pins for the ports its kept links name, so
        those links are drawn (and can be cut) like any other; their types are unknown."""
        ports: dict[tuple[str, bool], None] = {}
        for src, dst in self.index.links_of.get(nid, ()):
            for ref, is_input in ((dst, True), (src, False)):
                node, _, port = ref.partition(".")
                if node == nid:
                    ports[(port, is_input)] = None
        return [(name, "?", is_input) for name, is_input in sorted(ports, key=lambda k: not k[1])]

    def _update_states(self) -> None:
        """The badges of the drawn nodes, when the graph or an evaluation changed them (and
        of the nodes just drawn): no per-frame work that grows with the graph."""
        s = self.state
        w = s.worker
        key = (Same(s.graph), s.graph.version, w.results, w.busy, w.busy and w.progress.running,
               w.busy and repr(w.progress.node.get(w.progress.running)), s.auto_export)
        todo = self.shown if key != self._states_for else self._fresh & self.shown
        self._states_for, self._fresh = key, set()
        for nid in todo:
            if nid not in self.state.graph.nodes:
                continue
            text, bar, tip = self.status_items[nid]
            v = self.state.node_view(nid)
            if self._shown_views.get(nid) == v:
                continue  # unchanged: no widget calls this frame
            self._shown_views[nid] = v
            badge = theme.STATUS_BADGE.get(v.status, v.status)
            label = f"[{badge}] {v.seconds * 1000:.0f} ms" if v.status == "cached" else f"[{badge}]"
            colour = theme.STATUS.get(v.status, (200, 200, 200))
            if v.warnings and v.status == "cached":  # on the node's face, not only its tooltip
                label += f", {len(v.warnings)} warning{'s' if len(v.warnings) > 1 else ''}"
                colour = theme.LEVEL["warning"]
            dpg.set_value(text, label)
            dpg.configure_item(text, color=colour)
            dpg.configure_item(bar, show=v.progress is not None)
            if v.progress is not None:
                dpg.set_value(bar, v.progress)
            detail = v.error or "\n".join(v.warnings) or f"{v.status}; last run {v.seconds:.3f} s"
            dpg.set_value(tip, detail)

    def drawing_note(self) -> str:
        """For the status bar: how much of a big graph is drawn."""
        if not self.culling:
            return ""
        n = len(self.index.ids)
        more = f", {self.waiting} more coming" if self.waiting else ""
        return f"{len(self.shown):,} of {n:,} nodes drawn (the ones in view{more})"

    # --- user edits ------------------------------------------------------------------------
    def _on_link(self, sender: Any, app_data: tuple[int, int]) -> None:
        a, b = (self.attr_ref.get(x) for x in app_data)
        if a is None or b is None:
            return
        out_attr = app_data[0]
        src, dst = (a, b) if dpg.get_item_configuration(out_attr)["attribute_type"] == \
            dpg.mvNode_Attr_Output else (b, a)
        self.state.request_link(src, dst)  # drawn by the next refresh if the engine accepted it

    def _on_delink(self, sender: Any, link: int) -> None:
        dst = self.link_items.get(link)
        if dst is not None:
            self.state.unlink(dst)

    def poll(self) -> None:
        """Selection and moved nodes, read from the editor each frame."""
        ids = self._item_node
        sel = [ids[i] for i in dpg.get_selected_nodes(self.editor) if i in ids]
        if sel != self._dpg_selection:  # the user clicked: a selection made by code stays
            merged = culling.merge_selection(self.state.selection, self._dpg_selection, sel,
                                             self._undrawn)
            self._dpg_selection = sel
            if merged is not None:
                self.state.selection = merged
                self.state.follow_selection()
        self._undrawn = set()
        down = dpg.is_mouse_button_down(dpg.mvMouseButton_Left)
        self._pressed |= down
        # a node moves only by a drag: on a big graph look after a press only
        if not down and (self._pressed or not self.culling):
            self._pressed = False
            moved = {}
            for nid in self.shown:
                node = self.state.graph.nodes.get(nid)
                if node is None:
                    continue
                grid = np.asarray(dpg.get_item_pos(self.node_items[nid]), float)
                # dragged by the user (DPG keeps whole pixels: a re-placed node is <1 px off)
                if np.abs(grid - self.to_grid(node.pos)).max() > MOVE_PX:
                    doc = np.round(self.to_doc(grid), 1)
                    moved[nid] = (float(doc[0]), float(doc[1]))
            if moved:
                self.state.move_nodes(moved)

    def select(self, node_ids: list[str]) -> None:
        dpg.clear_selected_nodes(self.editor)
        self.state.selection = list(node_ids)
        self.state.follow_selection()

    def pin_rect(self, ref: str) -> tuple[list[float], list[float]]:
        """Screen-space rectangle of a port's attribute (for scripted gestures)."""
        item = self.ref_attr[ref]
        return dpg.get_item_rect_min(item), dpg.get_item_rect_max(item)


def _node_theme(rgb: tuple[int, int, int], zoom: float) -> int:
    lift = [tuple(min(255, c + d) for c in rgb) for d in (30, 50)]
    with dpg.theme() as t:
        with dpg.theme_component(dpg.mvAll):
            dpg.add_theme_color(dpg.mvNodeCol_TitleBar, rgb, category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_color(dpg.mvNodeCol_TitleBarHovered, lift[0],
                                category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_color(dpg.mvNodeCol_TitleBarSelected, lift[1],
                                category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_style(dpg.mvNodeStyleVar_NodePadding, 8.0 * zoom, 8.0 * zoom,
                                category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_style(dpg.mvNodeStyleVar_PinCircleRadius, max(1.5, 4.0 * zoom),
                                category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_style(dpg.mvStyleVar_ItemSpacing, 8.0 * zoom, 4.0 * zoom)
            # square corners when small: a rounded node costs llvmpipe ~22% more (measured:
            # 2,000-node chain framed at zoom 0.25, 46 against 59 CPU ms a frame)
            dpg.add_theme_style(dpg.mvNodeStyleVar_NodeCornerRounding,
                                4.0 * zoom if zoom >= 0.5 else 0.0, category=dpg.mvThemeCat_Nodes)
    return t
