"""Helpers for the GUI scripts (each runs in its own process under Xvfb: one viewport each)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ (editor_nodes)

import numpy as np  # noqa: E402


def frames(ed, n: int = 3):
    for _ in range(n):
        yield


def wait(ed, seconds: float, min_frames: int = 4):
    """Render frames for a while and at least `min_frames` of them: an X event reaches
    Dear PyGui at a frame's start, so on a loaded machine (a frame of 100 ms or more) a
    wait by the clock alone could end before the event was seen."""
    end = time.monotonic() + seconds
    n = 0
    while n < min_frames or time.monotonic() < end:
        n += 1
        yield


def xdo(*args: object) -> None:
    subprocess.run(["xdotool", *map(str, args)], check=True)


def screen_xy(ed, item: int, fx: float = 0.5, fy: float = 0.5) -> tuple[int, int]:
    """Screen pixel at a fraction of an item's rectangle (viewport sits at 0,0 under Xvfb)."""
    dpg = ed.dpg
    vx, vy = dpg.get_viewport_pos()
    x0, y0 = dpg.get_item_rect_min(item)
    x1, y1 = dpg.get_item_rect_max(item)
    return int(vx + x0 + fx * (x1 - x0)), int(vy + y0 + fy * (y1 - y0))


def drag(ed, a: tuple[float, float], b: tuple[float, float], steps: int = 6,
         button: int = 1, keys: tuple[str, ...] = ()):
    """A real pointer drag a -> b, ~100 ms between steps."""
    xdo("mousemove", int(a[0]), int(a[1]))
    yield from wait(ed, 0.15)
    for k in keys:
        xdo("keydown", k)
    xdo("mousedown", button)
    yield from wait(ed, 0.15)
    for i in range(1, steps + 1):
        t = i / steps
        xdo("mousemove", int(a[0] + t * (b[0] - a[0])), int(a[1] + t * (b[1] - a[1])))
        yield from wait(ed, 0.1)
    xdo("mouseup", button)
    for k in keys:
        xdo("keyup", k)
    yield from wait(ed, 0.2)


def pixel(path: Path, xy: tuple[float, float]) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not an image"
    return img[int(xy[1]), int(xy[0])][::-1].astype(int)  # RGB


def near(rgb: np.ndarray, want: tuple[int, int, int], tol: int = 40) -> bool:
    return bool(np.all(np.abs(np.asarray(rgb) - want) <= tol))


def check(cond: bool, what: str) -> None:
    if not cond:
        raise AssertionError(what)


def open_document(path: Path, doc: dict, registry):
    """`doc` written to `path` and opened as a user opens a file, in a fresh editor state on
    `registry`; None (the status said on stderr) when the editor refuses it."""
    import json

    from nodegraph.editor.state import EditorState
    from nodegraph.graph import Graph

    path.write_text(json.dumps(doc))
    st = EditorState(Graph(registry))
    if not st.open(path):
        print(st.status.text, file=sys.stderr)
        return None
    return st


def add_retime(g, pos: tuple[float, float] = (240, 470)) -> str:
    """A real editing.timing_curve (knots, slopes) on a moving toy clip: node 'retime'."""
    from nodegraph import NodeType, Output
    from nodes.anim import Clip
    from nodes.anim.skeleton import humanoid17
    from nodes.editing.timing_curve import TIMING_CURVE

    def moving_clip(ctx, inputs, params):
        sk, n = humanoid17(), 49
        root = np.zeros((n, 3))
        root[:, 0] = np.linspace(0.0, 2.0, n)  # walks +X, so a re-timing moves the figure
        root[:, 1] = 0.9
        return {"clip": Clip(sk, 24.0, root, np.zeros((n, len(sk), 3)))}

    reg = g.registry
    for port in ("report", "files"):
        if port not in reg.port_types():
            reg.add_port_type(port)
    if reg.get("test.moving_clip") is None:
        reg.add(NodeType("test.moving_clip", "rotoscope", "A clip walking along +X.",
                         outputs=(Output("clip", "clip"),), compute=moving_clip))
    if reg.get("editing.timing_curve") is None:
        reg.add(TIMING_CURVE)
    g.add_node("test.moving_clip", "walk", pos=pos)
    # unequal slopes: a knot (where the speed changes) then changes the clock
    g.add_node("editing.timing_curve", "retime",
               params={"intervals": 4, "slopes": [1.0, 2.0, 1.0, 1.0]}, pos=(pos[0] + 200, pos[1]))
    g.connect("walk.clip", "retime.clip")
    return "retime"


def add_exaggerate(g, pos: tuple[float, float] = (440, 560)) -> str:
    """editing.exaggerate (a `curve` param) on the walking clip of add_retime: node 'exag'."""
    from nodes.editing.exaggerate import EXAGGERATE

    if g.registry.get("editing.exaggerate") is None:
        g.registry.add(EXAGGERATE)
    g.add_node("editing.exaggerate", "exag", pos=pos)
    g.connect("walk.clip", "exag.clip")
    return "exag"



def empty_points(ed) -> list[tuple[float, float]]:
    """Screen points right of and below the canvas's centre with no drawn node within
    14 px (imnodes pans only from empty canvas; a pin is hovered 10 px around it)."""
    dpg, ne = ed.dpg, ed.nodes
    c0, c1 = ne.canvas_rect()
    rects = [(np.asarray(dpg.get_item_rect_min(i)), np.asarray(dpg.get_item_rect_max(i)))
             for i in ne.node_items.values() if dpg.is_item_shown(i)]
    out = []
    for fy in np.linspace(0.5, 0.95, 31):
        for fx in np.linspace(0.5, 0.95, 31):
            p = c0 + np.array([fx, fy]) * (c1 - c0)
            if not any(np.all(p >= lo - 14) and np.all(p <= hi + 14) for lo, hi in rects):
                out.append((float(p[0]), float(p[1])))
    return out


def find_empty(ed, found: list):
    """Frames until the pointer rests on empty canvas (no node, pin or link hovered: a
    link's curve is hovered near it too), its screen point appended to `found`."""
    dpg, ne = ed.dpg, ed.nodes
    for p in empty_points(ed)[::3]:
        xdo("mousemove", int(p[0]), int(p[1]))
        yield from frames(ed, 2)
        if not any(dpg.is_item_hovered(i) for i in [*ne.link_items, *ne.node_items.values()]):
            found.append(p)
            return
    c0, c1 = ed.nodes.canvas_rect()
    found.append((float(c1[0] - 10), float(c1[1] - 10)))
