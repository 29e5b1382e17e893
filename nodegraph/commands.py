"""Undoable edits as command objects, shared by the editor and scripts."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from .graph import Graph, NodeInstance


class Command:
    label = "edit"

    def do(self, g: Graph) -> None:
        raise NotImplementedError

    def undo(self, g: Graph) -> None:
        raise NotImplementedError


@dataclass
class AddNode(Command):
    node: NodeInstance
    label = "add node"

    def do(self, g: Graph) -> None:
        g._insert_node(self.node)

    def undo(self, g: Graph) -> None:
        g._delete_node(self.node.id)


@dataclass
class RemoveNode(Command):
    node_id: str
    _node: Any = None
    _links: list[tuple[str, str]] = field(default_factory=list)
    label = "remove node"

    def do(self, g: Graph) -> None:
        self._node = g.node(self.node_id)
        self._links = [lk for lk in g.links() if self.node_id in (_nid(lk[0]), _nid(lk[1]))]
        for _, dst in self._links:
            g._unlink(dst)
        g._delete_node(self.node_id)

    def undo(self, g: Graph) -> None:
        g._insert_node(self._node)
        for src, dst in self._links:
            g._link(src, dst)


@dataclass
class Connect(Command):
    src: str
    dst: str
    label = "link"

    def do(self, g: Graph) -> None:
        g._link(self.src, self.dst)

    def undo(self, g: Graph) -> None:
        g._unlink(self.dst)


@dataclass
class Disconnect(Command):
    dst: str
    _src: str | None = None
    label = "unlink"

    def do(self, g: Graph) -> None:
        self._src = g.source_of(self.dst)
        g._unlink(self.dst)

    def undo(self, g: Graph) -> None:
        if self._src is not None:
            g._link(self._src, self.dst)


@dataclass
class SetParam(Command):
    node_id: str
    name: str
    value: Any
    _old: Any = None
    label = "set parameter"

    def do(self, g: Graph) -> None:
        self._old = g.node(self.node_id).params.get(self.name)
        g._set_param(self.node_id, self.name, self.value)

    def undo(self, g: Graph) -> None:
        g._set_param(self.node_id, self.name, self._old)


@dataclass
class DropUnknownParam(Command):
    """Remove a param a graph file names that the node's type lacks (kept as read until
    then, and written back)."""

    node_id: str
    name: str
    _value: Any = None
    label = "remove unknown parameter"

    def do(self, g: Graph) -> None:
        node = g.node(self.node_id)
        unknown = node.extra["unknown_params"]
        self._value = unknown.pop(self.name)
        if not unknown:
            del node.extra["unknown_params"]

    def undo(self, g: Graph) -> None:
        g.node(self.node_id).extra.setdefault("unknown_params", {})[self.name] = self._value


class ParamEdit(Protocol):
    """A change to one param's value described by what it does, not by the values it
    leaves behind: a pack's typed edit (e.g. one segment of one keyframe). `apply` returns
    the new value and the edit that undoes it, so an undo step holds two small edits."""

    label: str

    def apply(self, value: Any) -> tuple[Any, ParamEdit]: ...


@dataclass
class EditParam(Command):
    node_id: str
    name: str
    edit: ParamEdit
    _inverse: ParamEdit | None = None
    label = "edit parameter"

    def do(self, g: Graph) -> None:
        new, self._inverse = self.edit.apply(g.node(self.node_id).params.get(self.name))
        g._set_param(self.node_id, self.name, new)

    def undo(self, g: Graph) -> None:
        assert self._inverse is not None, "undo before do"
        old, _ = self._inverse.apply(g.node(self.node_id).params.get(self.name))
        g._set_param(self.node_id, self.name, old)


@dataclass
class MoveNode(Command):
    node_id: str
    pos: tuple[float, float]
    _old: tuple[float, float] = (0.0, 0.0)
    label = "move node"

    def do(self, g: Graph) -> None:
        node = g.node(self.node_id)
        self._old = node.pos
        node.pos = (float(self.pos[0]), float(self.pos[1]))

    def undo(self, g: Graph) -> None:
        g.node(self.node_id).pos = self._old


@dataclass
class SetFlag(Command):
    node_id: str
    flag: str  # "bypass" | "mute"
    value: bool
    _old: bool = False
    label = "set flag"

    def do(self, g: Graph) -> None:
        self._old = getattr(g.node(self.node_id), self.flag)
        g._set_flag(self.node_id, self.flag, self.value)

    def undo(self, g: Graph) -> None:
        g._set_flag(self.node_id, self.flag, self._old)


@dataclass
class Batch(Command):
    """Several commands undone and redone as one (paste, delete selection)."""

    commands: list[Command]
    label: str = "edit"  # type: ignore[assignment]

    def do(self, g: Graph) -> None:
        done: list[Command] = []
        try:
            for c in self.commands:
                c.do(g)
                done.append(c)
        except Exception:
            for c in reversed(done):
                c.undo(g)
            raise

    def undo(self, g: Graph) -> None:
        for c in reversed(self.commands):
            c.undo(g)


class History:
    def __init__(self, limit: int = 500):
        self.done: list[Command] = []
        self.undone: list[Command] = []
        self.limit = limit

    def push(self, cmd: Command) -> None:
        self.done.append(cmd)
        del self.done[:-self.limit]
        self.undone.clear()


def _nid(port_ref: str) -> str:
    return port_ref.split(".", 1)[0]
