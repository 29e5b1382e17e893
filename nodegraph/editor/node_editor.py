"""The node editor panel: nodes and links mirrored from the Graph, edits sent to the state."""

from __future__ import annotations

from typing import Any

import dearpygui.dearpygui as dpg

from . import theme
from .state import EditorState
from .viewers.base import Same


class NodeEditorPanel:
    def __init__(self, state: EditorState, parent: int | str):
        self.state = state
        self.parent = parent
        self.editor = dpg.add_node_editor(parent=parent, callback=self._on_link,
                                          delink_callback=self._on_delink)
        # no minimap: it draws the whole graph a second time every frame (costly on Mesa)
        self._signature: Any = None
        self._dpg_selection: list[str] = []
        self._shown_views: dict[str, Any] = {}
        self._pos_version = -1
        self.node_items: dict[str, int] = {}  # node id -> dpg node
        self.attr_ref: dict[int, str] = {}  # dpg attribute -> "node.port"
        self.ref_attr: dict[str, int] = {}
        self.link_items: dict[int, str] = {}  # dpg link -> destination "node.port"
        self.status_items: dict[str, tuple[int, int, int]] = {}  # node -> text, bar, tooltip
        self._title_themes = {c: _title_theme(rgb) for c, rgb in
                              state.graph.registry.categories().items() if rgb is not None}
        self._title_themes[""] = _title_theme(theme.OTHER_CATEGORY)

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
            for nid, item in self.node_items.items():  # undo of a move, or a paste
                pos = g.nodes[nid].pos
                x, y = dpg.get_item_pos(item)
                if max(abs(x - pos[0]), abs(y - pos[1])) > 0.5:
                    dpg.set_item_pos(item, [pos[0], pos[1]])
            self._pos_version = g.version
        self._update_states()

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
        with dpg.node(label=nid, parent=self.editor, pos=[node.pos[0], node.pos[1]]) as item:
            self.node_items[nid] = item
            category = nt.category if nt is not None else ""
            dpg.bind_item_theme(item, self._title_themes.get(category, self._title_themes[""]))
            with dpg.node_attribute(attribute_type=dpg.mvNode_Attr_Static):
                kind = node.type_name.rsplit(".", 1)[-1] if nid != node.type_name else ""
                dpg.add_text(kind, color=(170, 170, 180))
                text = dpg.add_text("dirty")
                bar = dpg.add_progress_bar(default_value=0.0, width=110, height=6, show=False)
                with dpg.tooltip(text):
                    tip_text = dpg.add_text("", wrap=360)
                self.status_items[nid] = (text, bar, tip_text)
            ports = ([(i.name, i.type, True) for i in nt.inputs] +
                     [(o.name, o.type, False) for o in nt.outputs]) if nt else []
            for name, ptype, is_input in ports:
                kind = dpg.mvNode_Attr_Input if is_input else dpg.mvNode_Attr_Output
                with dpg.node_attribute(attribute_type=kind) as attr:
                    label = f"{name} : {ptype}" if is_input else f"{ptype} : {name}"
                    dpg.add_text(label, indent=0 if is_input else 20)
                ref = f"{nid}.{name}"
                self.attr_ref[attr], self.ref_attr[ref] = ref, attr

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
            dpg.set_value(text, label)
            dpg.configure_item(text, color=theme.STATUS.get(v.status, (200, 200, 200)))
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
                x, y = dpg.get_item_pos(item)
                if node is not None and max(abs(x - node.pos[0]), abs(y - node.pos[1])) > 0.5:
                    moved[nid] = (float(x), float(y))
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


def _title_theme(rgb: tuple[int, int, int]) -> int:
    with dpg.theme() as t:
        with dpg.theme_component(dpg.mvNode):
            dpg.add_theme_color(dpg.mvNodeCol_TitleBar, rgb, category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_color(dpg.mvNodeCol_TitleBarHovered, tuple(min(255, c + 30) for c in rgb),
                                category=dpg.mvThemeCat_Nodes)
            dpg.add_theme_color(dpg.mvNodeCol_TitleBarSelected,
                                tuple(min(255, c + 50) for c in rgb), category=dpg.mvThemeCat_Nodes)
    return t
