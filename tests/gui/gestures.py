"""Real input through xdotool: a pin-to-pin link drag, a segment drawn on the trace image,
a timing handle dragged in the curves plot, a limb picked in the 3D view.

usage: python gestures.py OUT_DIR"""

from __future__ import annotations

import sys
from pathlib import Path

import editor_nodes
from common import add_retime, check, drag, frames, screen_xy, wait, xdo

from nodegraph.editor import app
from nodegraph.editor.state import EditorState

OUT = Path(sys.argv[1])


def pin(ed, ref: str, output: bool) -> tuple[int, int]:
    """The pin circle of a port: at the node's right edge (outputs) or left edge (inputs)."""
    dpg = ed.dpg
    text = dpg.get_item_children(ed.nodes.ref_attr[ref], 1)[0]
    node = ed.nodes.node_items[ref.split(".")[0]]
    _, y = screen_xy(ed, text)
    x = screen_xy(ed, node, 1.0 if output else 0.0)[0]
    return x + (-1 if output else 1), y


def script(ed):
    s, dpg = ed.state, ed.dpg
    yield from frames(ed, 5)
    # 1. link drag: value.x -> add.a
    yield from drag(ed, pin(ed, "value.x", True), pin(ed, "add.a", False), steps=8)
    ed.settle()
    check(s.graph.source_of("add.a") == "value.x", f"link drag failed: {s.graph.links()}")
    # a refused drag (float into a video input) draws nothing and says why
    yield from drag(ed, pin(ed, "value.x", True), pin(ed, "trace.front", False), steps=8)
    ed.settle()
    check(s.graph.source_of("trace.front") == "front_video.video", "refused link replaced one")
    check("already linked" in s.status.text or "type mismatch" in s.status.text,
          f"refusal: {s.status.text}")
    # 2. draw the head segment on the front image at frame 12
    s.selection = ["trace"]
    s.follow_selection()
    s.frame = 12
    ed.settle()
    ed.panels['trace'].link = "head"
    dl = ed.panels['trace'].drawlist
    a, b = ed.panels['trace'].to_screen("front", [[120.0, 150.0], [220.0, 60.0]])
    vx, vy = dpg.get_item_rect_min(dl)
    yield from drag(ed, (vx + a[0], vy + a[1]), (vx + b[0], vy + b[1]), steps=8)
    ed.settle()
    seg = s.graph.value("trace.trace")[12].segments["front"]["head"]
    check(abs(seg[0] - [120, 150]).max() < 4 and abs(seg[1] - [220, 60]).max() < 4,
          f"drawn segment {seg.tolist()}")
    # drag its tip endpoint to a new place
    c = ed.panels['trace'].to_screen("front", [[200.0, 100.0]])[0]
    yield from drag(ed, (vx + b[0], vy + b[1]), (vx + c[0], vy + c[1]), steps=6)
    ed.settle()
    seg = s.graph.value("trace.trace")[12].segments["front"]["head"]
    check(abs(seg[0] - [120, 150]).max() < 4 and abs(seg[1] - [200, 100]).max() < 4,
          f"endpoint drag {seg.tolist()}")
    # 3. drag the middle slope handle of the timing curve upwards
    s.selection = ["timing"]
    s.follow_selection()
    ed.show("curves")
    ed.settle()
    yield from wait(ed, 0.3)
    h = ed.panels['curves'].handle_items()[1]
    x, y = dpg.get_value(h)[:2]
    yield from plot_point_on_screen(ed, ed.panels['curves'].plot, x, y)
    sx, sy = ed.found
    yield from drag(ed, (sx, sy), (sx, sy - 60), steps=6)
    ed.settle()
    slopes = s.graph.value("timing.timing").slopes
    check(slopes[1] > 1.2 and slopes[0] == 1.0, f"slopes after handle drag {slopes}")
    # 3b. drag a knot box of the real timing curve up the curve (towards its next key)
    s.selection = ["retime"]
    s.follow_selection()
    ed.settle()
    yield from wait(ed, 0.3)
    k = ed.panels['curves'].knot_items()[0]  # keyframe 1 at motion 0.5 s; the next key is at 1.0 s
    x, y = dpg.get_value(k)[:2]
    yield from plot_point_on_screen(ed, ed.panels['curves'].plot, x, y)
    sx, sy = ed.found
    yield from plot_point_on_screen(ed, ed.panels['curves'].plot, x, y + 0.12)
    yield from drag(ed, (sx, sy), (sx, ed.found[1]), steps=6)
    ed.settle()
    off = s.graph.value("retime.timing").controls.offsets
    check(0.2 < off[1] <= 0.95 and off[2] == 0.0, f"knot offsets after drag {off}")
    check(len(s.graph.nodes["retime"].params["knots"]) == 5, "knots param not written")
    # 4. click a limb in the 3D view
    s.selection = ["solve"]
    s.follow_selection()
    ed.show("3d")
    ed.settle()
    yield from wait(ed, 0.2)
    v3d = ed.panels['3d']
    fig = v3d.figure
    uv, _ = v3d.orbit.project(fig.positions[v3d.current_index()], v3d.size)
    mid = (uv[3] + uv[4]) / 2  # the left shin: joint 4's bone
    vx, vy = dpg.get_item_rect_min(ed.panels['3d'].drawlist)
    xdo("mousemove", int(vx + mid[0]), int(vy + mid[1]))
    yield from wait(ed, 0.15)
    xdo("click", 1)
    yield from wait(ed, 0.3)
    check(ed.panels['3d'].limb == 4, f"picked limb {ed.panels['3d'].limb}")
    yield from drag(ed, (vx + mid[0], vy + mid[1]), (vx + mid[0] + 40, vy + mid[1]), steps=5,
                    keys=("ctrl",))
    ed.settle()
    over = s.graph.nodes["solve"].params["overrides"]
    check(list(over.get("12", {})) == ["l_leg"], f"overrides {over}")
    # 5. path viewer: click on empty ground adds a control point, right-click deletes it
    s.selection = ["path"]
    s.follow_selection()
    ed.show("path")
    ed.settle()
    yield from wait(ed, 0.2)
    before = len(s.graph.nodes["path"].params["points"])
    p = ed.panels['path'].to_screen([[2.0, 1.0]])[0]
    vx, vy = dpg.get_item_rect_min(ed.panels['path'].drawlist)
    xdo("mousemove", int(vx + p[0]), int(vy + p[1]))
    yield from wait(ed, 0.15)
    xdo("click", 1)
    yield from wait(ed, 0.3)
    ed.settle()
    pts = s.graph.nodes["path"].params["points"]
    check(len(pts) == before + 1 and any(abs(x - 2) < 0.1 and abs(z - 1) < 0.1 for x, z in pts),
          f"path click {pts}")
    xdo("click", 3)
    yield from wait(ed, 0.3)
    ed.settle()
    check(len(s.graph.nodes["path"].params["points"]) == before, "path right-click delete")
    ed.show("trace")
    ed.screenshot(OUT / "gestures.png")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    print("gestures ok")


def plot_point_on_screen(ed, plot: int, x: float, y: float):
    """Find the screen pixel of plot coordinates (x, y) by probing get_plot_mouse_pos."""
    dpg = ed.dpg
    cx, cy = screen_xy(ed, plot)
    samples = []
    for dx, dy in ((0, 0), (60, 40)):
        xdo("mousemove", cx + dx, cy + dy)
        yield from wait(ed, 0.15)
        samples.append(dpg.get_plot_mouse_pos())
    (px0, py0), (px1, py1) = samples
    sx, sy = 60 / (px1 - px0), 40 / (py1 - py0)
    ed.found = (int(cx + (x - px0) * sx), int(cy + (y - py0) * sy))


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    g = editor_nodes.sample_graph()
    g.add_node("test.value", "value", pos=(640, 10))
    g.add_node("test.add", "add", pos=(640, 130))
    add_retime(g)
    return app.run(EditorState(g), size=(1280, 780), script=script)


if __name__ == "__main__":
    sys.exit(main())
