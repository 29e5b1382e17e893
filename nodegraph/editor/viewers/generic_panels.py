"""Generic viewer panels: any output as text (report), an image, rows as a table."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import dearpygui.dearpygui as dpg
import numpy as np

from .base import Same, output_of_type
from .registry import ViewerContext

MAX_TEXT = 20000
MAX_ROWS = 500
IMG_W, IMG_H = 320, 240


def as_text(value: Any) -> str:
    """A value as readable text (JSON when it is JSON-like, else repr), shortened."""
    try:
        text = json.dumps(value, indent=1, default=lambda o: repr(o)[:200])
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + "\n…"


def rows_of(value: Any) -> tuple[list[str], list[list[str]]] | None:
    """(columns, rows) of a list of objects, a list of lists, or an object of lists."""
    if isinstance(value, Mapping):
        lists = {k: v for k, v in value.items() if isinstance(v, list) and v}
        if lists:
            k, v = next(iter(lists.items()))
            value = [x if isinstance(x, Mapping) else {k: x} for x in v]
        else:
            return None
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        return None
    if all(isinstance(r, Mapping) for r in value):
        cols: list[str] = []
        for r in value:
            cols += [str(c) for c in r if str(c) not in cols]
        return cols, [[_cell(r.get(c)) for c in cols] for r in value[:MAX_ROWS]]
    if all(isinstance(r, Sequence) and not isinstance(r, str) for r in value):
        n = max(len(r) for r in value)
        return [str(i) for i in range(n)], [[_cell(x) for x in r] for r in value[:MAX_ROWS]]
    return None


def _cell(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


class _Followed:
    kind = ""
    ports: tuple[str, ...] = ()

    def __init__(self, ctx: ViewerContext):
        self.state = ctx.state
        self._shown: Any = None

    def value(self) -> tuple[str | None, Any]:
        nid = self.state.viewer_nodes.get(self.kind)
        g = self.state.graph
        if nid not in g.nodes:
            return None, None
        found = output_of_type(g, nid, *self.ports)
        return nid, (found[1] if found else None)

    def changed(self) -> tuple[str | None, Any] | None:
        """(node, value) when either differs from what is shown, else None; marks it shown."""
        nid, value = self.value()
        key = (nid, Same(value))
        if key == self._shown:
            return None
        self._shown = key
        dpg.set_value(self.title, f"{self.kind}: {nid}" if nid else
                      f"{self.kind}: select a node")
        return nid, value


class ReportPanel(_Followed):
    kind = "report"
    ports = ("report", "json", "str", "float", "int", "bool", "files")

    def __init__(self, ctx: ViewerContext):
        super().__init__(ctx)
        with dpg.group(parent=ctx.parent):
            self.title = dpg.add_text("report: select a node", color=(230, 230, 120))
            self.text = dpg.add_input_text(multiline=True, readonly=True, width=ctx.width,
                                           height=ctx.height - 40)

    def resize(self, width: int, height: int) -> None:
        dpg.configure_item(self.text, width=width, height=max(40, height - 40))

    def update(self) -> None:
        shown = self.changed()
        if shown is not None:
            nid, value = shown
            dpg.set_value(self.text, as_text(value) if nid else "")


class TablePanel(_Followed):
    kind = "table"
    ports = ("report", "json")

    def __init__(self, ctx: ViewerContext):
        super().__init__(ctx)
        with dpg.group(parent=ctx.parent):
            self.title = dpg.add_text("table: select a node", color=(230, 230, 120))
            self.holder = dpg.add_child_window(width=ctx.width, height=ctx.height - 40)

    def resize(self, width: int, height: int) -> None:
        dpg.configure_item(self.holder, width=width, height=max(40, height - 40))

    def update(self) -> None:
        shown = self.changed()
        if shown is None:
            return
        value = shown[1]
        dpg.delete_item(self.holder, children_only=True)
        table = rows_of(value)
        if table is None:
            dpg.add_text("no rows to show", parent=self.holder, color=(150, 150, 150))
            return
        cols, rows = table
        with dpg.table(parent=self.holder, header_row=True, resizable=True,
                       borders_innerV=True, row_background=True):
            for c in cols:
                dpg.add_table_column(label=c)
            for r in rows:
                with dpg.table_row():
                    for x in r:
                        dpg.add_text(x)


class ImagePanel(_Followed):
    kind = "image"
    ports = ("image",)

    def __init__(self, ctx: ViewerContext):
        super().__init__(ctx)
        with dpg.texture_registry():
            self.data = np.zeros(IMG_W * IMG_H * 3, np.float32)
            self.texture = dpg.add_raw_texture(IMG_W, IMG_H, self.data,
                                               format=dpg.mvFormat_Float_rgb)
        with dpg.group(parent=ctx.parent):
            self.title = dpg.add_text("image: select a node", color=(230, 230, 120))
            s = min(ctx.width / IMG_W, (ctx.height - 40) / IMG_H)
            self.drawlist = dpg.add_drawlist(width=int(IMG_W * s), height=int(IMG_H * s))
            self.scale = s

    def update(self) -> None:
        import cv2

        shown = self.changed()
        if shown is None:
            return
        value = shown[1]
        dpg.delete_item(self.drawlist, children_only=True)
        img = value
        if isinstance(value, str):
            img = cv2.imread(value)
        if not isinstance(img, np.ndarray) or img.ndim not in (2, 3):
            return
        img = np.asarray(img)
        if img.dtype != np.uint8:
            img = np.clip(img * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        h, w = img.shape[:2]
        s = min(IMG_W / w, IMG_H / h)
        small = cv2.cvtColor(cv2.resize(img[:, :, :3], (max(1, int(w * s)), max(1, int(h * s)))),
                             cv2.COLOR_BGR2RGB)
        buf = self.data.reshape(IMG_H, IMG_W, 3)
        buf[:] = 0.12
        sh, sw = small.shape[:2]
        np.multiply(small, 1 / 255, out=buf[:sh, :sw], casting="unsafe")
        dpg.draw_image(self.texture, (0, 0), (sw * self.scale, sh * self.scale),
                       uv_max=(sw / IMG_W, sh / IMG_H), parent=self.drawlist)
