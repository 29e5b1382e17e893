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
