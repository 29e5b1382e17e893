"""Which viewer shows a node: viewer types keyed by the port types of its outputs.

The editor knows no port type of its own beyond the engine's builtins: node packs declare
their viewers (entry-point group `rotograph.viewers`, a `register(viewers)` callable, like
`rotograph.nodes`), next to the types they show. The editor adds generic viewers (report,
image, table). Declaring a viewer imports nothing from the GUI: `make` is called only when
the editor builds its panels, so headless runs never load Dear PyGui."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Protocol

from ...declare import NodeType

ENTRY_POINT_GROUP = "rotograph.viewers"
SIDES = ("left", "right")  # the two viewer tab bars under the node editor


class Viewer(Protocol):
    """What a built viewer panel offers the editor (everything else is optional:
    `keys(ctrl, shift)` for its shortcuts, `text_inputs()` for widgets that take typing)."""

    def update(self) -> None: ...


@dataclass
class ViewerContext:
    """Handed to a viewer's `make`: where to build and what else is built."""

    state: Any  # EditorState
    parent: int | str
    width: int
    height: int
    panels: dict[str, Any] = field(default_factory=dict)  # viewers built before this one


@dataclass(frozen=True)
class ViewerType:
    name: str  # unique key (state.viewer_nodes is keyed by it)
    title: str  # tab label
    port_types: tuple[str, ...]  # outputs it can show, most wanted first
    make: Callable[[ViewerContext], Viewer]
    side: str = "left"
    order: int = 50  # tab order within its side
    # the node the viewer opens on, when several can be shown (e.g. the one it edits)
    prefer: Callable[[NodeType], bool] | None = None
    follows: bool = True  # follows the selection (a viewer may pick its own node instead)

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"viewer {self.name!r}: side must be one of {SIDES}")
        if not self.port_types:
            raise ValueError(f"viewer {self.name!r}: give the port types it shows")


class ViewerRegistry:
    def __init__(self) -> None:
        self._types: dict[str, ViewerType] = {}
        self.load_errors: list[str] = []

    def add(self, vt: ViewerType) -> None:
        old = self._types.get(vt.name)
        if old is not None and old is not vt:
            raise ValueError(f"viewer {vt.name!r} is registered twice")
        self._types[vt.name] = vt

    def get(self, name: str) -> ViewerType | None:
        return self._types.get(name)

    def types(self) -> list[ViewerType]:
        """Left side first, then by order and name (the tab order)."""
        return sorted(self._types.values(),
                      key=lambda v: (SIDES.index(v.side), v.order, v.name))

    def names(self) -> list[str]:
        return [v.name for v in self.types()]

    def for_ports(self, port_types: Iterable[str]) -> list[str]:
        """Viewers that can show any of these port types, in tab order."""
        ports = set(port_types)
        return [v.name for v in self.types() if ports.intersection(v.port_types)]

    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> None:
        for ep in sorted(entry_points(group=group), key=lambda e: e.name):
            try:
                ep.load()(self)
            except Exception as exc:  # a broken pack's viewers must not take the editor down
                msg = f"viewer pack {ep.name!r} ({ep.value}) failed to load: {exc}"
                self.load_errors.append(msg)
                print(f"warning: {msg}", file=sys.stderr)


def _generic(reg: ViewerRegistry) -> None:
    from . import generic

    for vt in generic.VIEWER_TYPES:
        reg.add(vt)


_default: ViewerRegistry | None = None


def default_viewers() -> ViewerRegistry:
    """Every installed pack's viewers plus the generic ones, built once per process."""
    global _default
    if _default is None:
        reg = ViewerRegistry()
        reg.load_entry_points()
        _generic(reg)
        _default = reg
    return _default
