"""Registry of node types and port types; packs add to it explicitly or by entry point."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from importlib.metadata import entry_points
from typing import Any

from .declare import NodeType
from .errors import GraphFormatError

ENTRY_POINT_GROUP = "rotograph.nodes"
BUILTIN_PORT_TYPES: list[tuple[str, str | None]] = [
    ("any", None), ("float", None), ("int", "float"), ("bool", None), ("str", None),
    ("json", None), ("files", None), ("image", None), ("report", None),
]
# A pack's rewrite of documents saved before it changed its node types: document -> document.
DocumentUpgrade = Callable[[dict[str, Any]], dict[str, Any]]


class Registry:
    def __init__(self, port_types: Iterable[tuple[str, str | None]] = BUILTIN_PORT_TYPES):
        self._types: dict[str, NodeType] = {}
        self._ports: dict[str, str | None] = {}
        self._categories: dict[str, tuple[int, int, int] | None] = {}  # in menu order
        self.load_errors: list[str] = []  # packs that failed to load: reported, not fatal
        self._upgrades: list[tuple[str, DocumentUpgrade]] = []
        for name, parent in port_types:
            self.add_port_type(name, parent)

    # --- port types -------------------------------------------------------
    def add_port_type(self, name: str, parent: str | None = None) -> None:
        if parent is not None and parent not in self._ports:
            raise ValueError(f"port type {name!r}: parent {parent!r} is not registered")
        old = self._ports.get(name, parent)
        if old != parent:
            raise ValueError(f"port type {name!r} already registered with parent {old!r}")
        self._ports[name] = parent

    def port_types(self) -> dict[str, str | None]:
        return dict(self._ports)

    def accepts(self, input_type: str, output_type: str) -> bool:
        """May an output of `output_type` feed an input of `input_type`?"""
        if input_type == "any":
            return True
        t: str | None = output_type
        while t is not None:
            if t == input_type:
                return True
            t = self._ports.get(t)
        return False

    # --- categories (menu order and title colour, declared by the packs) ---
    def add_category(self, name: str, colour: tuple[int, int, int] | None = None) -> None:
        """A node category in menu order (first declared first), with its title colour."""
        if name not in self._categories or colour is not None:
            self._categories[name] = colour

    def categories(self) -> dict[str, tuple[int, int, int] | None]:
        return dict(self._categories)

    # --- node types -------------------------------------------------------
    def add(self, node_type: NodeType) -> None:
        old = self._types.get(node_type.name)
        if old is not None and old is not node_type:
            raise ValueError(f"node type {node_type.name!r} is registered twice")
        for port in (*node_type.inputs, *node_type.outputs):
            if port.type not in self._ports:
                raise ValueError(f"node type {node_type.name!r}, port {port.name!r}: "
                                 f"unknown port type {port.type!r}")
        self._types[node_type.name] = node_type

    def get(self, name: str) -> NodeType | None:
        return self._types.get(name)

    def __contains__(self, name: object) -> bool:
        return name in self._types

    def names(self) -> list[str]:
        return sorted(self._types)

    def types(self) -> list[NodeType]:
        return [self._types[n] for n in self.names()]

    # --- document upgrades (docs/design.md, "Changing a node type") ---------
    def add_upgrade(self, name: str, upgrade: DocumentUpgrade) -> None:
        """A pack's upgrade of documents saved before it renamed a param or split, merged
        or removed a node type. `upgrade(doc)` returns the document as the pack reads it
        now and must leave its argument unchanged, skip anything malformed (the loader
        reports that) and change nothing in a document already upgraded: it runs on
        every document loaded, in the order the upgrades were added."""
        if any(n == name for n, _ in self._upgrades):
            raise ValueError(f"document upgrade {name!r} is registered twice")
        self._upgrades.append((name, upgrade))

    def upgrade(self, doc: dict[str, Any]) -> dict[str, Any]:
        for name, upgrade in self._upgrades:
            try:
                doc = upgrade(doc)
            except (KeyError, TypeError, ValueError) as exc:
                raise GraphFormatError(f"document upgrade {name!r} failed: {exc}") from None
        return doc

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> None:
        """Call every installed pack's `register(registry)`; a broken pack is reported only."""
        for ep in sorted(entry_points(group=group), key=lambda e: e.name):
            try:
                ep.load()(self)
            except Exception as exc:  # a third-party pack must not take the tool down
                msg = f"node pack {ep.name!r} ({ep.value}) failed to load: {exc}"
                self.load_errors.append(msg)
                print(f"warning: {msg}", file=sys.stderr)


_default: Registry | None = None


def default_registry() -> Registry:
    """The registry of every installed pack, built once per process."""
    global _default
    if _default is None:
        reg = Registry()
        reg.load_entry_points()
        _default = reg
    return _default
