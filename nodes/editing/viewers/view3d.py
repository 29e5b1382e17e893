"""3D viewer: the solved figure through an orbiting perspective camera.

Left-drag orbits, right-drag pans, the wheel zooms; click a limb to select it and
Ctrl+drag to rotate it: the tweak is written into the nearest solve node's `overrides`
param (thesis §3: "manually rotating them with the mouse"), so it is undoable."""

from __future__ import annotations

import functools
import textwrap
import time
from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from nodegraph.editor import theme
from nodegraph.editor.viewers.base import (
    Drag,
    Same,
    failure_note,
    inside,
    local_mouse,
    output_of_type,
    upstream_param,
)
from nodegraph.editor.viewers.orbit import Orbit, segment_distance
from nodegraph.editor.viewers.registry import ViewerContext

from . import data, edits

OVERRIDES = "overrides"  # rotoscope.solve's manual rotations
MODES = ("real time", "every frame")  # drop frames to keep time / show each frame


class View3DPanel:
    def __init__(self, ctx: ViewerContext, clock: Any = time.monotonic):
        self.state = ctx.state
        self.orbit = Orbit()
        self.size = (ctx.width, ctx.height - 34)
        self.drag: Drag | None = None
        self.limb: int | None = None  # selected bone: index of its child joint
        self.playing = False
        self.clock = clock  # the player's time source (a test drives a fake one)
        self._play_from: tuple[float, int] = (0.0, 0)  # (clock, frame) when play started
        self._last_step = 0.0
        self._fps_auto = True  # follows the clip's own rate until the user types one
        self.figure: data.Figure | None = None
        self.note = ""  # why the followed node has no figure (its failure), if it failed
        self.node: str | None = None
        self._drawn: Any = None
        self._framed: str | None = None
        self._figure_of: Any = None
        self.drawn_version = -1  # graph version of the figure last drawn (bench latency)
        with dpg.group(parent=ctx.parent):
            with dpg.group(horizontal=True):
                self.title = dpg.add_text("3D: select a pose node", color=(230, 230, 120))
                dpg.add_button(label="frame", callback=self._frame_figure)
                dpg.add_button(label="play", callback=self._toggle_play)
                dpg.add_button(label="<", callback=lambda: self.step(-1))
                dpg.add_button(label=">", callback=lambda: self.step(1))
                self.loop = dpg.add_checkbox(label="loop", default_value=True)
                self.fps = dpg.add_input_float(label="fps", default_value=24.0, width=80,
                                               format="%.3g", step=0,
                                               callback=self._fps_typed)
                self.mode = dpg.add_combo(MODES, default_value=MODES[0], width=100)
                self.exposure = dpg.add_checkbox(label="exposure", default_value=True)
            self.drawlist = dpg.add_drawlist(width=self.size[0], height=self.size[1])
            self.grid_layer = dpg.add_draw_layer(parent=self.drawlist)
            self.ghost_layer = dpg.add_draw_layer(parent=self.drawlist)  # multiple exposure
            self.fig_layer = dpg.add_draw_layer(parent=self.drawlist)
            self._ghosts: Any = None
            self._grid_view: Any = None
        with dpg.handler_registry():
            dpg.add_mouse_wheel_handler(callback=self._wheel)

    def resize(self, width: int, height: int) -> None:
        self.size = (width, max(40, height - 34))
        dpg.configure_item(self.drawlist, width=self.size[0], height=self.size[1])
        self._drawn = self._grid_view = self._ghosts = None

    def _fps_typed(self, *_: Any) -> None:
        self._fps_auto = False

    # --- per frame -------------------------------------------------------------------------
    def update(self) -> None:
        g = self.state.graph
        nid = self.state.viewer_nodes.get("3d")
        self.node = nid if nid in g.nodes else None
        found = output_of_type(g, nid, "poseset", "clip") if self.node else None
        value = found[1] if found else None
        if Same(value) != self._figure_of:  # FK over every frame: once per new value
            self._figure_of, self.figure = Same(value), data.figure_of(value)
            rate = data.frame_rate(value) or data.frame_rate(self._footage_rate())
            if self._fps_auto and rate:
                dpg.set_value(self.fps, float(rate))  # the clip's own rate by default
        if self.figure is not None and self.node != self._framed:
            self._framed = self.node  # a newly followed node: frame its figure once
            self.orbit.fit(self.figure.positions)
        dpg.set_value(self.title, f"3D: {self.node}" if self.node else "3D: select a pose node")
        self.note = failure_note(g, self.node) if self.figure is None else ""
        if self.playing:
            self._advance()
        self._handle_pointer()
        o = self.orbit
        key = (Same(found[1]) if found else None, self.state.frame, o.yaw, o.pitch, o.distance,
               o.target.tobytes(), self.limb, dpg.get_value(self.exposure), self.note)
        if key != self._drawn:
            self._drawn = key
            self._draw()
        if self.figure is not None and not self.state.worker.busy and not self.state.pending:
            self.drawn_version = g.version

    def current_index(self) -> int:
        fig = self.figure
        if fig is None or not fig.frames:
            return 0
        frames = np.asarray(fig.frames)
        earlier = np.nonzero(frames <= self.state.frame)[0]
        return int(earlier[-1]) if len(earlier) else 0

    def _footage_rate(self) -> Any:
        """Something with the footage's fps upstream of the followed node (keyframe poses
        carry none): the first video output of the graph."""
        g = self.state.graph
        for n in g.topological():
            found = output_of_type(g, n, "video")
            if found and found[1] is not None:
                return found[1]
        return None

    def play_fps(self) -> float:
        return max(0.1, float(dpg.get_value(self.fps)))

    def _advance(self) -> None:
        """Real time: the frame the clock has reached (frames are dropped if drawing is
        slow). Every frame: the next frame once 1/fps has passed (never skips)."""
        fig = self.figure
        if fig is None or not fig.frames:
            return
        now, fps = self.clock(), self.play_fps()
        if dpg.get_value(self.mode) == MODES[1]:
            if now - self._last_step >= 1.0 / fps:
                self._last_step = now
                self.step(1)
            return
        t0, f0 = self._play_from
        target = f0 + int(np.floor((now - t0) * fps + 1e-9))
        first, last = int(fig.frames[0]), int(fig.frames[-1])
        if target > last:
            if not dpg.get_value(self.loop):
                self.state.frame, self.playing = last, False
                return
            span = last - first + 1
            target = first + (target - first) % span
        self.state.frame = int(target)

    def step(self, d: int) -> None:
        fig = self.figure
        if fig is None or not fig.frames:
            return
        i = self.current_index() + d
        if i >= len(fig.frames) or i < 0:
            if not dpg.get_value(self.loop):
                self.playing = False
                return
            i %= len(fig.frames)
        self.state.frame = int(fig.frames[i])

    def _frame_figure(self) -> None:
        if self.figure is not None:
            self.orbit.fit(self.figure.positions)

    def _toggle_play(self) -> None:
        self.playing = not self.playing
        if self.playing:
            self._play_from = (self.clock(), int(self.state.frame))
            self._last_step = self.clock()

    def _wheel(self, sender: Any, steps: float) -> None:
        if inside(self.drawlist):
            self.orbit.zoom(steps)

    # --- drawing ---------------------------------------------------------------------------
    def _draw(self) -> None:
        o = self.orbit
        view = (o.yaw, o.pitch, o.distance, o.target.tobytes())
        if view != self._grid_view:  # the floor only changes with the camera
            self._grid_view = view
            dpg.delete_item(self.grid_layer, children_only=True)
            self._draw_grid()  # on the window's background: no fill of its own (llvmpipe)
        dl = self.fig_layer
        dpg.delete_item(dl, children_only=True)
        w, h = self.size
        self._draw_footprints()
        fig = self.figure
        if fig is None:
            dpg.delete_item(self.ghost_layer, children_only=True)
            self._ghosts = None
            lines = (textwrap.wrap(f"{self.node} {self.note}",
                                   max(20, int(self.size[0] / 8.5)))[:8] if self.note else
                     ["no figure: select a node with a poseset or clip output"])
            for i, line in enumerate(lines):
                dpg.draw_text((10, 10 + 18 * i), line, parent=dl, size=14,
                              color=theme.LEVEL["error"] if self.note else (255, 255, 255))
            return
        cur = self.current_index()
        ghosts = (view, Same(fig), dpg.get_value(self.exposure))
        if ghosts != self._ghosts:  # the exposures change with the camera and the value only
            self._ghosts = ghosts
            dpg.delete_item(self.ghost_layer, children_only=True)
            if ghosts[2]:
                step = max(1, len(fig.frames) // 12)
                for k in range(0, len(fig.frames), step):
                    self._draw_ghost(fig.positions[k])
        self._draw_figure(fig.positions[cur], (235, 235, 240, 255), 4.0, True, self.fig_layer)
        label = f"frame {fig.frames[cur]}  ({cur + 1}/{len(fig.frames)})"
        if self.limb is not None and fig.names:
            label += f"   limb: {fig.names[fig.parents[self.limb]]} (Ctrl+drag to rotate)"
        dpg.draw_text((10, h - 22), label, parent=dl, size=14)

    def _draw_grid(self) -> None:
        lines = []
        for x in np.arange(-5, 5.01, 0.5):
            lines.append(([x, 0, -5], [x, 0, 5]))
            lines.append(([-5, 0, x], [5, 0, x]))
        pts = np.array(lines, float).reshape(-1, 3)
        uv, z = self.orbit.project(pts, self.size)
        for i in range(0, len(uv), 2):
            if z[i] > 0.05 and z[i + 1] > 0.05:
                dpg.draw_line(uv[i], uv[i + 1], color=(70, 70, 80, 255), parent=self.grid_layer)
        axis = self.orbit.project(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1]], float), self.size)[0]
        dpg.draw_line(axis[0], axis[1], color=(200, 70, 70), thickness=2, parent=self.grid_layer)
        dpg.draw_line(axis[0], axis[2], color=(70, 110, 220), thickness=2, parent=self.grid_layer)

    def _draw_footprints(self) -> None:
        g = self.state.graph
        for nid in g.nodes:
            found = output_of_type(g, nid, "footprints")
            if found and found[1] is not None:
                pts = data.footprint_points(found[1])
                if len(pts):
                    world = np.column_stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]])
                    for p in self.orbit.project(world, self.size)[0]:
                        dpg.draw_circle(p, 4, color=(120, 220, 160), parent=self.fig_layer)

    def _draw_ghost(self, pos: np.ndarray) -> None:
        """One exposure as a polyline per bone chain: a third of the draw items of one line
        per bone, and DPG's cost per frame goes with the item count (measured)."""
        fig = self.figure
        uv, z = self.orbit.project(pos, self.size)
        for chain in bone_chains(tuple(fig.parents)):
            if np.all(z[chain] > 0.05):
                dpg.draw_polyline(uv[chain].tolist(), color=(150, 170, 220, 60), thickness=1.5,
                                  parent=self.ghost_layer)

    def _draw_figure(self, pos: np.ndarray, colour: tuple, thick: float, joints: bool,
                     layer: int) -> None:
        fig = self.figure
        uv, z = self.orbit.project(pos, self.size)
        for j, p in enumerate(fig.parents):
            if p < 0 or z[j] <= 0.05 or z[p] <= 0.05:
                continue
            c = theme.SELECTED if joints and j == self.limb else colour
            dpg.draw_line(uv[p], uv[j], color=c, thickness=thick * (1.0 if j != self.limb else 1.5),
                          parent=layer)
        if joints:
            for q in uv:
                dpg.draw_circle(q, 3, color=(255, 200, 80), fill=(255, 200, 80), parent=layer)

    # --- pointer ---------------------------------------------------------------------------
    def _handle_pointer(self) -> None:
        left = dpg.is_mouse_button_down(dpg.mvMouseButton_Left)
        right = dpg.is_mouse_button_down(dpg.mvMouseButton_Right)
        xy = local_mouse(self.drawlist)
        if self.drag is None:
            if (left or right) and inside(self.drawlist) and dpg.is_item_hovered(self.drawlist):
                ctrl = dpg.is_key_down(dpg.mvKey_LControl) or dpg.is_key_down(dpg.mvKey_RControl)
                what = "pan" if right else ("rotate" if ctrl and self.limb is not None else "orbit")
                self.drag = Drag(xy, what, xy)
            return
        dx, dy = xy[0] - self.drag.data[0], xy[1] - self.drag.data[1]
        if self.drag.what == "orbit":
            self.orbit.orbit(dx, dy)
            self.drag.data = xy
        elif self.drag.what == "pan":
            self.orbit.pan(dx, dy)
            self.drag.data = xy
        if not (left or right):
            moved = np.hypot(xy[0] - self.drag.start[0], xy[1] - self.drag.start[1])
            if self.drag.what == "rotate":
                self.rotate_limb(xy[0] - self.drag.start[0], xy[1] - self.drag.start[1])
            elif moved < 3:
                self.pick_limb(xy)
            self.drag = None

    def pick_limb(self, xy: tuple[float, float]) -> None:
        fig = self.figure
        if fig is None:
            return
        uv, _ = self.orbit.project(fig.positions[self.current_index()], self.size)
        best, which = 12.0, None
        for j, p in enumerate(fig.parents):
            if p >= 0:
                d = segment_distance(np.asarray(xy), uv[p], uv[j])
                if d < best:
                    best, which = d, j
        self.limb = which

    def rotate_limb(self, dx: float, dy: float) -> None:
        """Write the drag as an Euler offset [a0, a1, a2] (joint order) on the limb's joint."""
        fig = self.figure
        if fig is None or self.limb is None or self.node is None:
            return
        if not fig.keyed:
            self.state.say("limb tweaks apply to keyframe poses: view the solve node", "warning")
            return
        owner = upstream_param(self.state.graph, self.node, OVERRIDES)
        if owner is None:
            self.state.say("no node upstream takes manual overrides", "warning")
            return
        joint = fig.names[fig.parents[self.limb]]
        frame = fig.frames[self.current_index()]
        old = self.state.graph.nodes[owner].params.get(OVERRIDES) or {}
        prev = np.asarray(old.get(str(frame), {}).get(joint, [0.0, 0.0, 0.0]), float)
        new = edits.set_override(old, frame, joint, prev + [0.5 * dx, 0.5 * dy, 0.0])
        self.state.set_param(owner, OVERRIDES, new)
        self.state.say(f"rotated {joint} at frame {frame} (override on {owner})")


@functools.lru_cache(maxsize=8)
def bone_chains(parents: tuple[int, ...]) -> list[list[int]]:
    """The skeleton's bones as chains of joints (each bone in exactly one chain): a chain
    follows a joint's first child; every other child starts a chain at the joint."""
    kids: dict[int, list[int]] = {i: [] for i in range(len(parents))}
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    out: list[list[int]] = []
    stack = [[r] for r, p in enumerate(parents) if p < 0]
    while stack:
        chain = stack.pop()
        j = chain[-1]
        while kids[j]:
            first, *rest = kids[j]
            stack.extend([j, c] for c in rest)
            chain.append(first)
            j = first
        if len(chain) > 1:
            out.append(chain)
    return out
