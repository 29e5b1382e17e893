"""The node editor panel: nodes and links mirrored from the Graph, edits sent to the state."""

from __future__ import annotations

from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from . import theme
from .state import EditorState
from .viewers.base import Same

ZOOM_MIN, ZOOM_MAX, ZOOM_STEP = 0.25, 2.0, 1.15
BASE_FONT = 14  # the editor's font size at zoom 1
FRAME_MARGIN = 30.0
DEFAULT_NODE_SIZE = (200.0, 130.0)  # a node not drawn yet
MOVE_PX = 1.5  # a node this far (grid px) from where the view put it was dragged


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
        self._signature: Any = None
        self._dpg_selection: list[str] = []
        self._shown_views: dict[str, Any] = {}
        self._pos_version = -1
        self.node_items: dict[str, int] = {}  # node id -> dpg node
        self.attr_ref: dict[int, str] = {}  # dpg attribute -> "node.port"
        self.ref_attr: dict[str, int] = {}
        self.link_items: dict[int, str] = {}  # dpg link -> destination "node.port"
        self.status_items: dict[str, tuple[int, int, int]] = {}  # node -> text, bar, tooltip
        self._node_themes: dict[tuple[str, float], int] = {}  # (category, zoom) -> theme

    # --- mirror the graph ------------------------------------------------------------
    def _structure(self) -> Any:
        g = self.state.graph
        return (Same(g), tuple((n, x.type_name) for n, x in g.nodes.items()), tuple(g.links()))

    def refresh(self) -> None:
        sig = self._structure()
        if sig != self._signature:
            self._rebuild()
            self._signature = sig
        g = self.state.graph
        if g.version != self._pos_version and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            self._place_all()  # undo of a move, or a paste
            self._pos_version = g.version
        self._update_states()
        self._frames += 1
        if self._frames % 15 == 1:  # the node sizes settle a frame after a change
            self._update_minimap()

    # --- the view: zoom and offset over the document's positions ----------------------
    def to_grid(self, pos: Any) -> np.ndarray:
        return np.asarray(pos, float) * self.zoom + self.offset

    def to_doc(self, grid: Any) -> np.ndarray:
        return (np.asarray(grid, float) - self.offset) / self.zoom

    def _place_all(self) -> None:
        g = self.state.graph
        for nid, item in self.node_items.items():
            want = self.to_grid(g.nodes[nid].pos)
            x, y = dpg.get_item_pos(item)
            if max(abs(x - want[0]), abs(y - want[1])) > 0.5:
                dpg.set_item_pos(item, [float(want[0]), float(want[1])])

    def grid_origin(self) -> np.ndarray | None:
        """The screen point of grid (0, 0) (it moves with DPG's own pan), from any drawn node."""
        for item in self.node_items.values():
            w, h = dpg.get_item_rect_size(item)
            if w > 0 and h > 0:
                return np.asarray(dpg.get_item_rect_min(item), float) - dpg.get_item_pos(item)
        return None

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
        """Each node's rectangle in document units (size measured on screen / zoom)."""
        out = {}
        g = self.state.graph
        for nid, item in self.node_items.items():
            size = np.asarray(dpg.get_item_rect_size(item), float) / self.zoom
            if not size.any():
                size = np.array(DEFAULT_NODE_SIZE)
            p = np.asarray(g.nodes[nid].pos, float)
            out[nid] = (p, p + size)
        return out

    def frame(self, ids: list[str] | None = None) -> bool:
        """Fit these nodes (default: all) in the canvas: a view change, never an edit."""
        rects = self.node_rects()
        ids = [n for n in (ids or list(rects)) if n in rects]
        origin = self.grid_origin()
        if not ids or origin is None:
            return False
        lo = np.min([rects[n][0] for n in ids], axis=0)
        hi = np.max([rects[n][1] for n in ids], axis=0)
        c0, c1 = self.canvas_rect()
        if np.any(c1 - c0 < 50):
            return False  # not laid out yet
        span = np.maximum(hi - lo, 1.0)
        room = np.maximum(c1 - c0 - 2 * FRAME_MARGIN, 50.0)
        z = float(np.clip(min(room / span), ZOOM_MIN, 1.0 if len(ids) > 1 else ZOOM_MAX))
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
        font win over its editor's, measured)."""
        g = self.state.graph
        for nid, item in self.node_items.items():
            nt = g.nodes[nid].type
            self._style_node(item, nt.category if nt is not None else "")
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

    def _style_node(self, item: int, category: str) -> None:
        """A node's title colour (its category's) and its zoomed font and spacing."""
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

    def _update_minimap(self) -> None:
        """The built-in minimap, only while the graph is larger than the canvas."""
        rects = self.node_rects()
        if not rects:
            want = False
        else:
            lo = np.min([r[0] for r in rects.values()], axis=0) * self.zoom
            hi = np.max([r[1] for r in rects.values()], axis=0) * self.zoom
            c0, c1 = self.canvas_rect()
            want = bool(np.any(hi - lo > (c1 - c0)))
        if want != self._minimap:
            self._minimap = want
            dpg.configure_item(self.editor, minimap=want)

    def _rebuild(self) -> None:
        dpg.delete_item(self.editor, children_only=True)
        self.node_items.clear(), self.attr_ref.clear(), self.ref_attr.clear()
        self.link_items.clear(), self.status_items.clear(), self._shown_views.clear()
        g = self.state.graph
        for nid, node in g.nodes.items():
            self._add_node(nid, node)
        for src, dst in g.links():
            a, b = self.ref_attr.get(src), self.ref_attr.get(dst)
            if a is not None and b is not None:
                link = dpg.add_node_link(a, b, parent=self.editor)
                self.link_items[link] = dst
        self._pos_version = g.version

    def _add_node(self, nid: str, node: Any) -> None:
        nt = node.type
        grid = self.to_grid(node.pos)
        with dpg.node(label=nid, parent=self.editor, pos=[float(grid[0]), float(grid[1])]) as item:
            self.node_items[nid] = item
            category = nt.category if nt is not None else ""
            self._style_node(item, category)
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

    def _kept_ports(self, nid: str) -> list[tuple[str, str, bool]]:
        """A node of a type this install lacks: pins for the ports its kept links name, so
        those links are drawn (and can be cut) like any other; their types are unknown."""
        ports: dict[tuple[str, bool], None] = {}
        for src, dst in self.state.graph.links():
            for ref, is_input in ((dst, True), (src, False)):
                node, _, port = ref.partition(".")
                if node == nid:
                    ports[(port, is_input)] = None
        return [(name, "?", is_input) for name, is_input in sorted(ports, key=lambda k: not k[1])]

    def _update_states(self) -> None:
        for nid, (text, bar, tip) in self.status_items.items():
            if nid not in self.state.graph.nodes:
                continue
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
        ids = {v: k for k, v in self.node_items.items()}
        sel = [ids[i] for i in dpg.get_selected_nodes(self.editor) if i in ids]
        if sel != self._dpg_selection:  # the user clicked: a selection made by code stays
            self._dpg_selection = sel
            self.state.selection = sel
            self.state.follow_selection()
        if not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            moved = {}
            for nid, item in self.node_items.items():
                node = self.state.graph.nodes.get(nid)
                if node is None:
                    continue
                grid = np.asarray(dpg.get_item_pos(item), float)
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
    return t
