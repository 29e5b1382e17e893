"""Trace viewer: every view of the trace side by side, its stick figure over the footage
the trace itself names (footage.py), on the sync clock when the graph synchronises it.

Pick a link, drag on an image to draw its segment, drag an endpoint to adjust it. The
previous keyframe shows as an onion skin; suggestions (interpolated, tracked, detected)
are dashed, with their confidence, until accepted: per link, per keyframe (Enter) or every
one above a threshold. Every edit is one of stick_trace's typed edits, one undo step
holding that edit; a trace read from a file is written back to that file (atomically)
unless "keep edits inline" is ticked."""

from __future__ import annotations

import textwrap
from collections import OrderedDict
from typing import Any

import cv2
import dearpygui.dearpygui as dpg
import numpy as np

from nodegraph import commands as cmd
from nodegraph.context import resolve_path
from nodegraph.editor import theme
from nodegraph.editor.viewers.base import (
    Drag,
    Same,
    failure_note,
    inside,
    local_mouse,
    output_of_type,
)
from nodegraph.editor.viewers.edits import nearest
from nodegraph.editor.viewers.registry import ViewerContext
from nodes.anim.trace import TRACED, trace_to_dict
from nodes.rotoscope import stick_trace as st

from . import footage

MAX_TEX = (640, 480)  # largest texture per view (frames are downscaled into it)
MAX_VIEWS = 6
GAP = 8.0
PICK_PX = 9.0
BACKGROUND = (0.12, 0.12, 0.14)  # texture outside the frame
FRAME_CACHE = 96  # downscaled frames kept for scrubbing
LOW, HIGH = (255, 90, 60, 255), (120, 230, 120, 255)  # confidence 0 .. 1 colours


def trace_param(node_type: Any) -> str | None:
    """The json param holding a node's inline stick trace (widget 'trace', else 'json')."""
    params = [p for p in node_type.params if p.type == "json"]
    for p in params:
        if p.widget == "trace":
            return p.name
    for p in params:
        if p.name in ("trace", "json"):
            return p.name
    return None


def confidence_colour(c: float) -> tuple[int, ...]:
    c = float(np.clip(c, 0.0, 1.0))
    return tuple(int(a + (b - a) * c) for a, b in zip(LOW, HIGH, strict=True))


