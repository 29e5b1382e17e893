"""Registry: entry-point packs load without editing the project; broken packs are reported."""

from types import SimpleNamespace

import nodegraph.registry as registry
from nodegraph import NodeType, Output, Registry


def _pack(reg):
    reg.add_port_type("widget")
    reg.add(NodeType("vendor.widget", "vendor", "A third-party node.",
                     outputs=(Output("w", "widget"),), compute=lambda c, i, p: {"w": 1}))


def _broken(reg):
    raise RuntimeError("missing dependency")


def test_entry_point_packs_register_and_broken_ones_are_reported(monkeypatch):
    eps = [SimpleNamespace(name="good", value="vendor:register", load=lambda: _pack),
           SimpleNamespace(name="bad", value="broken:register", load=lambda: _broken)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    reg = Registry()
    reg.load_entry_points()
    assert "vendor.widget" in reg
    assert reg.load_errors == ["node pack 'bad' (broken:register) failed to load: "
                               "missing dependency"]


def test_builtin_pack_registers_through_its_entry_point():
    reg = registry.default_registry()
    assert reg.load_errors == []
    assert any(n.startswith("rotoscope.") for n in reg.names())


def test_document_upgrades_run_in_order_and_a_failing_one_is_a_format_error():
    import pytest

    from nodegraph import GraphFormatError
    from nodegraph.document import graph_from_document

    reg = Registry()
    reg.add_port_type("thing")
    reg.add(NodeType("t.new", "t", "", outputs=(Output("out", "thing"),), compute=lambda *a: {}))
    seen = []

    def rename(doc):
        seen.append("rename")
        return {**doc, "nodes": {k: {**v, "type": "t.new"} if v.get("type") == "t.old" else v
                                 for k, v in doc["nodes"].items()}}

    reg.add_upgrade("rename", rename)
    reg.add_upgrade("second", lambda doc: seen.append("second") or doc)
    with pytest.raises(ValueError, match="registered twice"):
        reg.add_upgrade("rename", rename)
    doc = {"format": "rotograph.graph", "version": 1, "links": [],
           "nodes": {"a": {"type": "t.old", "params": {}, "pos": [0, 0]}}}
    g = graph_from_document(doc, registry=reg)
    assert g.nodes["a"].type_name == "t.new" and seen == ["rename", "second"]
    assert doc["nodes"]["a"]["type"] == "t.old"

    def broken(doc):
        raise KeyError("nodes")

    reg.add_upgrade("broken", broken)
    with pytest.raises(GraphFormatError, match="upgrade 'broken'"):
        graph_from_document(doc, registry=reg)
