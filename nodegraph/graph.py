"""The graph: nodes, typed links, edits as undoable commands, and evaluation on demand."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol

import networkx as nx

from . import commands as cmd
from .context import CancelToken, ProgressFn
from .declare import NodeType
from .errors import ConnectionRefused, NodeFailure, NodeGraphError, ParamError
from .params import coerce
from .registry import Registry, default_registry

if TYPE_CHECKING:
    from .evaluate import NodeState


class ResultStore(Protocol):
    # A hit is (outputs, hashes, warnings): the warnings the node gave when it computed
    # them, so a result served from the store says what a computed one says.
    def get(self, node: str, type_name: str, key: bytes
            ) -> tuple[dict[str, Any], dict[str, bytes], list[str]] | None: ...

    def put(self, node: str, type_name: str, key: bytes, outputs: dict[str, Any],
            hashes: dict[str, bytes], warnings: list[str]) -> None: ...

    # Optional: a store with `get_written(node, type_name, key, out_dir)` and
    # `put_written(node, type_name, key, outputs, hashes, out_dir, warnings)` also serves nodes that
    # write files, by writing the stored files into `out_dir` (nodegraph/batch/written.py).


_NO_LINKS: Mapping[str, str] = MappingProxyType({})

# \Z, not $: "$" also matches before a trailing newline, and ids become file names.
NODE_ID = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]{0,127}\Z")


@dataclass
class NodeInstance:
    id: str
    type_name: str
    type: NodeType | None  # None: a placeholder for a type this install does not have
    params: dict[str, Any]
    pos: tuple[float, float] = (0.0, 0.0)
    bypass: bool = False
    mute: bool = False
    extra: dict[str, Any] = field(default_factory=dict)  # unknown fields, written back as read

    @property
    def is_placeholder(self) -> bool:
        return self.type is None


def split_ref(ref: str) -> tuple[str, str]:
    """'node.port' -> ('node', 'port')."""
    node, sep, port = ref.partition(".")
    if not sep or not node or not port:
        raise ConnectionRefused(f"{ref!r} is not a port reference of the form 'node.port'")
    return node, port


class Graph:
    def __init__(self, registry: Registry | None = None, base_dir: str | Path | None = None):
        self.registry = registry if registry is not None else default_registry()
        self.base_dir = Path(base_dir) if base_dir else Path.cwd()
        self._out_dir = Path("out")
        # Whether nodes may write outside out_dir (absolute / `..` names): only the person
        # running the graph can say so (`rotograph run --allow-outside`), never the file.
        self.allow_outside = False
        self.path: Path | None = None
        self.meta: dict[str, Any] = {}
        self.extra: dict[str, Any] = {}  # unknown top-level document fields, written back
        self.nodes: dict[str, NodeInstance] = {}
        self._links: dict[str, str] = {}  # "dst.port" -> "src.port"
        self._inputs: dict[str, dict[str, str]] = {}  # node -> {input port: "src.port"}
        self._dag = nx.DiGraph()
        self._topo: list[str] | None = None
        self.history = cmd.History()
        self.load_notes: list[str] = []  # what a repairing load dropped naming no node
        self.version = 0  # bumped by every edit; the editor and autosave watch it
        # bumped when a node or a link is added or removed (not by params, flags or moves):
        # the editor rebuilds its index of the graph only then
        self.structure_version = 0
        self.saved_version = 0
        # Optional shared result cache (batch/farm): get(node, type, key) -> (outputs, hashes)
        # or None; put(node, type, key, outputs, hashes). Keys are the in-memory cache keys.
        self.result_store: ResultStore | None = None
        from .evaluate import Evaluator

        self._eval = Evaluator(self)

    @property
    def out_dir(self) -> Path:
        """Where nodes write files (`rotograph run --out`)."""
        return self._out_dir

    @out_dir.setter
    def out_dir(self, path: str | Path) -> None:
        path = Path(path)
        if path == self._out_dir:
            return
        self._out_dir = path
        for nid, node in self.nodes.items():  # writers are up to date only for their folder
            if node.type is not None and node.type.writes(node.params):
                self._eval.mark_dirty(nid)

    # --- reading ----------------------------------------------------------
    def node(self, node_id: str) -> NodeInstance:
        try:
            return self.nodes[node_id]
        except KeyError:
            raise NodeGraphError(f"no node {node_id!r} in the graph") from None

    def links(self) -> list[tuple[str, str]]:
        return [(src, dst) for dst, src in self._links.items()]

    def source_of(self, dst: str) -> str | None:
        return self._links.get(dst)

    def inputs_of(self, node_id: str) -> dict[str, str]:
        """{input port: 'src.port'} of one node."""
        return dict(self._inputs.get(node_id, {}))

    def links_into(self, node_id: str) -> Mapping[str, str]:
        """{input port: 'src.port'} of one node, the graph's own (read only, no copy: the
        evaluator reads it for every node it runs)."""
        return self._inputs.get(node_id, _NO_LINKS)

    def descendants(self, node_id: str) -> set[str]:
        return nx.descendants(self._dag, node_id)

    def ancestors(self, node_id: str) -> set[str]:
        return nx.ancestors(self._dag, node_id)

    @property
    def dag(self) -> nx.DiGraph:
        return self._dag

    def upstream(self) -> Mapping[str, Mapping[str, Any]]:
        """{node: {node linked into it: link data}} for walks up the graph: networkx's own
        predecessor dicts, read only (`dag.pred[n]` makes a view object a call: a third of
        a walk over 20,000 nodes)."""
        return self._dag._pred

    @property
    def modified(self) -> bool:
        return self.version != self.saved_version

    def new_id(self, type_name: str) -> str:
        base = type_name.rsplit(".", 1)[-1]
        if base not in self.nodes:
            return base
        n = 2
        while f"{base}{n}" in self.nodes:
            n += 1
        return f"{base}{n}"

    # --- checks (the editor calls these before drawing a link) -------------
    def check_connect(self, src: str, dst: str) -> str | None:
        """Why linking src -> dst is refused, or None if it is fine."""
        try:
            self._check_connect(src, dst)
        except ConnectionRefused as exc:
            return str(exc)
        return None

    def _check_connect(self, src: str, dst: str, cycles: bool = True) -> None:
        """Ports, types and a free input; with `cycles`, that the link makes no loop (a
        walk downstream of the destination: loaders check the whole graph once instead)."""
        s_node, s_port = split_ref(src)
        d_node, d_port = split_ref(dst)
        for nid, ref in ((s_node, src), (d_node, dst)):
            if nid not in self.nodes:
                raise ConnectionRefused(f"cannot link {src} -> {dst}: no node {nid!r} ({ref})")
        s, d = self.nodes[s_node], self.nodes[d_node]
        out = s.type.output(s_port) if s.type else None
        inp = d.type.input(d_port) if d.type else None
        if s.type and out is None:
            names = ", ".join(o.name for o in s.type.outputs) or "none"
            raise ConnectionRefused(f"cannot link {src} -> {dst}: {s_node} ({s.type_name}) has "
                                    f"no output {s_port!r} (outputs: {names})")
        if d.type and inp is None:
            names = ", ".join(i.name for i in d.type.inputs) or "none"
            raise ConnectionRefused(f"cannot link {src} -> {dst}: {d_node} ({d.type_name}) has "
                                    f"no input {d_port!r} (inputs: {names})")
        if out is not None and inp is not None and not self.registry.accepts(inp.type, out.type):
            raise ConnectionRefused(f"cannot link {src} ({out.type}) -> {dst} ({inp.type}): "
                                    f"type mismatch")
        if dst in self._links:
            raise ConnectionRefused(f"cannot link {src} -> {dst}: {dst} is already linked from "
                                    f"{self._links[dst]} (unlink it first)")
        if s_node == d_node or (cycles and nx.has_path(self._dag, d_node, s_node)):
            loop = [d_node] if s_node == d_node else nx.shortest_path(self._dag, d_node, s_node)
            raise ConnectionRefused(f"cannot link {src} -> {dst}: it would make a cycle "
                                    f"({' -> '.join(loop + [d_node])})")

    # --- edits (each one an undoable command) -------------------------------
    def execute(self, command: cmd.Command) -> cmd.Command:
        command.do(self)
        self.history.push(command)
        self.version += 1
        return command

    def undo(self) -> bool:
        if not self.history.done:
            return False
        c = self.history.done.pop()
        c.undo(self)
        self.history.undone.append(c)
        self.version += 1
        return True

    def redo(self) -> bool:
        if not self.history.undone:
            return False
        c = self.history.undone.pop()
        c.do(self)
        self.history.done.append(c)
        self.version += 1
        return True

    def add_node(self, type_name: str, id: str | None = None, params: dict[str, Any] | None = None,
                 pos: tuple[float, float] = (0.0, 0.0)) -> str:
        node = self.make_node(type_name, id, params, pos)
        self.execute(cmd.AddNode(node))
        return node.id

    def make_node(self, type_name: str, id: str | None = None,
                  params: dict[str, Any] | None = None,
                  pos: tuple[float, float] = (0.0, 0.0)) -> NodeInstance:
        """A node instance of a registered type with validated params, not yet in the graph."""
        nt = self.registry.get(type_name)
        if nt is None:
            raise NodeGraphError(f"unknown node type {type_name!r} (see `rotograph nodes`)")
        node_id = id or self.new_id(type_name)
        if not NODE_ID.match(node_id):
            raise NodeGraphError(f"node id {node_id!r}: use letters, digits, '_' or '-'")
        if node_id in self.nodes:
            raise NodeGraphError(f"a node {node_id!r} already exists")
        values = nt.defaults()
        for name, value in (params or {}).items():
            values[name] = self._coerce(nt, node_id, name, value)
        return NodeInstance(node_id, type_name, nt, values, (float(pos[0]), float(pos[1])))

    def remove_node(self, node_id: str) -> None:
        self.node(node_id)
        self.execute(cmd.RemoveNode(node_id))

    def connect(self, src: str, dst: str) -> None:
        self._check_connect(src, dst)
        self.execute(cmd.Connect(src, dst))

    def disconnect(self, dst: str) -> None:
        if dst not in self._links:
            raise ConnectionRefused(f"{dst} is not linked")
        self.execute(cmd.Disconnect(dst))

    def set_param(self, node_id: str, name: str, value: Any, *, from_text: bool = False) -> None:
        node = self.node(node_id)
        if node.type is None:
            raise NodeGraphError(f"{node_id} is a placeholder for unknown type "
                                 f"{node.type_name!r}: its params cannot be edited")
        value = self._coerce(node.type, node_id, name, value, from_text=from_text)
        self.execute(cmd.SetParam(node_id, name, value))

    def move_node(self, node_id: str, pos: tuple[float, float]) -> None:
        self.node(node_id)
        self.execute(cmd.MoveNode(node_id, pos))

    def set_bypass(self, node_id: str, on: bool = True) -> None:
        self.node(node_id)
        self.execute(cmd.SetFlag(node_id, "bypass", bool(on)))

    def set_mute(self, node_id: str, on: bool = True) -> None:
        self.node(node_id)
        self.execute(cmd.SetFlag(node_id, "mute", bool(on)))

    def _coerce(self, nt: NodeType, node_id: str, name: str, value: Any,
                from_text: bool = False) -> Any:
        p = nt.param(name)
        if p is None:
            names = ", ".join(q.name for q in nt.params) or "none"
            raise ParamError(f"{node_id} ({nt.name}) has no parameter {name!r} (params: {names})")
        try:
            return coerce(p, value, from_text=from_text)
        except ParamError as exc:
            raise ParamError(f"{node_id}.{exc}") from None

    # --- primitives the commands call (no checks, no history) ---------------
    def _insert_node(self, node: NodeInstance) -> None:
        self._topo = None
        self.structure_version += 1
        self.nodes[node.id] = node
        self._dag.add_node(node.id)
        self._eval.forget(node.id)

    def _delete_node(self, node_id: str) -> None:
        self._topo = None
        self.structure_version += 1
        del self.nodes[node_id]
        self._inputs.pop(node_id, None)
        self._dag.remove_node(node_id)
        self._eval.forget(node_id)

    def _link(self, src: str, dst: str, mark: bool = True) -> None:
        """`mark=False`: a loader's link into nodes never evaluated (nothing to mark)."""
        self._topo = None
        self.structure_version += 1
        s_node, d_node = split_ref(src)[0], split_ref(dst)[0]
        self._links[dst] = src
        self._inputs.setdefault(d_node, {})[split_ref(dst)[1]] = src
        n = self._dag.edges[s_node, d_node]["n"] + 1 if self._dag.has_edge(s_node, d_node) else 1
        self._dag.add_edge(s_node, d_node, n=n)
        if mark:
            self._eval.mark_dirty(d_node)

    def _unlink(self, dst: str) -> None:
        self._topo = None
        self.structure_version += 1
        src = self._links.pop(dst)
        s_node, d_node = split_ref(src)[0], split_ref(dst)[0]
        self._inputs[d_node].pop(split_ref(dst)[1], None)
        n = self._dag.edges[s_node, d_node]["n"] - 1
        if n:
            self._dag.edges[s_node, d_node]["n"] = n
        else:
            self._dag.remove_edge(s_node, d_node)
        self._eval.mark_dirty(d_node)

    def _set_param(self, node_id: str, name: str, value: Any) -> None:
        node = self.nodes[node_id]
        node.params[name] = value
        bad = node.extra.get("bad_params")
        if bad and name in bad:  # the file's refused value is replaced: no longer kept
            del bad[name]
            if not bad:
                del node.extra["bad_params"]
        self._eval.mark_dirty(node_id)

    def drop_unknown_param(self, node_id: str, name: str) -> None:
        """Remove a param the file names but the node's type lacks (a typo), undoably."""
        if name not in self.node(node_id).extra.get("unknown_params", {}):
            raise NodeGraphError(f"{node_id} has no unknown parameter {name!r}")
        self.execute(cmd.DropUnknownParam(node_id, name))

    def _set_flag(self, node_id: str, flag: str, value: bool) -> None:
        setattr(self.nodes[node_id], flag, value)
        self._eval.mark_dirty(node_id)

    # --- evaluation ----------------------------------------------------------
    def evaluate(self, *targets: str, progress: ProgressFn | None = None,
                 cancel: CancelToken | None = None, raise_errors: bool = True,
                 values: bool = True) -> Any:
        """Bring the requested outputs up to date and return them.

        `g.evaluate("node.port")` returns that value; `g.evaluate("node")` that node's outputs;
        `g.evaluate()` every node's outputs as {node: {port: value}}. With `values=False`
        nothing is returned (the editor, which reads the values it shows from the cache,
        is spared a copy of every node's outputs)."""
        return self._eval.evaluate(list(targets), progress, cancel, raise_errors, values)

    @property
    def last_evaluated(self) -> list[str]:
        """The nodes the last evaluation computed (not served from a cache), in order."""
        return list(self._eval.last_run)

    def needs(self, *nodes: str) -> set[str]:
        """`nodes` and every node evaluating them runs: their ancestors through the inputs
        each one reads with its params (NodeType.reads)."""
        return self._eval.read_ancestors(list(nodes))

    def value(self, ref: str) -> Any:
        """An output's cached value (None when not evaluated)."""
        node_id, port = split_ref(ref)
        return self._eval.outputs(node_id).get(port)

    def outputs(self, node_id: str) -> dict[str, Any]:
        return self._eval.outputs(node_id)

    def status(self, node_id: str) -> str:
        """'cached' | 'dirty' | 'error' | 'bypassed' | 'muted' | 'placeholder'."""
        return self._eval.status(node_id)

    @property
    def errors(self) -> dict[str, NodeFailure]:
        return self._eval.errors()

    @property
    def own_failures(self) -> list[NodeFailure]:
        """The failures of nodes failing on their own, not for an upstream node, in the
        order they first failed (kept as they happen: no pass over the graph's nodes)."""
        return self._eval.own_failures()

    def warnings(self, node_id: str) -> list[str]:
        return self._eval.warnings(node_id)

    def node_state(self, node_id: str) -> NodeState:
        """The evaluator's record of a node: last failure, warnings, seconds taken (read only)."""
        return self._eval.state(node_id)

    @property
    def stats(self) -> dict[str, dict[str, Any]]:
        return self._eval.stats()

    def reset_stats(self) -> None:
        self._eval.reset_stats()

    def key_cache(self, node_id: str) -> Any:
        """A keyed node's per-key cache (global key, signatures, outputs and hashes)."""
        return self._eval.key_cache(node_id)

    def prime_key_cache(self, node_id: str, cache: Any) -> int:
        """Adopt per-key results computed in another process; returns how many keys."""
        return self._eval.prime_key_cache(node_id, cache)

    def changed_keys(self, ref: str) -> list[int] | None:
        """Keys of a keyed output recomputed by the last evaluation (None: all or not keyed)."""
        node_id, port = split_ref(ref)
        return self._eval.changed_keys(node_id)

    # --- documents -----------------------------------------------------------
    def to_document(self) -> dict[str, Any]:
        from .document import graph_to_document

        return graph_to_document(self)

    def save(self, path: str | Path | None = None) -> Path:
        from .document import save_graph

        return save_graph(self, Path(path) if path else self.path)

    @classmethod
    def load(cls, path: str | Path, registry: Registry | None = None) -> Graph:
        from .document import load_graph

        return load_graph(Path(path), registry)

    @classmethod
    def from_document(cls, doc: Any, base_dir: str | Path | None = None,
                      registry: Registry | None = None) -> Graph:
        from .document import graph_from_document

        return graph_from_document(doc, base_dir, registry)

    def topological(self, nodes: Iterable[str] | None = None) -> list[str]:
        """Dependency order (of the whole graph, or of `nodes`), cached until the next edit."""
        if self._topo is None:
            self._topo = list(nx.topological_sort(self._dag))
        if nodes is None:
            return list(self._topo)
        wanted = set(nodes)
        return [n for n in self._topo if n in wanted]