class TracePanel:
    def __init__(self, ctx: ViewerContext):
        self.state = ctx.state
        self.link = ""
        self.drag: Drag | None = None
        self.preview: np.ndarray | None = None  # (2, 2) image px of the stroke being drawn
        self.views: list[str] = []
        self.hidden_views: list[str] = []  # past MAX_VIEWS
        self.note = ""  # the followed node's failure
        self.node: str | None = None
        self.value: Any = None
        self.videos: dict[str, Any] = {}
        self.textures: list[int] = []
        self.tex_data: list[np.ndarray] = []
        self.tex_sizes: list[tuple[int, int]] = []
        self.content_size: list[tuple[int, int]] = []
        self.cells: list[tuple[float, float, float, float]] = []  # x, y, w, h per view
        self._layout: Any = None
        self._img_key: Any = None
        self._drawn: Any = None
        self._videos_for: Any = None
        self._controls: Any = None
        self._frames: OrderedDict[tuple[int, int, tuple], tuple[Any, np.ndarray]] = OrderedDict()
        with dpg.group(parent=ctx.parent):
            with dpg.group(horizontal=True):
                self.title = dpg.add_text("trace: select a stick-trace node", color=(230, 230, 120))
                self.frame_slider = dpg.add_slider_int(label="frame", width=200, min_value=0,
                                                       max_value=100, callback=self._scrub)
                self.link_combo = dpg.add_combo([], label="link", width=110,
                                                callback=lambda s, a: setattr(self, "link", a))
                self.twist = dpg.add_knob_float(label="twist", min_value=-180, max_value=180,
                                                callback=self._twist)
            with dpg.group(horizontal=True):
                dpg.add_button(label="accept link", callback=lambda: self.accept_link())
                dpg.add_button(label="accept key (Enter)", callback=lambda: self.accept())
                dpg.add_button(label="accept all >=", callback=lambda: self.accept_above())
                self.threshold = dpg.add_slider_float(default_value=0.8, min_value=0.0,
                                                      max_value=1.0, width=90, format="%.2f")
                self.inline = dpg.add_checkbox(label="keep edits inline", default_value=False)
                self.target = dpg.add_text("", color=(150, 150, 150))
            with dpg.group(horizontal=True) as self.row:
                self.drawlist = dpg.add_drawlist(width=max(100, ctx.width - 140),
                                                 height=max(60, ctx.height - 80))
                self.keylist = dpg.add_listbox([], width=120, num_items=8,
                                               callback=self._pick_key)
        self.size = (max(100, ctx.width - 140), max(60, ctx.height - 80))
        self._twist_value: float | None = None

    def resize(self, width: int, height: int) -> None:
        self.size = (max(100, width - 140), max(60, height - 80))
        dpg.configure_item(self.drawlist, width=self.size[0], height=self.size[1])
        dpg.configure_item(self.keylist, num_items=max(3, self.size[1] // 20))

    # --- layout: N views side by side, each fitted into its cell ----------------------------
    def _relayout(self) -> None:
        n = max(1, len(self.views))
        key = (n, self.size, tuple(self._view_size(v) for v in self.views))
        if key == self._layout:
            return
        self._layout = key
        dpg.delete_item(self.drawlist, children_only=True)
        self._drawn = None
        for t in self.textures:
            dpg.delete_item(t)
        w, h = self.size
        cw = (w - GAP * (n - 1)) / n
        self.cells = [(i * (cw + GAP), 0.0, cw, float(h)) for i in range(n)]
        self.textures, self.tex_data, self.tex_sizes, self.content_size = [], [], [], []
        for _ in range(n):
            s = min(MAX_TEX[0] / cw, MAX_TEX[1] / h, 1.0)
            tw, th = max(8, int(cw * s)), max(8, int(h * s))
            data = np.zeros(tw * th * 3, np.float32)
            with dpg.texture_registry():
                self.textures.append(dpg.add_raw_texture(tw, th, data,
                                                         format=dpg.mvFormat_Float_rgb))
            self.tex_data.append(data)
            self.tex_sizes.append((tw, th))
            self.content_size.append((tw, th))
        self._img_key = None

    def _view_size(self, view: str) -> tuple[int, int]:
        vid = self.videos.get(view)
        if vid is not None and getattr(vid, "size", None):
            return tuple(int(x) for x in vid.size)  # type: ignore[return-value]
        info = footage.trace_views(self.value).get(view)
        size = getattr(info, "size", None)
        return (int(size[0]), int(size[1])) if size and size[0] and size[1] else (640, 480)

    def _img_scale(self, view: str) -> float:
        """Drawlist px per image px for one view (its frame fits its cell)."""
        i = self.views.index(view)
        _, _, cw, ch = self.cells[i]
        w, h = self._view_size(view)
        return min(cw / w, ch / h)

    def to_screen(self, view: str, p: Any) -> np.ndarray:
        x, y, _, _ = self.cells[self.views.index(view)]
        return np.asarray(p, float) * self._img_scale(view) + [x, y]

    def to_image(self, xy: tuple[float, float]) -> tuple[str, np.ndarray] | None:
        for view, (x, y, cw, ch) in zip(self.views, self.cells, strict=False):
            if x <= xy[0] < x + cw and y <= xy[1] < y + ch:
                return view, (np.asarray(xy, float) - [x, y]) / self._img_scale(view)
        return None

    # --- where edits go -------------------------------------------------------------------
    def edit_node(self) -> str | None:
        """The node whose trace edits are written: the followed node, else the nearest
        upstream one with a trace param (edits made over inbetween suggestions go there)."""
        g = self.state.graph
        if self.node is None or self.node not in g.nodes:
            return None
        order = [self.node] + sorted(g.ancestors(self.node), key=lambda a: -len(g.ancestors(a)))
        for n in order:
            nt = g.nodes[n].type
            if nt is not None and trace_param(nt) is not None:
                return n
        return None

    def trace_file(self) -> str:
        """The resolved sidecar file of the edited node ('' for an inline trace)."""
        n = self.edit_node()
        if n is None:
            return ""
        node = self.state.graph.nodes[n]
        f = node.params.get("file") if node.type.param("file") is not None else ""
        return str(resolve_path(self.state.graph.base_dir, f)) if f else ""

    def edit(self, label: str, fn: Any, *args: Any) -> bool:
        """Apply one of stick_trace's typed edits to the edited node as one undo step."""
        n = self.edit_node()
        if n is None:
            self.state.say(f"{self.node}: no stick-trace node upstream to write to", "error")
            return False
        name = trace_param(self.state.graph.nodes[n].type)
        path = self.trace_file()
        if path and dpg.get_value(self.inline):  # the user keeps the file as it is
            doc = trace_to_dict(st.read_trace(path))
            edit = st.TraceEdit(label, fn, args)
            return self.state.submit(label, lambda g: g.execute(cmd.Batch([
                cmd.SetParam(n, "file", ""), cmd.SetParam(n, name, doc),
                cmd.EditParam(n, name, edit)], label=label)))
        if path:
            return self.state.edit_param(n, "file", st.TraceEdit(label, fn, args, path), label)
        return self.state.edit_param(n, name, st.TraceEdit(label, fn, args), label)

    # --- data from the graph --------------------------------------------------------------
    def keys(self) -> dict[int, Any]:
        return footage.trace_keys(self.value)

    def links(self) -> list[str]:
        names: list[str] = []
        for key in self.keys().values():
            for per_view in key.segments.values():
                names += [k for k in per_view if k not in names]
        return names

    # --- per frame ------------------------------------------------------------------------
    def update(self) -> None:
        nid = self.state.viewer_nodes.get("trace")
        g = self.state.graph
        if nid != self.node:
            self.node, self.link = nid, ""
        if nid is None or nid not in g.nodes:
            dpg.delete_item(self.drawlist, children_only=True)
            self._drawn = None
            return
        found = output_of_type(g, nid, "trace")
        self.value = found[1] if found else None
        named = list(footage.trace_views(self.value))
        views = named[:MAX_VIEWS]
        self.hidden_views = named[MAX_VIEWS:]  # said in the title, never dropped silently
        self.note = failure_note(g, nid)  # why there is nothing to show, if it failed
        if not views:  # a video node followed on its own
            views = ["video"] if output_of_type(g, nid, "video") else []
        self.views = views
        sig = (Same(g), g.version, self.state.results_seen, nid, tuple(self.views))
        if sig != self._videos_for:  # looked up once per graph change, not per frame
            self._videos_for = sig
            self.videos = footage.footage_for(g, nid, self.value)
            own = output_of_type(g, nid, "video")
            if own and own[1] is not None and self.views == ["video"]:
                self.videos = {"video": own[1]}
        self._relayout()
        links = self.links()
        if not self.link and links:
            self.link = links[0]
        path = self.trace_file()
        inline = bool(dpg.get_value(self.inline))
        controls = (nid, tuple(links), self.link, tuple(self.keys()), self._frame_count(),
                    self.state.frame, path, inline, tuple(self.hidden_views))
        if controls != self._controls:  # widget calls only when something changed
            self._controls = controls
            dpg.configure_item(self.link_combo, items=links)
            dpg.set_value(self.link_combo, self.link)
            more = (f" ({len(self.views)} of {len(self.views) + len(self.hidden_views)} views "
                    f"shown)") if self.hidden_views else ""
            dpg.set_value(self.title, f"trace: {nid}{more}")
            dpg.configure_item(self.frame_slider, max_value=max(0, controls[4] - 1))
            dpg.set_value(self.frame_slider, self.state.frame)
            dpg.configure_item(self.keylist, items=[str(k) for k in controls[3]])
            if self.state.frame in self.keys():
                dpg.set_value(self.keylist, str(self.state.frame))
            dpg.configure_item(self.inline, show=bool(path))
            dpg.set_value(self.target, "edits stay in the graph (inline)" if not path or inline
                          else f"edits are written to {path}")
        self._upload_images()
        self._handle_pointer()
        if self._twist_value is not None and not dpg.is_mouse_button_down(dpg.mvMouseButton_Left):
            self._twist_released()  # knobs send no deactivation event
        key = (Same(self.value), self.state.frame, self.link, tuple(self.views), self._img_key,
               self._layout, None if self.preview is None else self.preview.tobytes(),
               self.note)
        if key != self._drawn:
            self._drawn = key
            self._draw()

    def _frame_count(self) -> int:
        counts = [int(getattr(v, "n_frames", 0) or 0) for v in self.videos.values() if v]
        keys = list(self.keys())
        return max(counts + [keys[-1] + 1 if keys else 1])

    def _upload_images(self) -> None:
        vids = self.videos
        key = (tuple(Same(vids.get(v)) for v in self.views), self.state.frame, self._layout)
        if key == self._img_key:
            return
        self._img_key = key
        for i, view in enumerate(self.views):
            tw, th = self.tex_sizes[i]
            buf = self.tex_data[i].reshape(th, tw, 3)
            rgb = self._small_frame(vids.get(view), self.state.frame, (tw, th))
            h, w = rgb.shape[:2] if rgb is not None else (0, 0)
            self.content_size[i] = (w, h) if rgb is not None else (tw, th)
            buf[h:], buf[:h, w:] = BACKGROUND, BACKGROUND  # only the part the frame leaves
            if rgb is not None:  # in place: DPG reads this array, no copy
                np.multiply(rgb, 1 / 255, out=buf[:h, :w], casting="unsafe")

    def _small_frame(self, video: Any, frame: int, tex: tuple[int, int]) -> np.ndarray | None:
        """The frame downscaled into a texture, as RGB8; recent frames are kept."""
        key = (id(video), frame, tex)
        hit = self._frames.get(key)
        if hit is not None and hit[0] is video:  # the entry keeps its source alive
            self._frames.move_to_end(key)
            return hit[1]
        img = footage.video_frame(video, frame)
        if img is None:
            return None
        h, w = img.shape[:2]
        s = min(tex[0] / w, tex[1] / h)
        small = cv2.resize(img, (max(1, int(w * s)), max(1, int(h * s))),
                           interpolation=cv2.INTER_AREA if s < 0.5 else cv2.INTER_LINEAR)
        if small.ndim == 2:
            small = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
        rgb = cv2.cvtColor(small[:, :, :3], cv2.COLOR_BGR2RGB)
        self._frames[key] = (video, rgb)
        while len(self._frames) > FRAME_CACHE:
            self._frames.popitem(last=False)
        return rgb

    def _current_key(self) -> Any:
        return self.keys().get(self.state.frame)

    def _previous_key(self) -> Any:
        earlier = [k for k in self.keys() if k < self.state.frame]
        return self.keys()[earlier[-1]] if earlier else None

    def _draw(self) -> None:
        dl = self.drawlist
        dpg.delete_item(dl, children_only=True)
        if self.note and not self.views:
            for i, line in enumerate(textwrap.wrap(f"{self.node} {self.note}",
                                                   max(20, int(self.size[0] / 8.5)))[:8]):
                dpg.draw_text((6, 6 + 18 * i), line, size=14, color=theme.LEVEL["error"],
                              parent=dl)
        for i, view in enumerate(self.views):
            x, y, _, _ = self.cells[i]
            tw, th = self.tex_sizes[i]
            cw, ch = self.content_size[i]  # only the frame's part: no fill of the padding
            s = self._img_scale(view) * self._view_size(view)[0] / max(cw, 1)
            dpg.draw_image(self.textures[i], (x, y), (x + cw * s, y + ch * s),
                           uv_max=(cw / tw, ch / th), parent=dl)
            src = self.videos.get(view)
            dpg.draw_text((x + 4, y + 2), view if src is not None else f"{view} (no footage)",
                          size=14, parent=dl)
            prev = self._previous_key()
            if prev is not None:
                for seg in prev.segments.get(view, {}).values():
                    a, b = self.to_screen(view, seg)
                    dpg.draw_line(a, b, color=theme.ONION, thickness=2, parent=dl)
            key = self._current_key()
            if key is not None:
                for link, seg in key.segments.get(view, {}).items():
                    self._draw_segment(view, link, seg, key)
        if self.preview is not None and self.drag is not None:
            view = self.drag.data[0]
            a, b = self.to_screen(view, self.preview)
            dpg.draw_line(a, b, color=theme.SELECTED, thickness=3, parent=dl)

    def _draw_segment(self, view: str, link: str, seg: np.ndarray, key: Any) -> None:
        a, b = self.to_screen(view, seg)
        dl = self.drawlist
        chosen = link == self.link
        colour = theme.SELECTED if chosen else theme.STROKE
        if key.provenance_of(view, link) != TRACED:
            conf = (getattr(key, "confidence", {}) or {}).get(view, {}).get(link)
            if conf is None:
                _dashed(dl, a, b, theme.SUGGESTED, 3 if chosen else 2)
            else:  # each half coloured by its own end's confidence
                m = (a + b) / 2
                _dashed(dl, a, m, confidence_colour(conf[0]), 3 if chosen else 2)
                _dashed(dl, m, b, confidence_colour(conf[1]), 3 if chosen else 2)
                dpg.draw_text(m + [4, -14], f"{min(conf):.2f}", size=12, parent=dl,
                              color=confidence_colour(min(conf)))
        else:
            dpg.draw_line(a, b, color=colour, thickness=3 if chosen else 2, parent=dl)
        dpg.draw_circle(a, 3, color=colour, fill=colour, parent=dl)
        dpg.draw_circle(b, 4, color=colour, parent=dl)

    # --- pointer --------------------------------------------------------------------------
    def _handle_pointer(self) -> None:
        left_down = dpg.is_mouse_button_down(dpg.mvMouseButton_Left)
        if self.drag is None:
            if left_down and inside(self.drawlist) and dpg.is_item_hovered(self.drawlist):
                self._begin(local_mouse(self.drawlist))
            return
        hit = self.to_image(local_mouse(self.drawlist))
        view, fixed, moving = self.drag.data
        if hit is not None and hit[0] == view:
            p = hit[1]
            self.preview = np.array([fixed, p]) if moving == 1 else np.array([p, fixed])
        if not left_down:
            if self.preview is not None and np.linalg.norm(self.preview[1] - self.preview[0]) > 2:
                self.commit_segment(view, self.link, self.preview)
            self.drag, self.preview = None, None

    def _begin(self, xy: tuple[float, float]) -> None:
        hit = self.to_image(xy)
        if hit is None or not self.link:
            if not self.link:
                self.state.say("pick a link to trace first", "warning")
            return
        view, p = hit
        key = self._current_key()
        seg = key.segment(view, self.link) if key is not None else None
        radius = PICK_PX / self._img_scale(view)
        if seg is not None:
            i = nearest(np.asarray(seg), p, radius)
            if i is not None:  # adjust an endpoint: the other one stays
                self.drag = Drag(xy, "endpoint", (view, np.asarray(seg)[1 - i], 1 if i == 1 else 0))
                self.preview = np.asarray(seg, float).copy()
                return
        self.drag = Drag(xy, "draw", (view, p, 1))
        self.preview = np.array([p, p])

    def commit_segment(self, view: str, link: str, seg: np.ndarray) -> None:
        seg = np.round(np.asarray(seg, float), 2)
        if self.edit(f"trace {link}", st.draw_segment, self.state.frame, view, link, seg):
            self.state.say(f"traced {link} in {view} at frame {self.state.frame}")

    # --- controls -------------------------------------------------------------------------
    def _scrub(self, sender: Any, frame: int) -> None:
        self.state.frame = int(frame)

    def _pick_key(self, sender: Any, value: str) -> None:
        self.state.frame = int(value)

    def _twist(self, sender: Any, degrees: float) -> None:
        self._twist_value = float(degrees)  # written on release: one undo step per turn

    def _twist_released(self) -> None:
        if self._twist_value is not None and self.link and self._current_key() is not None:
            self.edit(f"twist {self.link}", st.set_twist, self.state.frame, self.link,
                      round(self._twist_value, 2))
        self._twist_value = None

    def step_link(self, d: int) -> None:
        links = self.links()
        if links:
            i = links.index(self.link) if self.link in links else -1
            self.link = links[(i + d) % len(links)]

    def step_key(self, d: int) -> None:
        keys = list(self.keys())
        if not keys:
            return
        f = self.state.frame
        nxt = [k for k in keys if k > f] if d > 0 else [k for k in keys if k < f]
        if nxt:
            self.state.frame = nxt[0] if d > 0 else nxt[-1]

    def _suggested(self, key: Any) -> list[tuple[str, str]]:
        return [(v, k) for v, links in key.segments.items() for k in links
                if key.provenance_of(v, k) != TRACED]

    def accept(self) -> None:
        """Enter: the shown keyframe's suggestions become traced segments."""
        key = self._current_key()
        if key is None or not self._suggested(key):
            return
        if self.edit_node() == self.node:
            self.edit("accept key", st.accept_suggestions, self.state.frame)
        else:  # copy what the downstream node suggests into the trace as drawn
            self._copy_in(self._suggested(key))
        self.state.say(f"accepted the suggestions at frame {self.state.frame}")

    def accept_link(self) -> None:
        key = self._current_key()
        pairs = [(v, k) for v, k in self._suggested(key) if k == self.link] if key else []
        if not pairs:
            return
        if self.edit_node() == self.node:
            for v, k in pairs:
                self.edit(f"accept {k}", st.accept_link, self.state.frame, v, k)
        else:
            self._copy_in(pairs)
        self.state.say(f"accepted {self.link} at frame {self.state.frame}")

    def accept_above(self) -> None:
        t = float(dpg.get_value(self.threshold))
        if self.edit_node() == self.node:
            self.edit(f"accept all >= {t:.2f}", st.accept_confident, t)
            self.state.say(f"accepted every suggestion with confidence >= {t:.2f}")

    def _copy_in(self, pairs: list[tuple[str, str]]) -> None:
        key = self._current_key()
        for v, k in pairs:
            self.edit(f"accept {k}", st.draw_segment, self.state.frame, v, k, key.segment(v, k))

    # --- editor hooks ---------------------------------------------------------------------
    def keys_pressed(self, ctrl: bool, shift: bool) -> None:
        pressed = dpg.is_key_pressed
        if ctrl:
            return
        if pressed(dpg.mvKey_Return):
            self.accept()
        elif pressed(dpg.mvKey_Open_Brace):
            self.step_link(-1)
        elif pressed(dpg.mvKey_Close_Brace):
            self.step_link(1)
        elif pressed(dpg.mvKey_Comma):
            self.step_key(-1)
        elif pressed(dpg.mvKey_Period):
            self.step_key(1)


def _dashed(dl: int, a: np.ndarray, b: np.ndarray, colour: tuple, thickness: float = 2,
            dash: float = 6.0) -> None:
    """DPG has no dashed lines: draw every other piece."""
    length = float(np.linalg.norm(b - a))
    n = max(1, int(length / dash))
    for i in range(0, n, 2):
        p = a + (b - a) * (i / n)
        q = a + (b - a) * (min(i + 1, n) / n)
        dpg.draw_line(p, q, color=colour, thickness=thickness, parent=dl)
