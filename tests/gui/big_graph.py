"""A 2,000-node graph, then a 20,000-node one, opened as files: only the nodes in view are
drawn, real panning (from empty canvas, or begun on a node) draws the ones it brings in,
and nothing is lost: hidden nodes evaluate and keep their positions, links and params;
select, copy/paste, select all + delete + undo, frame-selected on a far node, the
palette's go-to, autosave and save all reach them.

usage: python big_graph.py OUT_DIR"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import editor_nodes
import numpy as np
from common import check, drag, find_empty, frames, open_document, screen_xy, wait, xdo

from nodegraph.editor import app, autosave
from nodegraph.graph import Graph

OUT = Path(sys.argv[1])
N, BIG = 2000, 20000
STEP, PER_ROW = (260.0, 170.0), 50


def document(n: int) -> dict:
    """value -> add -> add ... (each adds 1), in rows of PER_ROW: node a{k} holds k + 1."""
    nodes = {"v": {"type": "test.value", "params": {"value": 1.0}, "pos": [0.0, 0.0]}}
    for k in range(1, n):
        nodes[f"a{k}"] = {"type": "test.add", "params": {"offset": 1.0},
                          "pos": [STEP[0] * (k % PER_ROW), STEP[1] * (k // PER_ROW)]}
    links = [["v.x", "a1.a"]] + [[f"a{k - 1}.x", f"a{k}.a"] for k in range(2, n)]
    return {"format": "rotograph.graph", "version": 1, "nodes": nodes, "links": links}


def same_document(path: Path, want: dict) -> bool:
    """The file holds the same nodes (types, params, positions) and links as `want` as the
    engine writes it."""
    got = json.loads(path.read_text())
    ref = Graph.from_document(want, registry=editor_nodes.registry()).to_document()
    return got["nodes"] == ref["nodes"] and sorted(map(tuple, got["links"])) == \
        sorted(map(tuple, ref["links"]))


def settled_view(ed):
    """Frames until every node wanted in the view is built."""
    yield from frames(ed, 2)
    for _ in range(200):
        if not ed.nodes.waiting:
            return
        yield


def consistent(ed, what: str) -> None:
    """The drawn nodes sit at their document positions, every node inside the view is
    drawn, and exactly the links between drawn nodes exist."""
    s, ne, dpg = ed.state, ed.nodes, ed.dpg
    g = s.graph
    for nid in ne.shown:
        check(dpg.is_item_shown(ne.node_items[nid]), f"{what}: {nid} counted shown, is hidden")
        want = ne.to_grid(g.nodes[nid].pos)
        got = np.asarray(dpg.get_item_pos(ne.node_items[nid]), float)
        check(np.abs(got - want).max() < 1.0, f"{what}: {nid} drawn at {got}, is at {want}")
    lo, hi = ne.view_rect()
    inside = [n for n, x in g.nodes.items()
              if np.all(np.asarray(x.pos) >= lo) and np.all(np.asarray(x.pos) + 60 <= hi)]
    missing = [n for n in inside if n not in ne.shown]
    check(not missing, f"{what}: nodes in view not drawn: {missing[:5]}")
    ends = [dpg.get_item_configuration(link) for link in ne.link_items]
    drawn = {(ne.attr_ref[c["attr_1"]], ne.attr_ref[c["attr_2"]]) for c in ends}
    want_links = {(a, b) for a, b in g.links()
                  if a.split(".")[0] in ne.shown and b.split(".")[0] in ne.shown}
    check(drawn == want_links, f"{what}: links drawn {len(drawn)}, between drawn nodes "
                               f"{len(want_links)}: {sorted(drawn ^ want_links)[:4]}")


def pin(ed, ref: str, output: bool) -> tuple[int, int]:
    """A pin's circle: at its node's right edge (outputs) or left edge (inputs)."""
    text = ed.dpg.get_item_children(ed.nodes.ref_attr[ref], 1)[0]
    node = ed.nodes.node_items[ref.split(".")[0]]
    return screen_xy(ed, node, 1.0 if output else 0.0)[0], screen_xy(ed, text)[1]


def far_value_ok(s, nid: str, k: int) -> bool:
    return s.graph.value(f"{nid}.x") == float(k + 1)


def script(ed):
    s, ne, dpg = ed.state, ed.nodes, ed.dpg
    doc = document(N)
    yield from settled_view(ed)
    check(ed._framed_graph is s.graph, "the graph was not framed on opening")
    check(ne.culling and 0 < len(ne.shown) < N // 4,
          f"{len(ne.shown)} of {N} nodes drawn (culling {ne.culling})")
    check("nodes drawn" in dpg.get_value(ed.status), f"status: {dpg.get_value(ed.status)}")
    consistent(ed, "opened")
    ed.screenshot(OUT / "big_graph.png")
    ed.settle()
    far = f"a{N - 1}"
    check(far not in ne.shown, f"{far} drawn at the opening view")
    check(far_value_ok(s, far, N - 1), f"hidden {far} = {s.graph.value(f'{far}.x')}")
    # a middle-drag begun on a node's status with its tooltip open (at a low zoom a node is
    # under the pointer most of the time) pans the view, and edits nothing
    c0, c1 = ne.canvas_rect()
    inside = [n for n in sorted(ne.shown) if np.all(np.asarray(
        dpg.get_item_rect_min(ne.status_items[n][0])) > c0 + 60) and np.all(np.asarray(
            dpg.get_item_rect_max(ne.status_items[n][0])) < c1 - 60)]
    check(bool(inside), "no node's status inside the canvas")
    mid = (c0 + c1) / 2
    on = min(inside, key=lambda n: float(np.abs(np.asarray(
        screen_xy(ed, ne.status_items[n][0])) - mid).max()))  # nearest the canvas's centre
    r0 = np.asarray(dpg.get_item_rect_min(ne.node_items[on]), float)
    steps, places = len(s.graph.history.done), {n: x.pos for n, x in s.graph.nodes.items()}
    p = screen_xy(ed, ne.status_items[on][0])
    xdo("mousemove", int(p[0]), int(p[1]))
    yield from wait(ed, 1.5)  # its tooltip opens under the pointer
    yield from drag(ed, p, (p[0] - 150, p[1] - 60), steps=6, button=2)
    yield from settled_view(ed)
    r1 = np.asarray(dpg.get_item_rect_min(ne.node_items[on]), float)
    check(np.abs(r1 - r0 - (-150, -60)).max() < 12, f"a middle-drag on {on}'s status moved it "
                                                     f"{r1 - r0}")
    check(len(s.graph.history.done) == steps and places == {
        n: x.pos for n, x in s.graph.nodes.items()}, "panning edited the document")
    consistent(ed, "panned from a node's status")
    # the working scale: zoom 1 about the canvas's centre
    c0, c1 = ne.canvas_rect()
    ne.zoom_at((c0 + c1) / 2, 1.0 / ne.zoom)
    yield from settled_view(ed)
    consistent(ed, "zoom 1")
    # a real click selects a drawn node
    pick = min((n for n in ne.shown
                if np.all(np.asarray(dpg.get_item_rect_min(ne.node_items[n])) > c0 + 20)
                and np.all(np.asarray(dpg.get_item_rect_max(ne.node_items[n])) < c1 - 20)),
               key=lambda n: int(n[1:]) if n[1:].isdigit() else 0)
    x, y = screen_xy(ed, ne.node_items[pick], 0.5, 0.08)
    xdo("mousemove", x, y)
    yield from wait(ed, 0.15)
    xdo("click", 1)
    yield from wait(ed, 0.3)
    check(s.selection == [pick], f"clicked {pick}: selection {s.selection}")
    # real middle-drags pan it out of view: it is hidden, still selected, in place
    before = set(ne.shown)
    pos = s.graph.nodes[pick].pos
    for _ in range(3):
        found: list = []
        yield from find_empty(ed, found)
        a, o = found[0], ne.grid_origin()
        yield from drag(ed, a, (a[0] - 400, a[1] - 120), steps=6, button=2)
        yield from settled_view(ed)
        check(np.abs(ne.grid_origin() - o - (-400, -120)).max() < 30,
              f"a middle-drag from {a} panned {ne.grid_origin() - o}")
    check(pick not in ne.shown, f"{pick} still drawn after panning away")
    check(s.selection == [pick], f"selection after panning: {s.selection}")
    check(s.graph.nodes[pick].pos == pos, f"{pick} moved to {s.graph.nodes[pick].pos}")
    came = set(ne.shown) - before
    check(len(came) > 5, f"panning drew {len(came)} new nodes")
    consistent(ed, "panned")
    # copy and paste the hidden selected node: one undo step
    steps = len(s.graph.history.done)
    xdo("key", "ctrl+c")
    yield from wait(ed, 0.2)
    xdo("key", "ctrl+v")
    yield from wait(ed, 0.3)
    ed.settle()
    pasted = [n for n in s.graph.nodes if n not in doc["nodes"]]
    check(len(pasted) == 1 and s.graph.nodes[pasted[0]].params == s.graph.nodes[pick].params,
          f"paste of hidden {pick}: {pasted}")
    check(len(s.graph.history.done) == steps + 1, "a paste is one undo step")
    xdo("key", "ctrl+z")
    yield from wait(ed, 0.3)
    ed.settle()
    check(set(s.graph.nodes) == set(doc["nodes"]), "undo of the paste")
    # select all (hidden nodes too) and delete: one undo step brings every node back
    xdo("key", "ctrl+a")
    yield from wait(ed, 0.2)
    check(len(s.selection) == N, f"select all: {len(s.selection)}")
    xdo("key", "Delete")
    yield from wait(ed, 0.3)
    ed.settle()
    check(not s.graph.nodes and not ne.shown, f"{len(s.graph.nodes)} nodes after delete all")
    xdo("key", "ctrl+z")
    yield from wait(ed, 0.3)
    ed.settle()
    yield from settled_view(ed)
    check(len(s.graph.nodes) == N and len(s.graph.links()) == N - 1, "undo of delete all")
    consistent(ed, "undo of delete all")
    check(far_value_ok(s, far, N - 1), f"{far} after undo = {s.graph.value(f'{far}.x')}")
    # frame selected on a node at the far end: it is drawn, inside the canvas
    s.selection = [far]
    xdo("key", "f")
    yield from wait(ed, 0.2)
    yield from settled_view(ed)
    check(far in ne.shown, f"frame selected did not draw {far}")
    lo, hi = (np.asarray(v, float) for v in (dpg.get_item_rect_min(ne.node_items[far]),
                                              dpg.get_item_rect_max(ne.node_items[far])))
    c0, c1 = ne.canvas_rect()
    check(np.all(lo >= c0 - 1) and np.all(hi <= c1 + 1), f"{far} at {lo}..{hi}, canvas {c0}..{c1}")
    consistent(ed, "frame selected")
    # autosave and save hold every node, drawn or not
    s.autosaver.save(s.graph)  # (written already if an evaluation ran since the last edit)
    side = autosave.side_file(s.graph.path)
    check(side.exists() and same_document(side, doc), "the autosave lost something")
    out = OUT / "saved.graph.json"
    check(s.save(out) and same_document(out, doc), "the saved graph is not the document")
    # a 20,000-node file opened in the same editor (File > Open)
    big = OUT / "big.graph.json"
    big.write_text(json.dumps(document(BIG)))
    check(s.open(big), f"open {big}: {s.status.text}")
    yield from settled_view(ed)
    yield from settled_view(ed)
    check(ne.culling and 0 < len(ne.shown) < 1000, f"{len(ne.shown)} of {BIG} drawn")
    consistent(ed, "20,000 opened")
    ed.settle(timeout=300)
    last = f"a{BIG - 1}"
    check(far_value_ok(s, last, BIG - 1), f"{last} = {s.graph.value(f'{last}.x')}")
    # the palette finds a node by name and goes to it: Tab, type, Enter
    c0, c1 = ne.canvas_rect()
    xdo("mousemove", int(c0[0] + 100), int(c0[1] + 100))
    yield from wait(ed, 0.15)
    xdo("key", "Tab")
    yield from wait(ed, 0.3)
    check(dpg.is_item_shown(ed.palette), "Tab did not open the palette")
    xdo("type", "--delay", "60", last)
    for _ in range(100):  # a key reaches DPG at a frame's start: wait for all of them
        if dpg.get_value(ed.palette_input) == last and ed._palette_nodes[:1] == [last]:
            break
        yield from wait(ed, 0.05, min_frames=1)
    check(ed._palette_nodes[:1] == [last], f"palette nodes for {last}: {ed._palette_nodes}")
    xdo("key", "Return")
    yield from wait(ed, 0.3)
    yield from settled_view(ed)
    check(s.selection == [last] and last in ne.shown, f"go to {last}: {s.selection}")
    consistent(ed, "20,000 go to")
    out = OUT / "big.saved.graph.json"
    check(s.save(out) and same_document(out, document(BIG)), "the 20,000-node save lost something")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    print("big graph ok")


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    st = open_document(OUT / "big2000.graph.json", document(N), editor_nodes.registry())
    if st is None:
        return 1
    return app.run(st, size=(1280, 780), script=script)


if __name__ == "__main__":
    sys.exit(main())
