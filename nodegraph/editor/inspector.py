"""The inspector: the selected node's params as widgets generated from its declaration."""

from __future__ import annotations

import json
from typing import Any

import dearpygui.dearpygui as dpg

from . import tables, theme
from .state import EditorState
from .viewers import edits
from .viewers.base import Same
from .widget_specs import WidgetSpec, json_text, specs_for


class InspectorPanel:
    def __init__(self, state: EditorState, parent: int | str):
        self.state = state
        self.group = dpg.add_group(parent=parent)
        self._shown: Any = ()  # not None: "no node selected" must be drawn too
        self.widgets: dict[str, int] = {}  # param -> widget
        self._file_dialog: int | None = None
        self._file_param: tuple[str, str] | None = None
        self.curves: dict[str, CurveHandles] = {}  # curve param -> its plot widget
        self.tables: dict[str, TableEdit] = {}  # list/object param -> its table
        self.fix_buttons: dict[str, int] = {}  # param -> its remove / use-default button
        self._curve_drag: CurveHandles | None = None  # written when the mouse is released
        self.curve_selected: dict[tuple[str, str], int] = {}  # last touched point (rebuilds)
        self._deact = dpg.add_item_handler_registry()
        dpg.add_item_deactivated_after_edit_handler(parent=self._deact, callback=self._committed)
        self._cell_handlers = dpg.add_item_handler_registry()
        dpg.add_item_deactivated_after_edit_handler(parent=self._cell_handlers,
                                                    callback=self._cell_done)

    def node(self) -> str | None:
        sel = [n for n in self.state.selection if n in self.state.graph.nodes]
        return sel[-1] if sel else None

    def refresh(self) -> None:
        nid = self.node()
        self.poll()
        cells = [c for t in self.tables.values() for c in t.cells.values()]
        if any(dpg.is_item_active(w) for w in list(self.widgets.values()) + cells) or \
                getattr(self, "_knob", None) is not None or self._curve_drag is not None:
            return  # never rebuild under the user's pointer
        key = None
        if nid is not None:
            node = self.state.graph.nodes[nid]
            v = self.state.node_view(nid)
            key = (Same(self.state.graph), nid, self.state.graph.version, node.bypass, node.mute,
                   v.status, v.error, round(v.seconds, 3))
        if key != self._shown:
            self._shown = key
            self._rebuild(nid)

    def _rebuild(self, nid: str | None) -> None:
        dpg.delete_item(self.group, children_only=True)
        self.widgets.clear()
        self.curves.clear()
        self.tables.clear()
        if nid is None:
            dpg.add_text("select a node to edit its parameters", parent=self.group,
                         color=(150, 150, 150))
            return
        node = self.state.graph.nodes[nid]
        v = self.state.node_view(nid)
        p = self.group
        dpg.add_text(f"{nid}  ({node.type_name})", parent=p, color=(230, 230, 120))
        # wrap=0: at the panel's edge, whatever its width (a fixed width ran past it)
        if node.type is not None and node.type.doc:
            dpg.add_text(node.type.doc, parent=p, wrap=0, color=(170, 170, 170))
        dpg.add_text(f"status: {v.status}   last run {v.seconds * 1000:.1f} ms", parent=p,
                     color=theme.STATUS.get(v.status, (200, 200, 200)))
        if v.error:
            dpg.add_text(f"error: {v.error}", parent=p, wrap=0, color=theme.STATUS["error"])
        # what the file holds that the node cannot use, each with the control that clears it
        # (first: the warnings below can run past the panel's height)
        self.fix_buttons = {}
        for name in node.extra.get("unknown_params", {}):
            self.fix_buttons[name] = dpg.add_button(
                label=f"remove unknown parameter {name!r}", parent=p, user_data=(nid, name),
                callback=lambda s, a, u: self.state.drop_unknown_param(*u))
        for name in node.extra.get("bad_params", {}):
            self.fix_buttons[name] = dpg.add_button(
                label=f"use the default for {name!r}", parent=p,
                user_data=(nid, name), callback=lambda s, a, u: self.state.use_default(*u))
            with dpg.tooltip(self.fix_buttons[name]):
                dpg.add_text("the file's value is refused (the error above says why)")
        for w in v.warnings:
            dpg.add_text(f"warning: {w}", parent=p, wrap=0, color=theme.LEVEL["warning"])
        with dpg.group(horizontal=True, parent=p):
            dpg.add_checkbox(label="bypass", default_value=node.bypass,
                             callback=lambda s, a: self.state.set_flag(nid, "bypass", a))
            dpg.add_checkbox(label="mute", default_value=node.mute,
                             callback=lambda s, a: self.state.set_flag(nid, "mute", a))
        dpg.add_separator(parent=p)
        if node.type is None:
            dpg.add_text("unknown node type: its params are kept as read", parent=p)
            return
        for spec in specs_for(node.type, node.params):
            try:
                self._widget(nid, spec)
            except Exception as exc:  # one odd value must not take the inspector down
                dpg.add_text(f"{spec.param}: cannot show ({exc})", parent=p,
                             color=theme.STATUS["error"])

    def _widget(self, nid: str, s: WidgetSpec) -> None:
        p, user = self.group, (nid, s.param)
        lo = s.min if s.min is not None else 0.0
        hi = s.max if s.max is not None else 1.0
        kw: dict[str, Any] = {"label": s.label, "parent": p, "user_data": user, "width": 220}
        commit_on_release = True
        if s.kind == "slider_float":
            w = dpg.add_slider_float(default_value=s.value, min_value=lo, max_value=hi, **kw)
        elif s.kind == "drag_float":
            w = dpg.add_drag_float(default_value=s.value, speed=0.01, min_value=lo,
                                   max_value=hi if s.max is not None else 1e9, **kw)
        elif s.kind == "dial":
            w = dpg.add_knob_float(default_value=s.value, min_value=lo, max_value=hi,
                                   label=s.label, parent=p, user_data=user,
                                   callback=self._knob_turned)
            commit_on_release = False  # knobs have no deactivation event: see _knob_turned
        elif s.kind == "input_float":
            w = dpg.add_input_float(default_value=s.value, format="%.4f", **kw)
        elif s.kind == "slider_int":
            w = dpg.add_slider_int(default_value=s.value, min_value=int(lo), max_value=int(hi),
                                   **kw)
        elif s.kind == "input_int":
            w = dpg.add_input_int(default_value=s.value, **kw)
        elif s.kind == "checkbox":
            kw.pop("width")
            w = dpg.add_checkbox(default_value=s.value, callback=self._changed, **kw)
            commit_on_release = False
        elif s.kind == "combo":
            w = dpg.add_combo(list(s.choices), default_value=s.value, callback=self._changed, **kw)
            commit_on_release = False
        elif s.kind in ("text", "file"):
            with dpg.group(horizontal=True, parent=p):
                kw["parent"] = dpg.last_container()
                w = dpg.add_input_text(default_value=s.value, **kw)
                if s.kind == "file":
                    dpg.add_button(label="...", user_data=user, callback=self._pick_file)
        elif s.kind == "curve":
            self.curves[s.param] = CurveHandles(self, nid, s)
            w = self.curves[s.param].text  # the points as text too (typed edits)
        elif s.kind == "json" and tables.table_of(s.value, self._default(nid, s.param)):
            self.tables[s.param] = TableEdit(self, nid, s)
            w = self.tables[s.param].group
            commit_on_release = False
        elif s.kind == "multiline" or s.kind == "json":
            text = s.value if s.kind == "multiline" else json_text(s.value)
            kw["width"] = 380
            w = dpg.add_input_text(default_value=text, multiline=True, height=70, tab_input=False,
                                   **kw)
        elif s.kind == "vec2":
            w = dpg.add_input_floatx(default_value=s.value, size=2, **kw)
        elif s.kind == "vec3":
            w = dpg.add_input_floatx(default_value=s.value, size=3, **kw)
        elif s.kind == "color":
            rgba = [c * 255 for c in (list(s.value) + [1.0])[:4]]
            w = dpg.add_color_edit(default_value=rgba, callback=self._changed, **kw)
            commit_on_release = False
        else:
            w = dpg.add_text(f"{s.label}: {s.value!r}", parent=p)
            commit_on_release = False
        if s.doc:
            with dpg.tooltip(w):
                dpg.add_text(s.doc, wrap=320)
        if commit_on_release:
            dpg.bind_item_handler_registry(w, self._deact)
        self.widgets[s.param] = w

    def _cell_done(self, sender: Any, cell: int) -> None:
        """A table cell lost focus after an edit: its table writes the param."""
        for table in self.tables.values():
            if cell in table.cells.values():
                table.cell_written(cell)
                return

    def _default(self, nid: str, param: str) -> Any:
        nt = self.state.graph.nodes[nid].type
        p = nt.param(param) if nt is not None else None
        return p.default if p is not None else None

    def _value_of(self, widget: int, nid: str, param: str) -> tuple[Any, bool]:
        """(value, from_text) read back from a widget, in the param's terms."""
        nt = self.state.graph.nodes[nid].type
        p = nt.param(param) if nt else None
        raw = dpg.get_value(widget)
        if p is None:
            return raw, False
        if p.type in ("json", "curve"):
            return raw, True
        if p.type == "int":
            return int(raw), False
        if p.type == "float":
            return float(raw), False
        if p.type in ("vec2", "vec3"):
            return [float(x) for x in list(raw)[: 2 if p.type == "vec2" else 3]], False
        if p.type == "color":
            return [float(x) / 255.0 for x in list(raw)[:4]], False
        return raw, False

    def _knob_turned(self, sender: int, value: float) -> None:
        self._knob = sender  # written once the mouse is released (one undo step per turn)

    def poll(self) -> None:
        drag = self._curve_drag
        if drag is not None and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            self._curve_drag = None
            drag.commit()
        knob = getattr(self, "_knob", None)
        if knob is not None and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            self._knob = None
            if dpg.does_item_exist(knob):
                self._committed(None, knob)

    def _committed(self, sender: Any, widget: int) -> None:
        nid, param = dpg.get_item_user_data(widget)
        value, text = self._value_of(widget, nid, param)
        self.state.set_param(nid, param, value, from_text=text)

    def _changed(self, sender: int, app_data: Any, user: tuple[str, str]) -> None:
        value, text = self._value_of(sender, *user)
        self.state.set_param(*user, value, from_text=text)

    def _pick_file(self, sender: Any, app_data: Any, user: tuple[str, str]) -> None:
        self._file_param = user
        if self._file_dialog is None:
            self._file_dialog = dpg.add_file_dialog(
                directory_selector=False, show=False, width=700, height=420,
                callback=self._file_chosen)
            dpg.add_file_extension(".*", parent=self._file_dialog)
        dpg.show_item(self._file_dialog)

    def _file_chosen(self, sender: Any, app_data: dict[str, Any]) -> None:
        if self._file_param and app_data.get("file_path_name"):
            self.state.set_param(*self._file_param, app_data["file_path_name"])


