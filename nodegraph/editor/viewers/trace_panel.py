"""Trace viewer: front and side frames side by side with the stick figures over them.

Pick a link, drag on an image to draw its segment, drag an endpoint to adjust it.
The previous keyframe shows as an onion skin; interpolated/tracked suggestions are drawn
dashed until accepted (Enter). Every edit writes the node's inline trace param."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import cv2
import dearpygui.dearpygui as dpg
import numpy as np

from .. import theme
from ..state import EditorState
from . import data, edits
from .base import Drag, Same, inside, local_mouse, output_of_type

TEX_W, TEX_H = 320, 240  # each view's texture (frames are downscaled into it): about its
# size on screen at 1600x900 (≈312x234), so no texel is uploaded that is not seen
PICK_PX = 9.0
BACKGROUND = (0.12, 0.12, 0.14)  # texture outside the frame
FRAME_CACHE = 96  # downscaled frames kept for scrubbing (~0.23 MB each)


class TracePanel:
    def __init__(self, state: EditorState, parent: int | str, width: int, height: int):
        self.state = state
        self.link = ""
        self.drag: Drag | None = None
        self.preview: np.ndarray | None = None  # (2, 2) image px of the stroke being drawn
        self.views: list[str] = ["front", "side"]
        self._img_key: Any = None
        with dpg.texture_registry():
            # raw RGB: DPG uploads a raw texture on every frame, straight from this array (no
            # copy on a new frame, which scrubbing makes every frame); RGB is 3/4 of RGBA
            self.tex_data = [np.zeros(TEX_W * TEX_H * 3, np.float32) for _ in range(2)]
            self.textures = [dpg.add_raw_texture(TEX_W, TEX_H, d, format=dpg.mvFormat_Float_rgb)
                             for d in self.tex_data]
        with dpg.group(parent=parent):
            with dpg.group(horizontal=True):
                self.title = dpg.add_text("trace: select a stick-trace node", color=(230, 230, 120))
                self.frame_slider = dpg.add_slider_int(label="frame", width=260, min_value=0,
                                                       max_value=100, callback=self._scrub)
                self.link_combo = dpg.add_combo([], label="link", width=120,
                                                callback=lambda s, a: setattr(self, "link", a))
                self.twist = dpg.add_knob_float(label="twist", min_value=-180, max_value=180,
                                                callback=self._twist)
            with dpg.group(horizontal=True):
                draw_w = min(width - 150, 2 * TEX_W + 10)
                self.scale = (draw_w - 10) / (2 * TEX_W)
                self.draw_h = int(TEX_H * self.scale)
                self.drawlist = dpg.add_drawlist(width=draw_w, height=self.draw_h)
                self.keylist = dpg.add_listbox([], width=130, num_items=max(3, self.draw_h // 20),
                                               callback=self._pick_key)
        self.node: str | None = None
        self.value: Any = None
        self.tex_size = (TEX_W, TEX_H)
        self.content_size = [(TEX_W, TEX_H), (TEX_W, TEX_H)]  # the frame's part of each texture
        self._drawn: Any = None
        self._videos_for: Any = None
        self._controls: Any = None
        self.videos: dict[str, Any] = {}
        # RGB8 frames by (source, frame); each entry keeps its source alive
        self._frames: OrderedDict[tuple[int, int], tuple[Any, np.ndarray]] = OrderedDict()

    # --- geometry ------------------------------------------------------------------------
    def _view_origin(self, i: int) -> tuple[float, float]:
        return (i * (TEX_W * self.scale + 10), 0.0)

    def _img_scale(self, view: str) -> float:
        """Drawlist px per image px for one view (its frame fits the texture)."""
        w, h = self._view_size(view)
        return min(TEX_W / w, TEX_H / h) * self.scale

    def _view_size(self, view: str) -> tuple[int, int]:
        vid = self.videos.get(view)
        if vid is not None and getattr(vid, "size", None):
            return tuple(int(x) for x in vid.size)  # type: ignore[return-value]
        param = self._param_value() or {}
        size = param.get("views", {}).get(view, {}).get("size") if isinstance(param, dict) else None
        return (int(size[0]), int(size[1])) if size else (TEX_W, TEX_H)

    def to_screen(self, view: str, p: np.ndarray) -> np.ndarray:
        i = self.views.index(view)
        ox, oy = self._view_origin(i)
        return np.asarray(p, float) * self._img_scale(view) + [ox, oy]

    def to_image(self, xy: tuple[float, float]) -> tuple[str, np.ndarray] | None:
        for i, view in enumerate(self.views[:2]):
            ox, oy = self._view_origin(i)
            if ox <= xy[0] < ox + TEX_W * self.scale and 0 <= xy[1] < self.draw_h:
                return view, (np.asarray(xy, float) - [ox, oy]) / self._img_scale(view)
        return None

    # --- data from the graph ---------------------------------------------------------------
    def _videos(self) -> dict[str, Any]:
        """{view: frame source} for the followed trace node (see video_sources)."""
        if self.node is None or self.node not in self.state.graph.nodes:
            return {}
        return video_sources(self.state.graph, self.node, self.views)

    def edit_node(self) -> str | None:
        """The node whose inline trace edits are written: the followed node, else the nearest
        upstream one with a trace param (edits made over inbetween suggestions go there)."""
        g = self.state.graph
        if self.node is None or self.node not in g.nodes:
            return None
        order = [self.node] + sorted(g.ancestors(self.node), key=lambda a: -len(g.ancestors(a)))
        for n in order:
            nt = g.nodes[n].type
            if nt is not None and edits.trace_param(nt) is not None:
                return n
        return None

    def _param_name(self) -> str | None:
        n = self.edit_node()
        return edits.trace_param(self.state.graph.nodes[n].type) if n else None

    def _param_value(self) -> Any:
        n, name = self.edit_node(), self._param_name()
        return self.state.graph.nodes[n].params.get(name) if n and name else None

    def _editable_doc(self) -> Any:
        """The inline trace to edit: the param, else the trace read from the node's file."""
        doc = self._param_value()
        if isinstance(doc, str) and doc.strip():
            import json

            doc = json.loads(doc)
        n = self.edit_node()
        node = self.state.graph.nodes[n]
        if isinstance(doc, dict) and doc and not node.params.get("file"):
            return doc
        own = output_of_type(self.state.graph, n, "trace")
        return data.trace_document(own[1] if own else None) or doc

    def write_doc(self, new: dict) -> None:
        """Write the edited trace inline; a trace read from a file moves inline (one step)."""
        n, name = self.edit_node(), self._param_name()
        values: dict[str, Any] = {name: new}
        node = self.state.graph.nodes[n]
        if node.type.param("file") is not None and node.params.get("file"):
            values["file"] = ""
        self.state.set_params(n, values, label="trace edit")

    def keys(self) -> dict[int, Any]:
        return data.trace_keys(self.value)

    def links(self) -> list[str]:
        names: list[str] = []
        for key in self.keys().values():
            for per_view in key.segments.values():
                names += [k for k in per_view if k not in names]
        return names

    # --- per frame -------------------------------------------------------------------------
    def update(self) -> None:
        nid = self.state.viewer_nodes.get("trace")
        g = self.state.graph
        if nid != self.node:
            self.node, self.link = nid, ""
        if nid is None or nid not in g.nodes:
            dpg.delete_item(self.drawlist, children_only=True)
            return
        found = output_of_type(g, nid, "trace")
        self.value = found[1] if found else None
        views = data.trace_views(self.value) or ["front", "side"]
        self.views = views[:2]  # one view (a page of drawings) or the front/side pair
        sig = (Same(g), g.version, self.state.results_seen, nid, tuple(self.views))
        if sig != self._videos_for:  # looked up once per graph change, not per frame
            self._videos_for, self.videos = sig, self._videos()
        links = self.links()
        if not self.link and links:
            self.link = links[0]
        controls = (nid, tuple(links), self.link, tuple(self.keys()), self._frame_count(),
                    self.state.frame)
        if controls != self._controls:  # widget calls only when something changed
            self._controls = controls
            dpg.configure_item(self.link_combo, items=links)
            dpg.set_value(self.link_combo, self.link)
            dpg.set_value(self.title, f"trace: {nid}")
            dpg.configure_item(self.frame_slider, max_value=max(0, controls[4] - 1))
            dpg.set_value(self.frame_slider, self.state.frame)
            dpg.configure_item(self.keylist, items=[str(k) for k in controls[3]])
            if self.state.frame in self.keys():
                dpg.set_value(self.keylist, str(self.state.frame))
        self._upload_images()
        self._handle_pointer()
        key = (Same(self.value), self.state.frame, self.link, tuple(self.views), self._img_key,
               None if self.preview is None else self.preview.tobytes())
        if key != self._drawn:
            self._drawn = key
            self._draw()

    def _frame_count(self) -> int:
        counts = [int(getattr(v, "n_frames", 0) or 0) for v in self.videos.values() if v]
        keys = list(self.keys())
        return max(counts + [keys[-1] + 1 if keys else 1])

    def _upload_images(self) -> None:
        vids = self.videos
        key = (tuple(Same(vids.get(v)) for v in self.views), self.state.frame)
        if key == self._img_key:
            return
        self._img_key = key
        for i, view in enumerate(self.views[:2]):
            buf = self.tex_data[i].reshape(TEX_H, TEX_W, 3)
            rgb = self._small_frame(vids.get(view), self.state.frame)
            h, w = rgb.shape[:2] if rgb is not None else (0, 0)
            self.content_size[i] = (w, h) if rgb is not None else (TEX_W, TEX_H)
            buf[h:], buf[:h, w:] = BACKGROUND, BACKGROUND  # only the part the frame leaves
            if rgb is not None:  # in place: DPG reads this array, no copy
                np.multiply(rgb, 1 / 255, out=buf[:h, :w], casting="unsafe")

    def _small_frame(self, video: Any, frame: int) -> np.ndarray | None:
        """The frame downscaled into the texture, as RGB8; recent frames are kept."""
        key = (id(video), frame)
        hit = self._frames.get(key)
        if hit is not None and hit[0] is video:  # the entry keeps its source alive
            self._frames.move_to_end(key)
            return hit[1]
        img = data.video_frame(video, frame)
        if img is None:
            return None
        h, w = img.shape[:2]
        s = min(TEX_W / w, TEX_H / h)
        small = cv2.resize(img, (max(1, int(w * s)), max(1, int(h * s))),
                           interpolation=cv2.INTER_LINEAR)  # fast; frames only shrink ~2x
        if small.ndim == 2:
            small = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
        rgb = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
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
        for i, view in enumerate(self.views[:2]):
            ox, oy = self._view_origin(i)
            cw, ch = self.content_size[i]  # only the frame's part: no fill of the padding
            dpg.draw_image(self.textures[i], (ox, oy),
                           (ox + cw * self.scale, oy + ch * self.scale),
                           uv_max=(cw / TEX_W, ch / TEX_H), parent=dl)
            dpg.draw_text((ox + 4, oy + 2), view, size=14, parent=dl)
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
        colour = theme.SELECTED if link == self.link else theme.STROKE
        prov = key.provenance_of(view, link) if hasattr(key, "provenance_of") else "traced"
        if prov != "traced":
            _dashed(self.drawlist, a, b, theme.SUGGESTED)
        else:
            dpg.draw_line(a, b, color=colour, thickness=3 if link == self.link else 2,
                          parent=self.drawlist)
        dpg.draw_circle(a, 3, color=colour, fill=colour, parent=self.drawlist)
        dpg.draw_circle(b, 4, color=colour, parent=self.drawlist)

    # --- pointer ---------------------------------------------------------------------------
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
        seg = key.segment(view, self.link) if key is not None and hasattr(key, "segment") else (
            key.segments.get(view, {}).get(self.link) if key is not None else None)
        radius = PICK_PX / self._img_scale(view)
        if seg is not None:
            i = edits.nearest(np.asarray(seg), p, radius)
            if i is not None:  # adjust an endpoint: the other one stays
                self.drag = Drag(xy, "endpoint", (view, np.asarray(seg)[1 - i], 1 if i == 1 else 0))
                self.preview = np.asarray(seg, float).copy()
                return
        self.drag = Drag(xy, "draw", (view, p, 1))
        self.preview = np.array([p, p])

    def commit_segment(self, view: str, link: str, seg: np.ndarray) -> None:
        name = self._param_name()
        if name is None or self.node is None:
            self.state.say(f"{self.node}: no trace node upstream to write to", "error")
            return
        sizes = {v: self._view_size(v) for v in self.views[:2]}
        new = edits.set_segment(self._editable_doc(), self.state.frame, view, link, seg, sizes)
        self.write_doc(new)
        self.state.say(f"traced {link} in {view} at frame {self.state.frame}")

    # --- controls --------------------------------------------------------------------------
    def _scrub(self, sender: Any, frame: int) -> None:
        self.state.frame = int(frame)

    def _pick_key(self, sender: Any, value: str) -> None:
        self.state.frame = int(value)

    def _twist(self, sender: Any, degrees: float) -> None:
        name = self._param_name()
        if name and self.link and self._current_key() is not None:
            new = edits.set_twist(self._editable_doc(), self.state.frame, self.link, degrees)
            self.write_doc(new)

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

    def accept(self) -> None:
        """Enter: the shown suggestions (interpolated/tracked) become traced segments."""
        name = self._param_name()
        doc = self._editable_doc() if name else None
        key = self._current_key()
        if not isinstance(doc, dict) or key is None:
            return
        if self.edit_node() == self.node:
            doc = edits.accept_suggestions(doc, self.state.frame)
        else:  # copy what the downstream node suggests into the trace as drawn
            sizes = {v: self._view_size(v) for v in self.views[:2]}
            for view, links in key.segments.items():
                for link, seg in links.items():
                    if hasattr(key, "provenance_of") and key.provenance_of(view, link) != "traced":
                        doc = edits.set_segment(doc, self.state.frame, view, link, seg, sizes)
        self.write_doc(doc)
        self.state.say(f"accepted the suggestions at frame {self.state.frame}")


