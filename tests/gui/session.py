"""Scripted session: palette add, link, param edit, trace segment, timing handle, undo/redo,
save; then the saved document and key pixels of the screenshot are checked.

usage: python session.py OUT_DIR"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import editor_nodes
import numpy as np
from common import add_exaggerate, add_retime, check, frames, near, pixel

from nodegraph.editor import app, theme
from nodegraph.editor.state import EditorState
from nodes import CATEGORIES

OUT = Path(sys.argv[1])
failures: list[str] = []


def script(ed):
    s, dpg = ed.state, ed.dpg
    yield from frames(ed, 3)
    # 1. add a node from the palette: Tab, type, Enter
    ed.open_palette()
    dpg.set_value(ed.palette_input, "add")
    ed._palette_search(None, "add")
    yield
    check(ed._palette_hits[0] == "test.add", f"palette top hit {ed._palette_hits[:3]}")
    ed.palette_accept()
    ed.settle()
    check("add" in s.graph.nodes, f"node not added: {list(s.graph.nodes)}")
    check(not dpg.is_item_shown(ed.palette), "palette still open")
    # 2. link through the editor's link callback (output attr, input attr), then a refusal
    s.add_node("test.value", (40, 420))
    ed.settle()
    src, dst = ed.nodes.ref_attr["value.x"], ed.nodes.ref_attr["add.a"]
    ed.nodes._on_link(None, (src, dst))
    ed.settle()
    check(s.graph.source_of("add.a") == "value.x", "link not made")
    check(len(ed.nodes.link_items) == 6, f"links drawn: {len(ed.nodes.link_items)}")
    ed.nodes._on_link(None, (ed.nodes.ref_attr["front_video.video"], ed.nodes.ref_attr["add.b"]))
    yield
    check("type mismatch" in s.status.text, f"refusal not explained: {s.status.text}")
    # 3. edit a param in the inspector: select, set the slider, release
    s.selection = ["value"]
    ed.settle()
    w = ed.inspector.widgets["value"]
    dpg.set_value(w, 4.5)
    ed.inspector._committed(None, w)
    ed.settle()
    check(s.graph.value("add.x") == 4.5, f"add.x = {s.graph.value('add.x')}")
    check("evaluated value, add" in s.status.text, f"status: {s.status.text}")
    # 3b. a curve param's handles: add a point (button), drag it (written on release), remove
    s.selection = ["exag"]
    ed.settle()
    ch = ed.inspector.curves["curve"]
    check(ch.points == [], f"curve points {ch.points}")
    dpg.get_item_callback(ch.add_button)()
    ed.settle()
    check(s.graph.nodes["exag"].params["curve"] == [[0.0, 1.0], [1.0, 1.0]], "curve add")
    dpg.get_item_callback(ed.inspector.curves["curve"].add_button)()  # a third, in the middle
    ed.settle()
    ch = ed.inspector.curves["curve"]
    check(len(ch.handles) == 3, f"curve handles {len(ch.handles)}")
    steps = len(s.graph.history.done)
    dpg.set_value(ch.handles[1], (2.0, 2.5))  # past its right neighbour: x is kept inside
    ch._moved(ch.handles[1], None, 1)
    check(s.graph.nodes["exag"].params["curve"][1] == [0.5, 1.0], "written before release")
    ed.settle()
    curve = s.graph.nodes["exag"].params["curve"]
    check(curve == [[0.0, 1.0], [0.999, 2.5], [1.0, 1.0]], f"dragged curve {curve}")
    check(len(s.graph.history.done) == steps + 1, "a drag is one undo step")
    ch = ed.inspector.curves["curve"]
    ch.remove()  # the point last dragged
    ed.settle()
    check(s.graph.nodes["exag"].params["curve"] == [[0.0, 1.0], [1.0, 1.0]], "curve remove")
    s.undo()
    ed.settle()
    check(len(ed.inspector.curves["curve"].handles) == 3, "undo remove")
    check(s.graph.value("exag.clip") is not None, f"exag: {s.node_view('exag').error}")
    # 4. draw a segment in the trace viewer (the panel's commit path; gestures.py drags)
    s.selection = ["trace"]
    s.follow_selection()
    s.frame = 12
    ed.settle()
    ed.panels['trace'].link = "head"
    ed.panels['trace'].commit_segment("front", "head", [[150.0, 60.0], [200.0, 20.0]])
    ed.settle()
    key = s.graph.value("trace.trace")[12]
    check(key.segments["front"]["head"].tolist() == [[150, 60], [200, 20]], "segment not set")
    # 5. the timing handle: a slope written by the curves viewer
    s.selection = ["timing"]
    s.follow_selection()
    ed.show("curves")
    ed.settle()
    handles = ed.panels['curves'].handle_items()
    check(len(handles) == 3, f"handles: {len(handles)}")
    ed.panels['curves'].set_slope(1, 2.0)
    ed.settle()
    check(s.graph.value("timing.timing").slopes == (1.0, 2.0, 1.0), "slope not written")
    # 5b. a knot box of the real timing curve: dragged along the curve, written on release
    s.selection = ["retime"]
    s.follow_selection()
    ed.settle()
    knots = ed.panels['curves'].knot_items()
    check(len(knots) == 3, f"knot boxes: {len(knots)}")
    before_fig = ed.panels['3d'].figure.positions.copy()
    knot = ed.panels['curves'].knot_items()[0]  # keyframe 1 (motion 0.5 s), next key at 1.0 s
    dpg.set_value(knot, (0.7, 0.625))  # half-way to the interval middle (0.75 s)
    ed.panels['curves']._knot_moved(knot, None, 1)
    check(s.graph.nodes["retime"].params["knots"] == [], "a knot written before release")
    ed.settle()  # the mouse is up: the drag is written once
    off = s.graph.value("retime.timing").controls.offsets
    check(abs(off[1] - 0.5) < 1e-6 and off[2] == 0.0, f"knot offsets {off}")
    check(s.graph.nodes["retime"].params["knots"] == [0.0, 0.5, 0.0, 0.0, 0.0],
          f"knots param {s.graph.nodes['retime'].params['knots']}")
    check(abs(s.graph.value("retime.timing").knot_motion[1] - 0.625) < 1e-6, "knot motion time")
    check(ed.panels['3d'].figure is not None and ed.panels['3d']._figure_of.obj is
          s.graph.value("retime.clip"), "3D viewer not on the re-timed clip")
    check(not np.allclose(ed.panels['3d'].figure.positions, before_fig), "3D figure unchanged")
    s.undo()
    ed.settle()
    check(s.graph.value("retime.timing").controls.offsets[1] == 0.0, "undo knot")
    s.redo()
    ed.settle()
    check(s.graph.value("retime.timing").controls.offsets[1] == 0.5, "redo knot")
    # 6. undo the slope and the segment, redo both
    s.undo()  # the knot
    s.undo()
    s.undo()
    ed.settle()
    check(s.graph.value("timing.timing").slopes == (1.0, 1.0, 1.0), "undo slope")
    check("head" not in s.graph.value("trace.trace")[12].segments["front"] or
          s.graph.value("trace.trace")[12].segments["front"]["head"].tolist() != [[150, 60],
                                                                                 [200, 20]],
          "undo segment")
    s.redo()
    s.redo()
    s.redo()
    ed.settle()
    check(s.graph.value("timing.timing").slopes == (1.0, 2.0, 1.0), "redo slope")
    # 7. save, and a screenshot with the trace and 3D viewers showing
    check(s.save(OUT / "session.graph.json"), f"save: {s.status.text}")
    s.selection = ["trace", "solve"]
    s.follow_selection()
    ed.show("3d")
    ed.show("trace")
    shot = ed.screenshot(OUT / "session.png")
    a, b = ed.panels['trace'].to_screen("front", [[150.0, 60.0], [200.0, 20.0]])
    mid = (a + b) / 2 + ed.dpg.get_item_rect_min(ed.panels['trace'].drawlist)
    check(near(pixel(shot, mid), theme.SELECTED[:3], 60), f"segment pixel {pixel(shot, mid)}")
    title = ed.dpg.get_item_rect_min(ed.nodes.node_items["add"])
    check(near(pixel(shot, (title[0] + 30, title[1] + 6)), dict(CATEGORIES)["editing"], 40),
          f"editing title colour {pixel(shot, (title[0] + 30, title[1] + 6))}")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    # 8. closing with unsaved changes asks first
    s.set_param("value", "value", 2.0)
    ed.settle()
    ed._on_close()
    yield
    check(dpg.is_item_shown(ed.ask) and not ed.quit, "no prompt before closing unsaved work")
    dpg.hide_item(ed.ask)


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    g = editor_nodes.sample_graph()
    add_retime(g)
    add_exaggerate(g)
    st = EditorState(g)
    rc = app.run(st, size=(1280, 780), script=script)
    doc = json.loads((OUT / "session.graph.json").read_text())
    check(doc["format"] == "rotograph.graph", "saved format")
    check(["value.x", "add.a"] in doc["links"], "saved link")
    check(doc["nodes"]["value"]["params"]["value"] == 4.5, "saved param")
    check(doc["nodes"]["timing"]["params"]["slopes"] == [1.0, 2.0, 1.0], "saved slopes")
    check(len(doc["nodes"]["exag"]["params"]["curve"]) == 3, "saved curve")
    check(doc["nodes"]["retime"]["params"]["knots"] == [0.0, 0.5, 0.0, 0.0, 0.0], "saved knots")
    key12 = next(k for k in doc["nodes"]["trace"]["params"]["trace"]["keyframes"]
                 if k["frame"] == 12)
    check(key12["segments"]["front"]["head"] == [[150.0, 60.0], [200.0, 20.0]], "saved segment")
    check(doc["nodes"]["add"]["pos"] != [0, 0], "saved position")
    print("session ok")
    return rc


if __name__ == "__main__":
    sys.exit(main())
