"""Curves viewer (implot): motion channels of the selected joints, or the timing curve.

The timing curve shows a draggable slope handle per keyframe interval, the keyframe
knots as labelled boxes (thesis Fig. 5.2) and the spacing-chart ticks (the motion time
reached at each output frame). Releasing a slope handle writes the node's `slopes` param;
releasing a knot box (it slides along the curve, around its keyframe) writes `knots`, the
knot's offset as a fraction of the half-interval (nodes/editing/timing_curve.py)."""

from __future__ import annotations

from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from nodegraph.editor.viewers.base import Same, output_of_type
from nodegraph.editor.viewers.edits import set_list_item
from nodegraph.editor.viewers.registry import ViewerContext

from . import data, edits

SLOPES = "slopes"
KNOTS = "knots"
KNOT_COLOUR = (120, 200, 255, 255)
MAX_SERIES = 9
MAX_LABELS = 12  # keyframe labels on the timing plot (a long clip has a key per few frames)


class CurvesPanel:
    def __init__(self, ctx: ViewerContext):
        self.state = ctx.state
        width, height, parent = ctx.width, ctx.height, ctx.parent
        self.node: str | None = None
        self._shown: Any = None
        self.handles: list[int] = []
        self.handle_base: list[tuple[float, float, float]] = []  # (t0, u0, t_mid) per interval
        self.dragged: dict[int, float] = {}  # interval -> slope being dragged
        self.knots: list[int] = []  # knot drag points, one per inner keyframe
        self.plot_data: data.TimingPlot | None = None
        self.knot_dragged: dict[int, float] = {}  # keyframe -> knot offset being dragged
        self.knot_labels: dict[int, int] = {}  # keyframe -> annotation following its box
        with dpg.group(parent=parent):
            with dpg.group(horizontal=True):
                self.title = dpg.add_text("curves: select a clip or timing node",
                                          color=(230, 230, 120))
                self.joints = dpg.add_input_text(label="joints", width=160, hint="comma list")
            with dpg.plot(height=height - 40, width=width, anti_aliased=True) as self.plot:
                dpg.add_plot_legend()
                self.x_axis = dpg.add_plot_axis(dpg.mvXAxis, label="seconds")
                self.y_axis = dpg.add_plot_axis(dpg.mvYAxis, label="")

    def resize(self, width: int, height: int) -> None:
        dpg.configure_item(self.plot, width=width, height=max(60, height - 40))

    def text_inputs(self) -> list[int]:
        return [self.joints]

    def update(self) -> None:
        g = self.state.graph
        nid = self.state.viewer_nodes.get("curves") or self.state.viewer_nodes.get("3d")
        self.node = nid if nid in g.nodes else None
        found = output_of_type(g, self.node, "timing", "clip") if self.node else None
        value = found[1] if found else None
        key = (Same(value), self.node, dpg.get_value(self.joints))
        if key != self._shown:
            self._shown = key
            self._rebuild(value)
        self._poll_handles()

    def _clear(self) -> None:
        dpg.delete_item(self.y_axis, children_only=True)
        for item in self.handles:
            if dpg.does_item_exist(item):
                dpg.delete_item(item)
        self.handles, self.handle_base, self.dragged = [], [], {}
        self.knots, self.knot_dragged, self.plot_data = [], {}, None
        self.knot_labels = {}

    def _rebuild(self, value: Any) -> None:
        self._clear()
        tp = data.timing_plot(value)
        if tp is not None:
            self._timing(tp)
        else:
            curves = data.clip_curves(value)
            if curves is not None:
                self._channels(curves)
        dpg.fit_axis_data(self.x_axis)
        dpg.fit_axis_data(self.y_axis)

    def _channels(self, c: data.ChannelCurves) -> None:
        dpg.set_value(self.title, f"curves: {self.node} channels")
        dpg.configure_item(self.y_axis, label="degrees")
        wanted = [s.strip() for s in dpg.get_value(self.joints).split(",") if s.strip()]
        idx = [c.names.index(n) for n in wanted if n in c.names]
        idx = idx or list(range(min(3, len(c.names))))
        n = 0
        for j in idx:
            for axis in range(3):
                if n >= MAX_SERIES:
                    return
                dpg.add_line_series(c.times.tolist(), c.channels[:, j, axis].tolist(),
                                    label=f"{c.names[j]}[{axis}]", parent=self.y_axis)
                n += 1

    def _timing(self, tp: data.TimingPlot) -> None:
        movable = self._has_param(KNOTS) and tp.keys is not None and \
            len(tp.keys) == len(tp.knot_t)
        what = "slope handles and knot boxes" if movable else "slope handles"
        dpg.set_value(self.title, f"curves: {self.node} timing (drag the {what})")
        dpg.configure_item(self.y_axis, label="motion seconds")
        dpg.add_line_series(tp.t.tolist(), tp.u.tolist(), label="timing u(t)", parent=self.y_axis)
        fixed = [i for i in range(len(tp.knot_t)) if not movable or i in (0, len(tp.knot_t) - 1)]
        # the movable knots are drawn by their drag points (a scatter would hide them)
        dpg.add_scatter_series(tp.knot_t[fixed].tolist(), tp.knot_u[fixed].tolist(),
                               label="keyframe knots", parent=self.y_axis)
        ticks_t = np.zeros_like(tp.ticks)
        dpg.add_scatter_series(ticks_t.tolist(), tp.ticks.tolist(), label="spacing",
                               parent=self.y_axis)
        labels = list(tp.labels) + [""] * len(tp.knot_t)
        self.plot_data = tp
        every = -(-len(tp.knot_t) // MAX_LABELS)  # a label per `every` keys: no pile-up
        for i, (t, u) in enumerate(zip(tp.knot_t, tp.knot_u, strict=True)):
            name = f"key {labels[i] or i}"
            if movable and 0 < i < len(tp.knot_t) - 1:
                k = dpg.add_drag_point(label=name, default_value=(float(t), float(u)),
                                       color=KNOT_COLOUR, thickness=4, offset=(6, -16),
                                       parent=self.plot, user_data=i, callback=self._knot_moved)
                self.knots.append(k)
                self.handles.append(k)
                if i % every == 0:  # drag points show no label of their own
                    self.knot_labels[i] = dpg.add_plot_annotation(
                        label=name, default_value=(float(t), float(u)), offset=(0, -16),
                        color=(60, 90, 120, 255), parent=self.plot)
                    self.handles.append(self.knot_labels[i])
                continue
            self.handles.append(dpg.add_plot_annotation(
                label=name, default_value=(float(t), float(u)), offset=(0, -14),
                parent=self.plot))
        for i in range(len(tp.knot_t) - 1):
            t0, t1 = float(tp.knot_t[i]), float(tp.knot_t[i + 1])
            u0 = float(tp.knot_u[i])
            slope = tp.slopes[i] if i < len(tp.slopes) else 1.0
            tm = 0.5 * (t0 + t1)
            h = dpg.add_drag_point(label=f"slope {i}", default_value=(tm, u0 + slope * (tm - t0)),
                                   color=(255, 140, 60, 255), parent=self.plot, user_data=i,
                                   callback=self._handle_moved)
            self.handles.append(h)
            self.handle_base.append((t0, u0, tm))

    def handle_items(self) -> list[int]:
        """The slope handles (the knot boxes are `knot_items`)."""
        return [h for h in self.handles if dpg.get_item_type(h).endswith("DragPoint")
                and h not in self.knots]

    def knot_items(self) -> list[int]:
        return list(self.knots)

    def _knot_moved(self, sender: int, app_data: Any, i: int) -> None:
        """A knot box slides along the curve: its motion time sets the offset; written on
        release (one undo step per drag)."""
        tp = self.plot_data
        if tp is None or tp.keys is None:
            return
        u = float(dpg.get_value(sender)[1])
        off = edits.knot_offset(tp.keys, i, u)
        u = edits.knot_motion(tp.keys, i, off)
        pos = (float(np.interp(u, tp.u, tp.t)), u)
        dpg.set_value(sender, pos)
        if i in self.knot_labels:
            dpg.set_value(self.knot_labels[i], pos)
        self.knot_dragged[i] = off

    def _handle_moved(self, sender: int, app_data: Any, i: int) -> None:
        """Only handles the user drags are written (a rebuild pending is not an edit)."""
        t0, u0, tm = self.handle_base[i]
        x, y = dpg.get_value(sender)[:2]
        if abs(x - tm) > 1e-9:
            dpg.set_value(sender, (tm, y))  # a slope handle moves vertically only
        self.dragged[i] = max(0.0, (y - u0) / max(tm - t0, 1e-6))

    def _poll_handles(self) -> None:
        if self.dragged and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            for i, slope in self.dragged.items():
                self.set_slope(i, slope)
            self.dragged = {}
        if self.knot_dragged and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            for i, off in self.knot_dragged.items():
                self.set_knot(i, off)
            self.knot_dragged = {}

    def _slopes(self) -> list[float]:
        if self.node is None:
            return []
        v = self.state.graph.nodes[self.node].params.get(SLOPES)
        return [float(s) for s in v] if isinstance(v, list) else []

    def _has_param(self, name: str) -> bool:
        if self.node is None:
            return False
        nt = self.state.graph.nodes[self.node].type
        return nt is not None and nt.param(name) is not None

    def set_knot(self, i: int, offset: float) -> None:
        """Write keyframe i's knot offset into the node's `knots` param (list or object)."""
        tp = self.plot_data
        if not self._has_param(KNOTS) or tp is None:
            self.state.say("this timing node has no knots param", "warning")
            return
        old = self.state.graph.nodes[self.node].params.get(KNOTS)
        new = edits.set_per_key(old, tp.key_labels, i, round(offset, 4), len(tp.knot_t))
        if new == old:
            return
        self.state.set_param(self.node, KNOTS, new)
        self.state.say(f"knot {tp.labels[i] or i} offset = {offset:+.3f}")

    def set_slope(self, i: int, slope: float) -> None:
        if not self._has_param(SLOPES):
            self.state.say("this timing node has no slopes param", "warning")
            return
        n = len(self.handle_base)
        if not 0 <= i < n:
            return  # the curve was rebuilt under the drag: that handle is gone
        new = set_list_item(self._slopes(), i, round(slope, 4), n)
        self.state.set_param(self.node, SLOPES, new)
        self.state.say(f"slope {i} = {slope:.3f}")
