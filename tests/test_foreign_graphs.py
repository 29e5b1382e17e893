"""Graph files as a hostile (or careless) user gives them: one bad link or one bad value
among good ones. A strict load (`rotograph run`) refuses them; `rotograph check` lists
every problem at once; the editor's load keeps the graph, dropping each bad link and
marking each bad value on its node, so it can be fixed and saved."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nodegraph import Graph
from nodegraph.cli import main
from nodegraph.document import graph_from_document, load_graph, loaded_problems, save_graph
from nodegraph.errors import GraphFormatError

ROOT = Path(__file__).resolve().parents[1]


def broken_walk(path: Path) -> Path:
    """The shipped walk-cycle template with one of everything wrong: links from a port and
    from a node that do not exist, a second link into one input, links into inputs that do
    not exist, a links entry that is no pair, a number written as a word and a misspelt
    param."""
    doc = json.loads((ROOT / "graphs" / "walk_cycle.graph.json").read_text())
    nodes, links = doc["nodes"], doc["links"]
    ids = list(nodes)
    first, last = ids[0], ids[-1]
    src, dst = links[0]
    links += [[f"{first}.no_such_output", dst], ["ghost.clip", f"{last}.clip"], [src, dst],
              [links[-1][1].replace(links[-1][1].split(".")[1], "x"), f"{first}.y"],
              [links[-1][0], links[0][1].split(".")[0] + ".zzz"], "a.b -> c.d"]
    num = next((n, p) for n in ids for p, v in nodes[n]["params"].items()
               if isinstance(v, float) and not isinstance(v, bool))
    nodes[num[0]]["params"][num[1]] = "fast"
    nodes[num[0]]["params"][num[1] + "_x"] = 1.0
    path.write_text(json.dumps(doc, indent=1))
    return path


def test_check_lists_every_problem_where_run_stops_at_the_first(tmp_path, capsys) -> None:
    p = broken_walk(tmp_path / "walk.graph.json")
    with pytest.raises(GraphFormatError):
        Graph.load(p)  # strict: the first problem only
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"rotograph check {p}` lists every problem" in err
    assert main(["check", str(p)]) == 1
    out = capsys.readouterr().out
    assert out.count("dropped on opening") == 6
    for said in ("no_such_output", "no node 'ghost'", "is already linked from",
                 "links entry 'a.b -> c.d'", "bad value for", "'fast'",
                 "unknown parameter", "_x'"):
        assert said in out, said
    assert "problem(s)" in out.splitlines()[-1]


def test_the_editors_load_keeps_the_graph_and_says_what_it_dropped(tmp_path) -> None:
    p = broken_walk(tmp_path / "walk.graph.json")
    doc = json.loads(p.read_text())
    g = load_graph(p, repair=True)
    good = Graph.load(ROOT / "graphs" / "walk_cycle.graph.json")
    assert set(g.nodes) == set(good.nodes) and g.links() == good.links()
    problems = loaded_problems(g)
    assert sum("dropped on opening" in x for x in problems) == 6
    # each note gives the reason alone: its place in the file's list means nothing once dropped
    assert not any("links[" in x for x in problems)
    ghost = next(x for x in problems if "ghost.clip" in x)
    assert "dropped on opening (no node 'ghost');" in ghost, ghost
    num = next((n, k) for n, s in doc["nodes"].items() for k, v in s["params"].items()
               if v == "fast")
    assert g.nodes[num[0]].params[num[1]] == good.nodes[num[0]].params[num[1]]  # the default
    # the node with the bad value does not run on the default: it fails saying why
    g.evaluate(raise_errors=False)
    assert "bad value for" in g.errors[num[0]].message and "'fast'" in g.errors[num[0]].message
    # saved unfixed: the value as the file had it, the dropped links left out
    save_graph(g, tmp_path / "again.graph.json")
    again = json.loads((tmp_path / "again.graph.json").read_text())
    assert again["nodes"][num[0]]["params"][num[1]] == "fast"
    assert again["links"] == [list(lk) for lk in good.links()]
    assert "dropped_links" not in json.dumps(again) and "bad_params" not in json.dumps(again)
    # fixed: set the value, remove the typo; the strict load takes it and it runs
    g.set_param(num[0], num[1], 1.5)
    g.drop_unknown_param(num[0], num[1] + "_x")
    assert not any(num[1] in x and "bad value" in x for x in loaded_problems(g))
    g.undo()
    assert num[1] + "_x" in g.nodes[num[0]].extra["unknown_params"]
    g.redo()
    save_graph(g, tmp_path / "fixed.graph.json")
    fixed = Graph.load(tmp_path / "fixed.graph.json")
    assert fixed.nodes[num[0]].params[num[1]] == 1.5 and not loaded_problems(fixed)


def test_a_loop_is_cut_at_its_first_listed_link_and_named() -> None:
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {n: {"type": "editing.floor_contact", "params": {}, "pos": [0, 0]}
                     for n in ("a", "b", "c")},
           "links": [["a.clip", "b.clip"], ["b.clip", "c.clip"], ["c.clip", "a.clip"]]}
    with pytest.raises(GraphFormatError, match=r"links\[0\].*cycle"):
        graph_from_document(doc)
    g = graph_from_document(doc, repair=True)
    assert g.links() == [("b.clip", "c.clip"), ("c.clip", "a.clip")] or \
        sorted(g.links()) == [("b.clip", "c.clip"), ("c.clip", "a.clip")]
    (note,) = loaded_problems(g)
    assert note.startswith("b: link a.clip -> b.clip dropped on opening") and "cycle" in note