class CurveHandles:
    """A curve param ([x, y] points) as an implot plot with a draggable point per point,
    add/remove buttons and the points as text. A drag is written on release (one undo
    step); every write goes through EditorState.set_param."""

    def __init__(self, panel: InspectorPanel, nid: str, spec: WidgetSpec):
        self.panel, self.nid, self.param = panel, nid, spec.param
        self.points = edits.curve_points(spec.value)
        # the point "remove" takes: the last touched (kept across rebuilds), else the last
        self.selected = panel.curve_selected.get((nid, spec.param), len(self.points) - 1)
        p = panel.group
        dpg.add_text(spec.label, parent=p)
        with dpg.plot(height=140, width=380, parent=p, no_menus=True,
                      no_box_select=True) as self.plot:
            self.x_axis = dpg.add_plot_axis(dpg.mvXAxis, label="t")
            self.y_axis = dpg.add_plot_axis(dpg.mvYAxis, label="")
            self.line = dpg.add_line_series([], [], parent=self.y_axis)
        self.handles = [dpg.add_drag_point(default_value=(x, y), color=(255, 200, 80, 255),
                                           thickness=3, parent=self.plot, user_data=i,
                                           callback=self._moved)
                        for i, (x, y) in enumerate(self.points)]
        self._redraw()
        if self.points:
            xs = [q[0] for q in self.points]
            ys = [q[1] for q in self.points]
            pad_x = max(0.1, 0.1 * (max(xs) - min(xs)))
            pad_y = max(0.25, 0.2 * (max(ys) - min(ys)))
            dpg.set_axis_limits(self.x_axis, min(xs) - pad_x, max(xs) + pad_x)
            dpg.set_axis_limits(self.y_axis, min(ys) - pad_y, max(ys) + pad_y)
        with dpg.group(horizontal=True, parent=p):
            self.add_button = dpg.add_button(label="add point", callback=self.add)
            self.remove_button = dpg.add_button(label="remove point", callback=self.remove)
        self.text = dpg.add_input_text(default_value=json.dumps(self.points), width=380,
                                       label="", parent=p, user_data=(nid, spec.param),
                                       hint="[[t, value], ...]")

    def _redraw(self) -> None:
        dpg.set_value(self.line, [[q[0] for q in self.points], [q[1] for q in self.points]])

    def _moved(self, sender: int, app_data: Any, i: int) -> None:
        x, y = dpg.get_value(sender)[:2]
        self.points = edits.curve_move(self.points, i, (x, y))
        dpg.set_value(sender, tuple(self.points[i]))  # kept between its neighbours
        self.selected = self.panel.curve_selected[(self.nid, self.param)] = i
        self._redraw()
        self.panel._curve_drag = self

    def add(self) -> None:
        self.write(edits.curve_add(self.points))

    def remove(self) -> None:
        if self.points:
            i = min(max(self.selected, 0), len(self.points) - 1)
            self.panel.curve_selected.pop((self.nid, self.param), None)
            self.write(edits.curve_remove(self.points, i))

    def commit(self) -> None:
        self.write(self.points)

    def write(self, points: list[list[float]]) -> None:
        self.panel.state.set_param(self.nid, self.param, points)