def video_sources(g: Any, nid: str, views: list[str]) -> dict[str, Any]:
    """Frame sources per view: the node's own video inputs, else those of nodes downstream
    (e.g. inbetween.front), else any video output named after the view (sync.front) or
    on a node whose id names it (front_video)."""
    out: dict[str, Any] = {}

    def inputs_of(n: str) -> None:
        nt = g.nodes[n].type
        for inp in nt.inputs if nt else ():
            src = g.source_of(f"{n}.{inp.name}")
            if inp.type == "video" and src is not None and inp.name not in out:
                out[inp.name] = g.value(src)

    inputs_of(nid)
    for d in sorted(g.descendants(nid)):
        inputs_of(d)
    for view in views:
        if out.get(view) is not None:
            continue
        for n in g.topological():
            nt = g.nodes[n].type
            for o in nt.outputs if nt else ():
                if o.type == "video" and (o.name == view or view in n):
                    value = g.value(f"{n}.{o.name}")
                    if value is not None:
                        out[view] = value
                        break
            if out.get(view) is not None:
                break
    # views still without footage take the graph's other video outputs in order
    used = {id(v) for v in out.values()}
    spare = [g.value(f"{n}.{o.name}") for n in g.topological() if g.nodes[n].type
             for o in g.nodes[n].type.outputs if o.type == "video"]
    spare = [v for v in spare if v is not None and id(v) not in used]
    for view in views:
        if out.get(view) is None and spare:
            out[view] = spare.pop(0)
    return {k: v for k, v in out.items() if v is not None}


def _dashed(dl: int, a: np.ndarray, b: np.ndarray, colour: tuple, dash: float = 6.0) -> None:
    """DPG has no dashed lines: draw every other piece."""
    length = float(np.linalg.norm(b - a))
    n = max(1, int(length / dash))
    for i in range(0, n, 2):
        p = a + (b - a) * (i / n)
        q = a + (b - a) * (min(i + 1, n) / n)
        dpg.draw_line(p, q, color=colour, thickness=2, parent=dl)
