"""A graph file with bad links and bad values opens in the editor (a strict load refuses
it): the links are dropped and named on their nodes and on opening, the bad value is
marked on its node (which does not run on the default), and the inspector's buttons,
clicked with the real pointer, remove a misspelt param and put the default in place of
the refused value; saved, the graph loads strictly and runs.

usage: python broken_graph.py OUT_DIR [--shots]"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from common import check, frames, open_document, screen_xy, wait, xdo

from nodegraph import NodeType, Output, Param
from nodegraph.editor import app
from nodegraph.errors import GraphFormatError
from nodegraph.graph import Graph

OUT = Path(sys.argv[1])
SHOTS = "--shots" in sys.argv
OPENED = ""


def still_clip(ctx, inputs, params):
    from nodes.anim import Clip
    from nodes.anim.skeleton import humanoid17

    sk = humanoid17()
    n = int(params["frames"])
    root = np.zeros((n, 3)) + [0.0, 0.95, 0.0]
    return {"clip": Clip(sk, 24.0, root, np.zeros((n, len(sk), 3)))}


def registry():
    reg = Graph().registry
    if reg.get("test.still_clip") is not None:
        return reg
    reg.add(NodeType("test.still_clip", "rotoscope", "A figure standing still.",
                     outputs=(Output("clip", "clip"),), compute=still_clip,
                     params=(Param("frames", "int", 4, min=1, max=100),)))
    return reg


def document() -> dict:
    nodes = {
        "still": ("test.still_clip", {"frames": 4}, (40, 60)),
        "skel": ("rotoscope.skeleton", {}, (40, 260)),
        # a word where a number belongs, and a misspelt param beside it
        "floor": ("editing.floor_contact", {"contact_tol": "tight", "contact_tl": 0.02},
                  (320, 60)),
        "bvh": ("output.export_bvh", {}, (600, 60)),
    }
    return {"format": "rotograph.graph", "version": 1,
            "nodes": {n: {"type": t, "params": p, "pos": list(xy)}
                      for n, (t, p, xy) in nodes.items()},
            "links": [["still.clip", "floor.clip"], ["floor.clip", "bvh.clip"],
                      ["skel.skeleton", "bvh.clip"],  # a second link into one input
                      ["ghost.clip", "floor.clip"],  # from a node the file lacks
                      ["still.clip", "floor.nothing"]]}  # into an input the node lacks


def click(ed, item):
    x, y = screen_xy(ed, item)
    xdo("mousemove", x, y)
    yield from wait(ed, 0.2)
    xdo("click", 1)
    yield from wait(ed, 0.4)
    ed.settle()


def script(ed):
    s = ed.state
    g = s.graph
    yield from frames(ed, 3)
    check("dropped on opening" in OPENED or "bad value" in OPENED or "unknown" in OPENED,
          f"status on opening: {OPENED!r}")
    check("(+4 more, see the nodes)" in OPENED, f"status on opening: {OPENED!r}")
    check(sorted(g.links()) == [("floor.clip", "bvh.clip"), ("still.clip", "floor.clip")],
          f"links kept {g.links()}")
    check(len(ed.nodes.link_items) == 2, f"links drawn {len(ed.nodes.link_items)}")
    floor = s.node_view("floor")
    said = " | ".join(floor.warnings)
    for want in ("unknown parameter 'contact_tl'", "link ghost.clip -> floor.clip dropped",
                 "link still.clip -> floor.nothing dropped"):
        check(want in said, f"floor says {said!r}, not {want!r}")
    # the bad value is the node's error (not run on the default), said once
    check(floor.status == "error" and "bad value for 'contact_tol' in the file: 'tight'"
          in floor.error and "bad value" not in said, f"floor {floor}")
    check(any("skel.skeleton -> bvh.clip dropped" in w for w in s.node_view("bvh").warnings),
          f"bvh says {s.node_view('bvh').warnings}")
    badge = ed.dpg.get_value(ed.nodes.status_items["floor"][0])
    check("ERROR" in badge, f"floor badge {badge!r}")
    s.selection = ["floor"]
    ed.settle(3)
    buttons = ed.inspector.fix_buttons
    check(set(buttons) == {"contact_tl", "contact_tol"}, f"inspector buttons {buttons}")
    ed.screenshot(OUT / "broken_graph.png")
    # the real pointer on the inspector's buttons
    yield from click(ed, ed.inspector.fix_buttons["contact_tl"])
    check("contact_tl" not in g.nodes["floor"].extra.get("unknown_params", {}),
          f"typo still there: {g.nodes['floor'].extra}")
    check(g.modified, "removing the typo is an unsaved edit")
    yield from click(ed, ed.inspector.fix_buttons["contact_tol"])
    check("bad_params" not in g.nodes["floor"].extra, f"still marked: {g.nodes['floor'].extra}")
    check(s.node_view("floor").status in ("cached", "dirty") and not s.node_view("floor").error,
          f"floor after the fix: {s.node_view('floor')}")
    ed.screenshot(OUT / "broken_graph_fixed.png")
    check(s.save(OUT / "fixed.graph.json"), f"save: {s.status.text}")
    fixed = Graph.load(OUT / "fixed.graph.json", g.registry)  # strict: nothing left to refuse
    default = fixed.nodes["floor"].type.param("contact_tol").default
    check(fixed.nodes["floor"].params["contact_tol"] == default and "contact_tl" not in
          json.dumps(json.loads((OUT / "fixed.graph.json").read_text())["nodes"]["floor"]),
          "saved floor params")
    fixed.evaluate("floor")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    print("broken graph ok")


def main() -> int:
    global OPENED
    path = OUT / "broken.graph.json"
    st = open_document(path, document(), registry())
    if st is None:
        return 1
    try:
        Graph.load(path, registry())
        print("the strict load took the broken graph", file=sys.stderr)
        return 1
    except GraphFormatError:
        pass
    OPENED = st.status.text
    return app.run(st, size=(1280, 780), screenshot=OUT / "broken.png", frames=3, script=script)


if __name__ == "__main__":
    sys.exit(main())
