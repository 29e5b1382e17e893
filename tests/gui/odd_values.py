"""Viewers fed values they have never seen: a 1-frame clip, a 150-joint skeleton, a trace
whose keyframes name views the trace lacks (and more views than a panel shows). No viewer
may fail (ed.errors) and each stays usable: every viewer is shown on each value in turn.
A node that failed (or whose upstream failed) is said by the viewer following it, a
node of a type this install lacks keeps its links drawn, and a param name the file
misspells is said on opening and on its node (its default is in force).

usage: python odd_values.py OUT_DIR"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import check, frames, open_document

from nodegraph import NodeType, Output, Param
from nodegraph.editor import app
from nodegraph.graph import Graph
from nodes.anim import Clip
from nodes.anim.skeleton import Joint, Skeleton

OUT = Path(sys.argv[1])
SHOTS = "--shots" in sys.argv
OPENED = ""  # the status on opening the graph file


def odd_clip(ctx, inputs, params):
    kind = params["kind"]
    if kind == "broken":
        raise ValueError("this clip cannot be read")
    if kind == "many_joints":  # a chain of 150 joints (a tail, a rope): 5 frames
        joints = tuple(Joint(f"j{i}", i - 1, (0.0, 0.01 if i else 0.0, 0.0)) for i in range(150))
        sk, n = Skeleton("rope150", joints), 5
    else:  # one frame of the default figure
        from nodes.anim.skeleton import humanoid17

        sk, n = humanoid17(), 1
    root = np.zeros((n, 3))
    root[:, 1] = 0.9
    return {"clip": Clip(sk, 24.0, root, np.zeros((n, len(sk), 3)))}


def odd_trace() -> dict:
    """Keyframes naming views the trace does not have; eight views, sources missing."""
    views = {f"v{i}": {"source": f"missing_{i}.mp4", "size": [640, 360]} for i in range(8)}
    seg = {"Hips": [[320.0, 180.0], [320.0, 160.0]]}
    return {"format": "rotograph.trace", "version": 1, "skeleton": "humanoid17", "views": views,
            "keyframes": [{"frame": 0, "segments": {"ghost": seg, "v0": seg}},
                          {"frame": 3, "segments": {"nowhere": seg}}]}


def registry():
    reg = Graph().registry
    reg.add(NodeType("test.odd_clip", "rotoscope", "A clip of an odd shape.",
                     outputs=(Output("clip", "clip"),), compute=odd_clip,
                     params=(Param("kind", "choice", "one_frame",
                                   choices=("one_frame", "many_joints", "broken")),)))
    return reg


def document() -> dict:
    nodes = {
        "one": ("test.odd_clip", {"kind": "one_frame"}, (40, 40)),
        "rope": ("test.odd_clip", {"kind": "many_joints"}, (40, 220)),
        "bad": ("test.odd_clip", {"kind": "broken"}, (40, 400)),
        "floor": ("editing.floor_contact", {"contact_tl": 0.02}, (260, 400)),  # a typo
        "vendor": ("vendor.retarget", {"rig": "x"}, (480, 400)),  # not installed here
        "bvh": ("output.export_bvh", {}, (700, 400)),
        "trace": ("rotoscope.stick_trace", {"trace": odd_trace()}, (300, 40)),
        "lost": ("rotoscope.stick_trace", {"file": "no_such.trace.json"}, (300, 220)),
        "text": ("rotoscope.stick_trace", {"trace": "hello"}, (520, 220)),  # not JSON
    }
    return {"format": "rotograph.graph", "version": 1,
            "nodes": {n: {"type": t, "params": p, "pos": list(xy)}
                      for n, (t, p, xy) in nodes.items()},
            "links": [["bad.clip", "floor.clip"], ["floor.clip", "vendor.clip"],
                      ["vendor.out", "bvh.clip"]]}


def script(ed):
    s = ed.state
    yield from frames(ed, 3)
    for nid in ("one", "rope", "trace"):
        s.selection = [nid]
        s.follow_selection()
        for name in list(ed.tabs):
            ed.show(name)
            ed.settle(3)
            yield
            if SHOTS:
                ed.screenshot(OUT / f"odd_{nid}_{name}.png")
        check(not ed.errors, f"{nid}: viewer errors: {ed.errors}")
    # the unknown type's node keeps its links, drawn like any other
    g = s.graph
    check(g.nodes["vendor"].is_placeholder, "vendor.retarget is installed?")
    check(len(ed.nodes.link_items) == len(g.links()) == 3,
          f"links drawn {len(ed.nodes.link_items)} of {g.links()}")
    # more views than the panel shows: said, not dropped silently
    title = ed.dpg.get_value(ed.panels["trace"].title)
    check("6 of 10 views" in title, f"trace title: {title!r}")
    # a failed node, and a node whose upstream failed, are said where they are followed
    for nid, viewer, want in (("floor", "3d", "not run: bad failed: ValueError: this clip cannot"),
                              ("lost", "trace", "failed: trace file not found"),
                              ("text", "trace", "failed: the inline trace is not JSON text")):
        s.selection = [nid]
        s.follow_selection()
        ed.show(viewer)
        ed.settle(3)
        note = ed.panels[viewer].note
        check(want in note, f"{viewer} following {nid} says {note!r}")
        if SHOTS:
            ed.screenshot(OUT / f"failed_{nid}_{viewer}.png")
    # the misspelt param: on opening, on its node and in the inspector
    check("unknown parameter 'contact_tl'" in OPENED and "'contact_tol'" in OPENED,
          f"status on opening: {OPENED!r}")
    check(any("contact_tl" in w for w in s.node_view("floor").warnings), "not on the node")
    badge = ed.dpg.get_value(ed.nodes.status_items["trace"][0])
    check(badge.endswith("2 warnings"), f"trace's badge: {badge!r}")  # its two keyframes'
    said = s.graph.node_state("trace").warnings
    check(all("'ghost'" in w or "'nowhere'" in w for w in said), f"trace warns {said}")
    s.selection = ["floor"]
    ed.settle(3)
    said = [ed.dpg.get_value(t) for t in ed.dpg.get_item_children(ed.inspector.group, 1)
            if ed.dpg.get_item_type(t) == "mvAppItemType::mvText"]
    check(any("contact_tl" in str(t) for t in said), f"inspector: {said}")
    s.frame = 3  # scrub past the one-frame clip's end
    for name in list(ed.tabs):
        ed.show(name)
        ed.settle(3)
    check(not ed.errors, f"viewer errors after a scrub: {ed.errors}")
    print("odd values ok")


def main() -> int:
    global OPENED
    st = open_document(OUT / "odd.graph.json", document(), registry())
    if st is None:
        return 1
    OPENED = st.status.text
    return app.run(st, size=(1280, 780), screenshot=OUT / "odd.png", frames=3, script=script)


if __name__ == "__main__":
    sys.exit(main())
