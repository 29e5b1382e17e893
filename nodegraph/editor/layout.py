"""The window layout (panel proportions), remembered per user in the config folder.

Display-free: fractions in, pixel rectangles out. Never written beside a graph or in the
current folder."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

from ..fileio import atomic_write
from .recent import config_dir

FORMAT = "rotograph.layout"
VERSION = 1
MENU_H, STATUS_H, BAR = 26, 30, 6  # menu bar, status row, splitter thickness (px)


@dataclass
class Layout:
    top: float = 0.56  # the node editor row's share of the height
    nodes: float = 0.72  # the node editor's share of the top row (the inspector the rest)
    viewers: float = 0.5  # the left viewers' share of the bottom row
    maximised: bool = False  # the viewers fill the window

    def clamp(self) -> Layout:
        self.top = min(max(self.top, 0.15), 0.85)
        self.nodes = min(max(self.nodes, 0.3), 0.92)
        self.viewers = min(max(self.viewers, 0.15), 0.85)
        return self

    def sizes(self, w: int, h: int) -> dict[str, tuple[int, int]]:
        """Pixel (width, height) of each panel for a viewport of w x h."""
        avail = max(100, h - MENU_H - STATUS_H - 2 * BAR)
        top = 0 if self.maximised else int(avail * self.top)
        bottom = avail - top - (0 if self.maximised else BAR)
        nodes_w = int((w - BAR - 16) * self.nodes)
        left_w = int((w - BAR - 16) * self.viewers)
        return {"nodes": (nodes_w, top), "inspector": (w - nodes_w - BAR - 24, top),
                "left": (left_w, bottom), "right": (w - left_w - BAR - 24, bottom)}


def layout_file():
    return config_dir() / "layout.json"


def load_layout() -> Layout:
    try:
        d = json.loads(layout_file().read_text(encoding="utf-8"))
        if d.get("format") != FORMAT:
            return Layout()
        return Layout(float(d["top"]), float(d["nodes"]), float(d["viewers"]),
                      bool(d.get("maximised", False))).clamp()
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return Layout()


def save_layout(layout: Layout) -> None:
    try:
        atomic_write(layout_file(), json.dumps({"format": FORMAT, "version": VERSION,
                                                **asdict(layout)}, indent=1) + "\n")
    except OSError:
        pass  # a layout that cannot be remembered must not disturb editing
