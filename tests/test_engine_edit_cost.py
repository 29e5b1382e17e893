"""What an evaluation after an edit does and reports on a graph mostly up to date: the nodes
it computed (`last_evaluated`), hits that skip the params of clean nodes but still look at
a node's files, and no copy of every output when none is asked for (`values=False`)."""

from __future__ import annotations

import engine_nodes
import pytest
from engine_nodes import CALLS

from nodegraph import Graph, NodeGraphError, NodeType, Output, Param
from nodegraph.evaluate import Evaluator
from nodegraph.fileio import file_identity


def chain(n: int, reg=None) -> Graph:
    g = Graph(reg or engine_nodes.registry())
    g.add_node("test.const", "n0", {"value": 1.0})
    for i in range(1, n):
        g.add_node("test.add", f"n{i}", {"offset": 1.0})
        g.connect(f"n{i - 1}.out", f"n{i}.a")
    return g


def test_last_evaluated_names_the_nodes_an_edit_recomputed():
    g = chain(5)
    g.evaluate()
    assert g.last_evaluated == ["n0", "n1", "n2", "n3", "n4"]
    g.set_param("n2", "offset", 5.0)
    assert g.evaluate("n4", values=False) is None
    assert g.last_evaluated == ["n2", "n3", "n4"]
    assert g.value("n4.out") == 9.0  # 1 + 1 + 5 + 1 + 1: the values are in the cache
    g.evaluate()
    assert g.last_evaluated == []  # all cached
    g.set_param("n2", "offset", 5.0)  # the same value again: its key is the same
    g.evaluate()
    assert g.last_evaluated == []


def test_clean_nodes_are_hits_without_their_params_resolved(monkeypatch):
    g = chain(6)
    g.evaluate()
    resolved: list[str] = []
    real = Evaluator._resolved_params

    def spy(self, node, nt):
        resolved.append(node.id)
        return real(self, node, nt)

    monkeypatch.setattr(Evaluator, "_resolved_params", spy)
    g.set_param("n4", "offset", 2.0)
    g.evaluate()
    assert resolved == ["n4", "n5"]  # what the edit touched, not the 4 clean nodes before it
    assert g.stats["n0"]["cache_hits"] == 1 and g.last_evaluated == ["n4", "n5"]


def test_a_clean_node_with_a_fingerprint_still_looks_at_its_file(tmp_path):
    src = tmp_path / "value.txt"
    src.write_text("3")
    reader = NodeType(
        "test.read_number", "test", "A number read from a file.",
        outputs=(Output("out", "float"),), params=(Param("file", "path", ""),),
        compute=lambda ctx, i, p: {"out": float(open(p["file"]).read())},
        fingerprint=lambda p: file_identity(p["file"]))
    reg = engine_nodes.registry()
    reg.add(reader)
    g = Graph(reg, base_dir=tmp_path)
    g.add_node("test.read_number", "r", {"file": "value.txt"})
    g.add_node("test.add", "a", {"offset": 1.0})
    g.connect("r.out", "a.a")
    assert g.evaluate("a.out") == 4.0
    g.evaluate()
    assert g.last_evaluated == []
    src.write_text("10.5")  # another size: another identity
    assert g.evaluate("a.out") == 11.5
    assert g.last_evaluated == ["r", "a"]


def test_an_upstream_failure_stays_a_failure_as_a_hit():
    g = Graph(engine_nodes.registry())
    g.add_node("test.const", "c")
    g.add_node("test.fail", "f", {"fail": True})
    g.add_node("test.add", "a")
    g.connect("c.out", "f.x")
    g.connect("f.out", "a.a")
    g.evaluate(raise_errors=False)
    CALLS.clear()
    g.evaluate(raise_errors=False)
    assert CALLS == {} and g.status("a") == "error" and g.errors["a"].upstream == "f"
    g.set_param("f", "fail", False)
    assert g.evaluate("a.out") == 1.0


def test_a_node_without_warnings_keeps_no_list_of_its_own():
    # 20,000 empty lists alive a graph were one collection of them all as evaluation ended
    g = chain(3)
    g.evaluate()
    assert g.node_state("n1").warnings == () and g.warnings("n1") == []


def test_own_failures_are_kept_as_they_happen():
    g = Graph(engine_nodes.registry())
    g.add_node("test.const", "c")
    for name in ("f1", "f2"):
        g.add_node("test.fail", name, {"fail": True})
        g.connect("c.out", f"{name}.x")
    g.add_node("test.add", "a")
    g.connect("f2.out", "a.a")
    g.evaluate(raise_errors=False)
    own = g.own_failures
    assert [f.node for f in own] == [f.node for f in g.errors.values() if f.upstream is None]
    assert sorted(f.node for f in own) == ["f1", "f2"] and g.errors["a"].upstream == "f2"
    g.set_param("f2", "fail", False)
    g.evaluate(raise_errors=False)
    assert [f.node for f in g.own_failures] == ["f1"] and "a" not in g.errors
    g.remove_node("f1")
    assert g.own_failures == [] and g.errors == {}


def test_the_order_of_the_same_targets_is_found_once_until_the_graph_changes(monkeypatch):
    g = chain(5)
    walks: list[int] = []
    real = Evaluator._with_ancestors

    def spy(self, nodes):
        walks.append(len(nodes))
        return real(self, nodes)

    monkeypatch.setattr(Evaluator, "_with_ancestors", spy)
    every = [f"n{i}" for i in range(5)]
    g.evaluate(*every, values=False)
    g.set_param("n3", "offset", 3.0)  # a param: the same order
    g.move_node("n1", (5.0, 5.0))
    g.evaluate(*every, values=False)
    assert walks == [5] and g.last_evaluated == ["n3", "n4"] and g.value("n4.out") == 7.0
    g.evaluate("n2", values=False)  # other targets: found for them
    g.evaluate(*every, values=False)  # and back (the editor alternates two sets): kept
    g.evaluate("n2", values=False)
    assert walks == [5, 1]
    g.add_node("test.const", "c", {"value": 10.0})
    g.disconnect("n3.a")
    g.connect("c.out", "n3.a")  # nodes and links changed: found again, with the new node
    assert g.evaluate(*every, "c", values=False) is None and walks == [5, 1, 6]
    assert g.value("n4.out") == 10.0 + 3.0 + 1.0
    g.remove_node("c")
    with pytest.raises(NodeGraphError, match="no node 'c'"):
        g.evaluate(*every, "c")


def test_a_node_that_reads_by_its_params_has_its_order_found_every_time():
    g = Graph(engine_nodes.registry())
    g.add_node("test.const", "a", {"value": 1.0})
    g.add_node("test.const", "b", {"value": 2.0})
    g.add_node("test.pick", "p")
    g.connect("a.out", "p.a")
    g.connect("b.out", "p.b")
    assert g.evaluate("p.out") == 1.0 and g.last_evaluated == ["a", "p"]  # b is not read
    g.set_param("p", "use_b", True)
    assert g.evaluate("p.out") == 3.0 and g.last_evaluated == ["b", "p"]
