"""Graph documents a hostile user hands over that are no graph anyone edits: refused at
once with the count, before every value is walked and every node placed (a 1,000,000-
node file took `check` 42 s and `run` 83 s, printing a line per node); and a newer
version's refusal names the file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from nodegraph import GraphFormatError
from nodegraph.document import MAX_LINKS, MAX_NODES, parse_document

ROOT = Path(__file__).resolve().parents[1]


def _doc(nodes: int, links: int = 0) -> str:
    return json.dumps({"format": "rotograph.graph", "version": 1,
                       "nodes": {f"n{i}": {"type": "x.y"} for i in range(nodes)},
                       "links": [["a.b", "c.d"]] * links})


def test_more_nodes_or_links_than_a_graph_holds_are_refused_with_the_count():
    with pytest.raises(GraphFormatError, match=f"{MAX_NODES + 1:,} nodes, more than"):
        parse_document(_doc(MAX_NODES + 1), "g.graph.json")
    with pytest.raises(GraphFormatError, match=f"{MAX_LINKS + 1:,} links, more than"):
        parse_document(_doc(1, MAX_LINKS + 1), "g.graph.json")
    assert len(parse_document(_doc(1000, 1000))["nodes"]) == 1000


def test_check_refuses_a_huge_graph_clearly(tmp_path):
    p = tmp_path / "huge.graph.json"
    p.write_text(_doc(MAX_NODES + 1))
    r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "check", str(p)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "huge.graph.json" in r.stderr and "nodes, more than" in r.stderr
    assert r.stdout.count("\n") <= 1  # no line per node


def test_a_newer_version_is_refused_naming_the_file(tmp_path):
    with pytest.raises(GraphFormatError, match="^shot.graph.json: this graph is format "
                                               "version 2, newer than"):
        parse_document(json.dumps({"format": "rotograph.graph", "version": 2, "nodes": {},
                                   "links": []}), "shot.graph.json")


def test_one_problem_of_many_nodes_is_said_once_with_the_count(tmp_path, capsys):
    from nodegraph.cli import main

    p = tmp_path / "many.graph.json"
    p.write_text(_doc(50))
    assert main(["check", str(p)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[:20] == [f"n{i}: unknown node type 'x.y' (kept as placeholder)"
                          for i in range(20)]
    assert lines[20] == "n20 and 29 more: unknown node type 'x.y' (kept as placeholder)"
    assert lines[21].endswith("50 nodes, 0 links, 50 problem(s)") and len(lines) == 22


def test_a_value_of_the_wrong_kind_is_named_in_words_not_by_a_class(tmp_path, capsys):
    """A loaded document's objects are a dict subclass: messages said "got _Object"."""
    from nodegraph.cli import main

    doc = json.loads((ROOT / "graphs" / "walk_cycle.graph.json").read_text())
    doc["nodes"]["hip_sway"]["params"]["factor"] = {"x": 1}
    doc["links"] = {"a": 1}
    (tmp_path / "data").symlink_to(ROOT / "graphs" / "data")
    (tmp_path / "g.graph.json").write_text(json.dumps(doc))
    assert main(["check", str(tmp_path / "g.graph.json")]) == 1
    out = capsys.readouterr().out
    assert "links: expected a list of pairs, got an object" in out
    assert "factor" in out and "expected a number, got an object" in out
    assert "_Object" not in out