class TableEdit:
    """A list or object param as a table: typed cells, add / remove / move-up / move-down
    rows. Every change is one set_param (one undo step); a cell is written when it loses
    focus after an edit."""

    def __init__(self, panel: InspectorPanel, nid: str, spec: WidgetSpec):
        self.panel, self.nid, self.param = panel, nid, spec.param
        self.table = tables.table_of(spec.value, panel._default(nid, spec.param))
        t = self.table
        with dpg.group(parent=panel.group) as self.group:
            dpg.add_text(f"{spec.label} ({len(t.rows)} rows)")
            self.cells: dict[tuple[int, int], int] = {}
            self.remove_buttons: list[int] = []
            cell_w = max(50, min(110, 240 // max(1, len(t.columns))))
            with dpg.table(header_row=True, borders_innerH=True, borders_outerV=True,
                           policy=dpg.mvTable_SizingFixedFit):
                for c in t.columns:
                    dpg.add_table_column(label=c)
                dpg.add_table_column(label="")
                for i, row in enumerate(t.rows):
                    with dpg.table_row():
                        for j, x in enumerate(row):
                            cell = dpg.add_input_text(default_value=_cell(x), width=cell_w,
                                                      user_data=(i, j))
                            dpg.bind_item_handler_registry(cell, self._released())
                            self.cells[(i, j)] = cell
                        with dpg.group(horizontal=True):
                            dpg.add_button(label="^", user_data=(i, -1), callback=self._move)
                            dpg.add_button(label="v", user_data=(i, 1), callback=self._move)
                            self.remove_buttons.append(
                                dpg.add_button(label="x", user_data=i, callback=self._remove))
            dpg.add_button(label="add row", callback=lambda: self.write(tables.add_row(t)))

    def _released(self) -> int:
        return self.panel._cell_handlers

    def cell_written(self, cell: int) -> None:
        i, j = dpg.get_item_user_data(cell)
        self.write(tables.set_cell(self.table, i, j, dpg.get_value(cell)))

    def _move(self, sender: Any, app_data: Any, user: tuple[int, int]) -> None:
        self.write(tables.move_row(self.table, *user))

    def _remove(self, sender: Any, app_data: Any, row: int) -> None:
        self.write(tables.remove_row(self.table, row))

    def write(self, value: Any) -> None:
        self.panel.state.set_param(self.nid, self.param, value)


def _cell(x: Any) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)
