"""A node type may say which inputs its params make it read (NodeType.reads): a linked
input it does not read is neither evaluated for it nor part of its cache key."""

from __future__ import annotations

import pytest
from engine_nodes import CALLS

from nodegraph import Graph


def _graph(reg, use_b: bool = False) -> Graph:
    g = Graph(reg)
    g.add_node("test.const", "a", {"value": 1.0})
    g.add_node("test.const", "b", {"value": 10.0})
    g.add_node("test.add", "b2", {"offset": 0.5})
    g.add_node("test.pick", "p", {"use_b": use_b})
    g.connect("a.out", "p.a")
    g.connect("b.out", "b2.a")
    g.connect("b2.out", "p.b")
    return g


def test_an_unread_input_is_not_evaluated(engine_registry):
    g = _graph(engine_registry)
    assert g.evaluate("p.out") == 1.0
    assert CALLS["b"] == 0 and CALLS["b2"] == 0  # nothing feeding the unread input ran
    assert g.needs("p") == {"p", "a"}
    assert g.evaluate("b2.out") == 10.5  # it is still a node of its own


def test_an_unread_input_is_not_in_the_cache_key(engine_registry):
    g = _graph(engine_registry)
    g.evaluate("p.out")
    g.set_param("b", "value", 20.0)
    assert g.evaluate("p.out") == 1.0
    assert CALLS["p"] == 1 and CALLS["b"] == 0  # the edit upstream of `b` changes nothing


def test_params_that_read_it_evaluate_it(engine_registry):
    g = _graph(engine_registry)
    assert g.evaluate("p.out") == 1.0
    g.set_param("p", "use_b", True)
    assert g.needs("p") == {"p", "a", "b", "b2"}
    assert g.evaluate("p.out") == 11.5
    assert CALLS["b"] == 1 and CALLS["b2"] == 1


def test_a_failing_unread_source_does_not_stop_the_node(engine_registry):
    g = _graph(engine_registry)
    g.add_node("test.fail", "f", {"fail": True})
    g.connect("b.out", "f.x")
    g.disconnect("p.b")
    g.connect("f.out", "p.b")
    assert g.evaluate("p.out", raise_errors=False) == 1.0
    assert "p" not in g.errors


@pytest.mark.parametrize("flag", ["mute", "bypass"])
def test_a_muted_or_bypassed_node_reads_every_input(engine_registry, flag):
    g = _graph(engine_registry)
    getattr(g, f"set_{flag}")("p", True)
    g.evaluate("p.out", raise_errors=False)
    assert CALLS["b2"] == 1  # it may pass `b` on
