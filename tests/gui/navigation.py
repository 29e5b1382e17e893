"""Navigation and daily-use gestures through xdotool: wheel zoom about the cursor, frame
all (a view change: document and undo stack untouched), palette placement in free space,
playback at the clip's own fps (a fake clock), a list param edited as a table.

usage: python navigation.py OUT_DIR"""

from __future__ import annotations

import sys
from pathlib import Path

import editor_nodes
import numpy as np
from common import add_retime, check, frames, screen_xy, wait, xdo

from nodegraph.editor import app
from nodegraph.editor.state import EditorState

OUT = Path(sys.argv[1])


def document(s) -> tuple:
    g = s.graph
    return (len(g.history.done), g.version,
            tuple((n, x.pos, repr(x.params)) for n, x in g.nodes.items()))


def rects(ed) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    dpg = ed.dpg
    return {n: (np.asarray(dpg.get_item_rect_min(i), float),
                np.asarray(dpg.get_item_rect_max(i), float))
            for n, i in ed.nodes.node_items.items()}


def overlaps(a, b) -> bool:
    return bool(np.all(a[0] < b[1]) and np.all(b[0] < a[1]))


def script(ed):
    s, dpg, ne = ed.state, ed.dpg, ed.nodes
    yield from frames(ed, 5)
    ed.settle()
    before = document(s)
    # 1. the wheel zooms about the cursor: the document point under it stays under it
    sx, sy = screen_xy(ed, ne.node_items["solve"], 0.5, 0.1)
    xdo("mousemove", sx, sy)
    yield from wait(ed, 0.2)
    z0 = ne.zoom
    under = ne.to_doc(np.array([sx, sy], float) - ne.grid_origin())
    for _ in range(3):
        xdo("click", 4)  # wheel up
        yield from wait(ed, 0.15)
    yield from frames(ed, 3)
    check(ne.zoom > z0 * 1.3, f"wheel zoom {z0} -> {ne.zoom}")
    after = ne.to_doc(np.array([sx, sy], float) - ne.grid_origin())
    check(np.abs(after - under).max() < 6, f"point under the cursor moved {under} -> {after}")
    x, y = screen_xy(ed, ne.node_items["solve"], 0.5, 0.1)
    check(abs(x - sx) < 12 and abs(y - sy) < 12, f"node under the cursor moved to {(x, y)}")
    check(document(s) == before, "zooming changed the document or the undo stack")
    # 2. frame all (Home): every node inside the canvas; a view change only
    xdo("key", "Home")
    yield from frames(ed, 4)
    c0, c1 = ne.canvas_rect()
    for n, (lo, hi) in rects(ed).items():
        check(np.all(lo >= c0 - 1) and np.all(hi <= c1 + 1), f"{n} outside the canvas {lo, hi}")
    check(document(s) == before, "frame all changed the document or the undo stack")
    check(not s.graph.history.done or s.graph.history.done[-1] is not None, "undo stack")
    # 3. a node from the palette lands in free space next to the selection
    s.selection = ["solve"]
    ed.open_palette()
    dpg.set_value(ed.palette_input, "add")
    ed._palette_search(None, "add")
    yield
    ed.palette_accept()
    ed.settle()
    yield from frames(ed, 3)
    new = [n for n in s.graph.nodes if n not in {m for m, *_ in before[2]}]
    check(len(new) == 1, f"palette added {new}")
    r = rects(ed)
    hit = [n for n in r if n != new[0] and overlaps(r[n], r[new[0]])]
    check(not hit, f"new node {new[0]} overlaps {hit}")
    check(s.graph.nodes[new[0]].pos[0] > s.graph.nodes["solve"].pos[0], "not beside the selection")
    # 4. playback at the clip's own rate, on a fake clock
    s.selection = ["retime"]
    s.follow_selection()
    ed.show("3d")
    ed.settle()
    v3d = ed.panels["3d"]
    check(abs(v3d.play_fps() - 24.0) < 1e-6, f"playback fps {v3d.play_fps()} (the clip's is 24)")
    now = [100.0]
    v3d.clock = lambda: now[0]
    s.frame = 0
    v3d._toggle_play()
    for t, want in ((0.0, 0), (0.5, 12), (1.0, 24), (2.1, 1)):  # 49 frames: 50 wraps to 1
        now[0] = 100.0 + t
        yield from frames(ed, 1)
        check(s.frame == want, f"real time at {t} s: frame {s.frame}, want {want}")
    dpg.set_value(v3d.mode, "every frame")
    s.frame, now[0] = 0, 200.0
    v3d._last_step = now[0]
    for k in range(1, 4):
        now[0] += 1.0  # a slow draw: every frame still shows, one per tick
        yield from frames(ed, 1)
        check(s.frame == k, f"every frame: frame {s.frame}, want {k}")
    v3d.playing = False
    # 5. a list param as a table: one cell typed, then a row removed; one undo step each
    s.selection = ["path"]
    yield from frames(ed, 3)
    table = ed.inspector.tables.get("points")
    check(table is not None, f"no table for path.points: {list(ed.inspector.tables)}")
    steps = len(s.graph.history.done)
    cx, cy = screen_xy(ed, table.cells[(2, 0)])
    xdo("mousemove", cx, cy)
    yield from wait(ed, 0.15)
    xdo("click", 1)
    yield from wait(ed, 0.2)
    xdo("key", "ctrl+a")
    xdo("type", "2.5")
    yield from wait(ed, 0.2)
    xdo("key", "Return")
    yield from wait(ed, 0.3)
    ed.settle()
    pts = s.graph.nodes["path"].params["points"]
    check(pts[2][0] == 2.5, f"table cell edit: {pts}")
    check(len(s.graph.history.done) == steps + 1, "a cell edit is one undo step")
    yield from frames(ed, 3)
    table = ed.inspector.tables["points"]
    bx, by = screen_xy(ed, table.remove_buttons[0])
    xdo("mousemove", bx, by)
    yield from wait(ed, 0.15)
    xdo("click", 1)
    yield from wait(ed, 0.3)
    ed.settle()
    ed.screenshot(OUT / "table.png")
    check(len(s.graph.nodes["path"].params["points"]) == 2,
          f"row not removed (button at {bx, by}): {s.graph.nodes['path'].params['points']}")
    check(len(s.graph.history.done) == steps + 2, "a row removed is one undo step")
    s.undo()
    ed.settle()
    check(len(s.graph.nodes["path"].params["points"]) == 3, "undo of the row removal")
    ed.screenshot(OUT / "navigation.png")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    print("navigation ok")


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    g = editor_nodes.sample_graph()
    g.add_node("test.value", "value", pos=(640, 10))
    add_retime(g)
    return app.run(EditorState(g), size=(1280, 780), script=script)


if __name__ == "__main__":
    sys.exit(main())
