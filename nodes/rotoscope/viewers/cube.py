"""Foreshortening cube: λ (about u), β (about v) and α (about n) sliders with the cube
drawn over the current drawing, to orient it to the character (thesis §4.2). When the
selected node declares params named lam/beta/alpha (rotoscope.foreshortening) the
sliders write them, undoably."""

from __future__ import annotations

from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph.editor.viewers.registry import ViewerContext

NAMES = ("lam", "beta", "alpha")  # rotoscope.foreshortening's params
EDGES = [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4),
         (0, 4), (1, 5), (2, 6), (3, 7)]


def cube_lines(lam: float, beta: float, alpha: float, centre: tuple[float, float],
               size: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Screen segments of a unit cube turned λ about u, then β about v, then α about n
    (fixed camera axes, u right, v up), seen orthographically in the picture plane."""
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    p = Rotation.from_euler("xyz", [lam, beta, alpha], degrees=True).apply(corners)
    uv = np.column_stack([p[:, 0], -p[:, 1]]) * size + centre
    return [(uv[a], uv[b]) for a, b in EDGES]


class CubePanel:
    def __init__(self, ctx: ViewerContext):
        self.state = ctx.state
        self.trace = ctx.panels.get("trace")  # its texture is the drawing under the cube
        self.size = (ctx.width, ctx.height - 60)
        self._drawn: Any = None
        with dpg.group(parent=ctx.parent):
            with dpg.group(horizontal=True):
                self.sliders = [
                    dpg.add_slider_float(label="lambda", min_value=-89, max_value=89,
                                         default_value=20, width=110),
                    dpg.add_slider_float(label="beta", min_value=-89, max_value=89,
                                         default_value=30, width=110),
                    dpg.add_slider_float(label="alpha", min_value=-180, max_value=180,
                                         default_value=0, width=110)]
            released = dpg.add_item_handler_registry()
            dpg.add_item_deactivated_after_edit_handler(parent=released, callback=self._changed)
            for slider in self.sliders:  # one undoable edit per drag, written on release
                dpg.bind_item_handler_registry(slider, released)
            self.info = dpg.add_text("", color=(160, 160, 160))
            self.drawlist = dpg.add_drawlist(width=self.size[0], height=self.size[1])

    def resize(self, width: int, height: int) -> None:
        self.size = (width, max(40, height - 60))
        dpg.configure_item(self.drawlist, width=self.size[0], height=self.size[1])

    def _target(self) -> str | None:
        g = self.state.graph
        for nid in reversed(self.state.selection):
            nt = g.nodes[nid].type if nid in g.nodes else None
            if nt is not None and all(nt.param(n) is not None for n in NAMES):
                return nid
        return None

    def _changed(self, sender: Any, slider: int) -> None:
        nid = self._target()
        if nid is not None:
            self.state.set_param(nid, NAMES[self.sliders.index(slider)],
                                 float(dpg.get_value(slider)))

    def update(self) -> None:
        nid = self._target()
        if nid is not None:
            for s, name in zip(self.sliders, NAMES, strict=True):
                if not dpg.is_item_active(s):
                    dpg.set_value(s, float(self.state.graph.nodes[nid].params[name]))
        dpg.set_value(self.info, f"writes {nid}.lam/beta/alpha" if nid else
                      "viewing aid (select a foreshortening node to write lam/beta/alpha)")
        lam, beta, alpha = (dpg.get_value(x) for x in self.sliders)
        tr = self.trace
        has_image = tr is not None and bool(tr.textures)
        key = (lam, beta, alpha, tr._img_key if has_image else None, self.size)
        if key == self._drawn:
            return
        self._drawn = key
        dl = self.drawlist
        dpg.delete_item(dl, children_only=True)
        w, h = self.size
        if not has_image:
            for a, b in cube_lines(lam, beta, alpha, (w / 2, h / 2), 0.35 * h):
                dpg.draw_line(a, b, color=(90, 230, 255, 255), thickness=2, parent=dl)
            return
        tw, th = tr.tex_sizes[0]
        s = min(w / tw, h / th)
        cw, ch = tr.content_size[0]  # the drawing's part of the texture
        dpg.draw_image(tr.textures[0], (0, 0), (cw * s, ch * s), uv_max=(cw / tw, ch / th),
                       parent=dl)
        for a, b in cube_lines(lam, beta, alpha, (cw * s / 2, ch * s / 2), 0.35 * ch * s):
            dpg.draw_line(a, b, color=(90, 230, 255, 255), thickness=2, parent=dl)
