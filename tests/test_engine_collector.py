"""The cyclic collector is paused over a graph's load and check, and left as it was."""

from __future__ import annotations

import gc
from pathlib import Path

import pytest

from nodegraph import Graph
from nodegraph.cli import main as cli
from nodegraph.collector import collector_paused

TEMPLATE = Path(__file__).resolve().parents[1] / "graphs" / "walk_cycle.graph.json"


@pytest.fixture
def collector_on():
    was = gc.isenabled()
    gc.enable()
    yield
    if not was:
        gc.disable()


def test_paused_inside_and_restored_after(collector_on):
    with collector_paused():
        assert not gc.isenabled()
        with collector_paused():  # nested: the outer block's state is kept
            assert not gc.isenabled()
        assert not gc.isenabled()
    assert gc.isenabled()


def test_restored_when_the_block_raises(collector_on):
    with pytest.raises(ValueError), collector_paused():
        raise ValueError("boom")
    assert gc.isenabled()


def test_a_caller_that_disabled_it_keeps_it_disabled(collector_on):
    gc.disable()
    with collector_paused():
        pass
    assert not gc.isenabled()


def test_load_and_check_leave_the_collector_on(collector_on, capsys):
    g = Graph.load(TEMPLATE)
    assert cli(["check", str(TEMPLATE)]) == 0
    assert g.nodes and gc.isenabled()
    assert "0 problem(s)" in capsys.readouterr().out
