"""Path viewer: the ground plane from above. Click to add a control point, drag to move
one, right-click to delete; footprints along the path. Writes the node's `points` param."""

from __future__ import annotations

from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from nodegraph.editor import theme
from nodegraph.editor.viewers.base import Drag, Same, inside, local_mouse, output_of_type
from nodegraph.editor.viewers.edits import nearest
from nodegraph.editor.viewers.registry import ViewerContext

from . import data, edits

POINTS = "points"
PICK_PX = 8.0


class PathPanel:
    def __init__(self, ctx: ViewerContext):
        self.state = ctx.state
        self.size = (ctx.width, ctx.height - 28)
        parent = ctx.parent
        self.node: str | None = None
        self.drag: Drag | None = None
        self.centre = np.array([0.0, 2.0])
        self.px_per_m = 40.0
        self._right_was = False
        self._drawn: Any = None
        with dpg.group(parent=parent):
            self.title = dpg.add_text("path: select a path node", color=(230, 230, 120))
            self.drawlist = dpg.add_drawlist(width=self.size[0], height=self.size[1])

    def resize(self, width: int, height: int) -> None:
        self.size = (width, max(40, height - 28))
        dpg.configure_item(self.drawlist, width=self.size[0], height=self.size[1])
        self._drawn = None

    def to_screen(self, xz: np.ndarray) -> np.ndarray:
        xz = np.asarray(xz, float).reshape(-1, 2)
        w, h = self.size
        # seen from above with +Z up the screen and +X (the figure's left) to the left
        return np.column_stack([w / 2 - (xz[:, 0] - self.centre[0]) * self.px_per_m,
                                h / 2 - (xz[:, 1] - self.centre[1]) * self.px_per_m])

    def to_ground(self, xy: tuple[float, float]) -> np.ndarray:
        w, h = self.size
        return np.array([self.centre[0] - (xy[0] - w / 2) / self.px_per_m,
                         self.centre[1] - (xy[1] - h / 2) / self.px_per_m])

    def points(self) -> list[list[float]]:
        if self.node is None:
            return []
        v = self.state.graph.nodes[self.node].params.get(POINTS)
        return v if isinstance(v, list) else []

    def update(self) -> None:
        g = self.state.graph
        nid = self.state.viewer_nodes.get("path")
        self.node = nid if nid in g.nodes and g.nodes[nid].type is not None and \
            g.nodes[nid].type.param(POINTS) is not None else None
        found = output_of_type(g, nid, "path") if nid in g.nodes else None
        poly = data.path_polyline(found[1]) if found and found[1] is not None else None
        dpg.set_value(self.title, f"path: {nid}" if self.node else "path: select a path node")
        self._handle_pointer()
        prints = self._footprints(nid)
        key = (Same(found[1]) if found else None, Same(prints[1]) if prints else None,
               repr(self.points()),
               local_mouse(self.drawlist) if self.drag is not None else None)
        if key != self._drawn:
            self._drawn = key
            self._draw(poly, nid)

    def _draw(self, poly: Any, nid: str | None) -> None:
        dl = self.drawlist
        dpg.delete_item(dl, children_only=True)
        w, h = self.size
        dpg.draw_rectangle((0, 0), (w, h), color=(28, 32, 30), fill=(28, 32, 30), parent=dl)
        for x in range(-20, 21):
            a, b = self.to_screen(np.array([[x, -20], [x, 20]], float))
            c, d = self.to_screen(np.array([[-20, x], [20, x]], float))
            dpg.draw_line(a, b, color=theme.GRID, parent=dl)
            dpg.draw_line(c, d, color=theme.GRID, parent=dl)
        if poly is not None:
            curve = self.to_screen(poly[0])
            dpg.draw_polyline(curve.tolist(), color=(120, 200, 255), thickness=2, parent=dl)
        pts = self.points()
        if self.drag is not None and self.drag.what == "point":
            pts = edits.move_point(pts, self.drag.data, self.to_ground(local_mouse(dl)))
        if pts:
            scr = self.to_screen(np.array(pts, float))
            dpg.draw_polyline(scr.tolist(), color=(120, 120, 140), parent=dl)
            for i, p in enumerate(scr):
                dpg.draw_rectangle(p - 4, p + 4, color=(255, 220, 60), parent=dl)
                dpg.draw_text(p + [6, -6], str(i), size=12, parent=dl)
        found = self._footprints(nid)
        if found and found[1] is not None:
            for p in self.to_screen(data.footprint_points(found[1])):
                dpg.draw_circle(p, 4, color=(120, 220, 160), fill=(120, 220, 160), parent=dl)

    def _footprints(self, nid: str | None) -> tuple[str, Any] | None:
        """Footprints of the followed node, else of a node downstream of it."""
        g = self.state.graph
        if nid not in g.nodes:
            return None
        for n in [nid] + g.topological(g.descendants(nid)):
            found = output_of_type(g, n, "footprints")
            if found and found[1] is not None:
                return found
        return None

    def _handle_pointer(self) -> None:
        if self.node is None:
            return
        dl = self.drawlist
        xy = local_mouse(dl)
        left = dpg.is_mouse_button_down(dpg.mvMouseButton_Left)
        right = dpg.is_mouse_button_down(dpg.mvMouseButton_Right)
        scr = self.to_screen(np.array(self.points(), float)) if self.points() else np.zeros((0, 2))
        over = inside(dl) and dpg.is_item_hovered(dl)
        if right and not self._right_was and over:
            i = nearest(scr, np.asarray(xy), PICK_PX)
            if i is not None:
                self.state.set_param(self.node, POINTS, edits.delete_point(self.points(), i))
        self._right_was = right
        if self.drag is None:
            if left and over:
                i = nearest(scr, np.asarray(xy), PICK_PX)
                self.drag = Drag(xy, "point" if i is not None else "add", i)
            return
        if not left:
            ground = tuple(np.round(self.to_ground(xy), 3))
            if self.drag.what == "point":
                self.state.set_param(self.node, POINTS,
                                     edits.move_point(self.points(), self.drag.data, ground))
            else:
                self.state.set_param(self.node, POINTS, edits.add_point(self.points(), ground))
            self.drag = None
