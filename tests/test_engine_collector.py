"""The cyclic collector is paused over a graph's load, check and save, and left as it was."""

from __future__ import annotations

import gc
from pathlib import Path

import pytest

from nodegraph import Graph, GraphFormatError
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


def test_no_collection_runs_while_a_save_serialises(collector_on, tmp_path, monkeypatch):
    # serialising only builds live objects (the document); at 20,000 nodes a full
    # collection inside it walked the whole heap, ~7 us a node (bench/scale.py save_exponent)
    from nodegraph import document

    g = Graph.load(TEMPLATE)
    inside: list[bool] = []
    during: list[int] = []
    text = document.document_text

    def serialise(graph):
        inside.append(True)
        try:
            return text(graph)
        finally:
            inside.pop()

    def cb(phase: str, info: dict) -> None:
        if phase == "start" and inside:
            during.append(info["generation"])

    monkeypatch.setattr(document, "document_text", serialise)
    gc.callbacks.append(cb)
    try:
        for _ in range(20):  # many more allocations than the youngest threshold (700)
            g.save(tmp_path / "g.graph.json")
    finally:
        gc.callbacks.remove(cb)
    assert during == [] and gc.isenabled()
    assert Graph.load(tmp_path / "g.graph.json").to_document() == g.to_document()


def test_a_save_that_fails_leaves_the_collector_on(collector_on, tmp_path):
    g = Graph.load(TEMPLATE)
    g.nodes[next(iter(g.nodes))].pos = (float("nan"), 0.0)
    with pytest.raises(GraphFormatError):
        g.save(tmp_path / "g.graph.json")
    assert gc.isenabled() and not (tmp_path / "g.graph.json").exists()


def test_serialising_a_big_document_runs_no_collection(collector_on):
    # the editor's autosave serialises on the render thread: 140 collections at 20,000 nodes
    from engine_nodes import registry

    from nodegraph.document import document_text

    g = Graph(registry())
    g.add_node("test.const", "n0")
    for i in range(1, 3000):
        g.add_node("test.add", f"n{i}")
        g.connect(f"n{i - 1}.out", f"n{i}.a")
    starts: list[int] = []

    def cb(phase: str, info: dict) -> None:
        if phase == "start":
            starts.append(info["generation"])

    gc.collect()
    gc.callbacks.append(cb)
    try:
        text = document_text(g)
    finally:
        gc.callbacks.remove(cb)
    # at most the one young collection owed, as the pause ends (unpaused: dozens)
    assert len(starts) <= 1 and '"n2999"' in text and gc.isenabled()
