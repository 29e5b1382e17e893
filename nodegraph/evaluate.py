"""Pull evaluation with per-node caches, early cutoff and key-by-key recompute.

A node's cache key is built from its parameters and the hashes of its input *values*
(not its ancestry), so an upstream node that re-runs and gives the same value stops the
recompute there. Keyed nodes (LOCAL / window) keep one cache entry per key."""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
import traceback
import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .collector import collector_paused, fewer_collections
from .context import CancelToken, Context, ProgressFn, resolve_path
from .declare import Keying, NodeType
from .errors import Cancelled, EvaluationError, NodeError, NodeFailure
from .fileio import file_identity
from .hashing import Unhashable, keyed_hash, safe_hash, value_hash
from .keyed import Keyed
from .outputs import run_lock
from .params import bad_value_notes

if TYPE_CHECKING:
    from .graph import Graph, NodeInstance

_NONE = b"\0none"
PLANS_KEPT = 4  # evaluation orders kept, for as many sets of targets
_NONE16 = _NONE.ljust(16, b"\0")  # a missing key in a fixed-width signature item


@dataclass
class NodeState:
    dirty: bool = True
    key: bytes | None = None
    outputs: dict[str, Any] | None = None
    out_hashes: dict[str, bytes] = field(default_factory=dict)
    failure: NodeFailure | None = None
    # a tuple: a node without warnings shares the empty one (a list a node, all alive, cost
    # a 20,000-node evaluation one collection of 40,000 objects, 25-40 ms, as it ended)
    warnings: tuple[str, ...] = ()
    fingerprint: Any = None
    written: tuple = ()  # identities of the files a writer's `files` outputs list
    # keyed nodes
    global_key: bytes | None = None
    key_sigs: dict[int, bytes] = field(default_factory=dict)  # a key's window, as bytes
    # per keyed output: {key: value} and {key: hash}, shared with the Keyed last handed on
    # (so never modified: an edit copies them, in C, and sets the re-made keys)
    out_items: dict[str, dict[int, Any]] = field(default_factory=dict)
    out_key_hashes: dict[str, dict[int, bytes]] = field(default_factory=dict)
    # what the last evaluation was made from, for finding an edit's keys without a pass
    # over the clip: the keys (None: no such evaluation), their positions, the keyed
    # inputs' names and per-key hash tables
    key_list: list[int] | None = None
    key_pos: dict[int, int] = field(default_factory=dict)
    in_names: tuple[str, ...] = ()
    in_tables: tuple[dict[int, bytes], ...] = ()
    changed_keys: list[int] | None = None
    # warnings of keys computed elsewhere (`prime_key_cache`): the next evaluation gives them
    primed_warnings: tuple[str, ...] = ()
    memo: dict[str, Any] = field(default_factory=dict)  # the node's own scratch (ctx.memo)
    # per keyed output: the keys hashed last time and each key's part of the output's hash,
    # so an edit re-makes only the changed keys' parts (cleared with the per-key cache)
    hash_parts: dict[str, tuple[list[int], dict[int, bytes]]] = field(default_factory=dict)
    # stats
    evals: int = 0
    keys: int = 0
    seconds: float = 0.0
    last_seconds: float = 0.0
    # this process's CPU time in the node (a loaded machine's wall clock says little)
    cpu_seconds: float = 0.0
    last_cpu_seconds: float = 0.0
    cutoffs: int = 0
    hits: int = 0


@dataclass
class KeyCache:
    global_key: bytes | None  # params + non-keyed inputs + metas
    sigs: dict[int, bytes]  # per key: hash of the keyed inputs in its window
    entries: dict[int, tuple[dict[str, Any], dict[str, bytes]]]  # key -> (outputs, hashes)
    # what the node warned while computing these keys (its compute_key, not its finish)
    warnings: tuple[str, ...] = ()


class _Failed(Exception):
    def __init__(self, message: str, tb: str = ""):
        self.message, self.tb = message, tb


class Evaluator:
    def __init__(self, graph: Graph):
        # held weakly: the graph owns its evaluator, and a cycle between them left every
        # closed graph (its nodes' params, its values) for the cyclic collector, which
        # then ran inside the next evaluation (~2-3 ms at 18 keys, per closed graph)
        self._graph = weakref.ref(graph)
        self._state: dict[str, NodeState] = {}
        # the nodes the last evaluation computed (not served from a cache), in its order:
        # the editor's "evaluated ..." without comparing every node's stats before and after
        self.last_run: list[str] = []
        # the nodes failing on their own (not for an upstream failure), in the order they
        # failed: the editor's status after each evaluation, without a pass over every node
        self._own_failures: dict[str, NodeFailure] = {}
        # evaluation orders found for sets of targets ({targets: order}, a few), good for
        # the graph's structure_version `_plans_for`: the editor alternates two sets
        # (what its viewers show, then the rest)
        self._plans: dict[tuple[str, ...], list[str]] = {}
        self._plans_for = -1

    @property
    def g(self) -> Graph:
        g = self._graph()
        if g is None:
            raise RuntimeError("the graph of this evaluator is gone")
        return g

    # --- bookkeeping ---------------------------------------------------------
    def state(self, node_id: str) -> NodeState:
        st = self._state.get(node_id)
        if st is None:
            st = self._state[node_id] = NodeState()
        return st

    def forget(self, node_id: str) -> None:
        self._state.pop(node_id, None)
        self._own_failures.pop(node_id, None)
        if node_id in self.g.dag:
            self.mark_dirty(node_id)

    def mark_dirty(self, node_id: str) -> None:
        """An edit to node_id: it and everything downstream may be stale."""
        self.state(node_id).dirty = True
        for d in self.g.descendants(node_id):
            self.state(d).dirty = True

    def outputs(self, node_id: str) -> dict[str, Any]:
        return dict(self.state(node_id).outputs or {})

    def errors(self) -> dict[str, NodeFailure]:
        return {n: s.failure for n, s in self._state.items() if s.failure and n in self.g.nodes}

    def own_failures(self) -> list[NodeFailure]:
        """The failures that are not an upstream node's, in the order they first failed."""
        nodes = self.g.nodes
        return [f for n, f in self._own_failures.items() if n in nodes]

    def warnings(self, node_id: str) -> list[str]:
        return list(self.state(node_id).warnings)

    def changed_keys(self, node_id: str) -> list[int] | None:
        return self.state(node_id).changed_keys

    def status(self, node_id: str) -> str:
        node, st = self.g.node(node_id), self.state(node_id)
        if node.is_placeholder:
            return "placeholder"
        if node.mute:
            return "muted"
        if node.bypass:
            return "bypassed"
        if st.failure is not None:
            return "error"
        if st.dirty or st.outputs is None:
            return "dirty"
        return "cached"

    def key_cache(self, node_id: str) -> KeyCache:
        """A keyed node's per-key cache: what farm workers ship between processes."""
        st = self.state(node_id)
        items, hashes = st.out_items, st.out_key_hashes
        return KeyCache(st.global_key, dict(st.key_sigs),
                        {k: ({n: d[k] for n, d in items.items()},
                             {n: d[k] for n, d in hashes.items()}) for k in st.key_sigs},
                        tuple(st.warnings))

    def prime_key_cache(self, node_id: str, cache: KeyCache) -> int:
        """Adopt per-key results computed elsewhere (same global key only); the engine's own
        signature check still decides, key by key, whether they are reused."""
        st = self.state(node_id)
        if cache.global_key is None or st.global_key not in (None, cache.global_key):
            return 0
        st.global_key, st.key_list = cache.global_key, None
        st.hash_parts = {}
        # the tables may be shared with a Keyed handed on: set keys in copies
        items = {n: dict(d) for n, d in st.out_items.items()}
        key_hashes = {n: dict(d) for n, d in st.out_key_hashes.items()}
        n = 0
        for k, (outs, hashes) in cache.entries.items():
            if k in cache.sigs and outs.keys() == hashes.keys():
                st.key_sigs[k] = cache.sigs[k]
                for name, v in outs.items():
                    items.setdefault(name, {})[k] = v
                    key_hashes.setdefault(name, {})[k] = hashes[name]
                n += 1
        st.out_items, st.out_key_hashes = items, key_hashes
        st.primed_warnings += tuple(w for w in cache.warnings if w not in st.primed_warnings)
        return n

    def stats(self) -> dict[str, dict[str, Any]]:
        return {n: {"evals": s.evals, "keys": s.keys, "seconds": round(s.seconds, 6),
                    "last_seconds": round(s.last_seconds, 6),
                    "cpu_seconds": round(s.cpu_seconds, 6),
                    "last_cpu_seconds": round(s.last_cpu_seconds, 6), "cutoffs": s.cutoffs,
                    "cache_hits": s.hits, "status": self.status(n)}
                for n, s in self._state.items() if n in self.g.nodes}

    def reset_stats(self) -> None:
        for s in self._state.values():
            s.evals = s.keys = s.cutoffs = s.hits = 0
            s.seconds = s.last_seconds = s.cpu_seconds = s.last_cpu_seconds = 0.0

    # --- evaluation ------------------------------------------------------------
    def evaluate(self, targets: list[str], progress: ProgressFn | None,
                 cancel: CancelToken | None, raise_errors: bool, values: bool = True) -> Any:
        target_nodes = [t.partition(".")[0] for t in targets]
        self.last_run = []
        order = self._order(target_nodes) if target_nodes else self.g.topological()
        total = len(order)
        nodes = self.g.nodes
        lock = run_lock(self.g.out_dir) if self._writers(order) else contextlib.nullcontext()
        # each node's state looked up once, here, and kept for the answer: on a big graph a
        # lookup in a per-node dict is a cache miss (~50 ns more at 20,000 nodes than 1,000)
        states: list[NodeState] = []
        with lock, fewer_collections():
            for i, nid in enumerate(order):
                if cancel is not None and cancel.cancelled:
                    raise Cancelled(f"cancelled before {nid}")
                if progress is not None:
                    progress("", i, total, nid)
                st = self.state(nid)
                states.append(st)
                self._run(nodes[nid], st, progress, cancel)
        if progress is not None:
            progress("", total, total, "")
        if raise_errors:
            failed = (self._root_failures(target_nodes) if target_nodes
                      else _root_failures(self._state, zip(order, states, strict=True)))
            if failed:
                raise EvaluationError(failed)
        if not values:
            return None
        if not targets:
            # one fresh dict a node, all kept: with the collector's default threshold back,
            # a 20,000-node graph's answer cost ~30 collections, each walking it again
            with collector_paused():
                return {n: dict(st.outputs or {}) for n, st in zip(order, states, strict=True)}
        values = [self._lookup(t) for t in targets]
        return values[0] if len(values) == 1 else dict(zip(targets, values, strict=True))

    def _order(self, target_nodes: list[str]) -> list[str]:
        """What evaluating these nodes runs, in dependency order. Kept for the next
        evaluation of the same targets while no node or link is added or removed, unless a
        node among them reads inputs by its params (NodeType.reads; then a param edit may
        change it): the editor evaluates every node after each edit, and finding the order
        again was half of a 20,000-node graph's pass after a one-node edit (~50 ms)."""
        g = self.g
        if self._plans_for != g.structure_version:
            self._plans, self._plans_for = {}, g.structure_version
        key = tuple(target_nodes)
        order = self._plans.get(key)
        if order is not None:
            return order
        for nid in target_nodes:
            g.node(nid)
        needed = self._with_ancestors(target_nodes)
        nodes = g.nodes
        readers = [n for n in needed if nodes[n].type is not None and nodes[n].type.reads]
        if any(self._unread(n) for n in readers):
            needed = self.read_ancestors(target_nodes)
        # every node (the editor's whole graph): the order as it is, not filtered
        order = g.topological(None if len(needed) == len(nodes) else needed)
        if not readers:
            if len(self._plans) >= PLANS_KEPT:
                del self._plans[next(iter(self._plans))]  # the oldest
            self._plans[key] = order
        return order

    def _with_ancestors(self, nodes: list[str]) -> set[str]:
        """These nodes and all their ancestors, in one walk up the graph (the editor asks
        for every node of the graph at once: one ancestors() call a target was quadratic,
        4.2 s for a 2,000-node chain)."""
        pred = self.g.upstream()
        needed = set(nodes)
        stack = list(needed)
        while stack:
            for p in pred[stack.pop()]:
                if p not in needed:
                    needed.add(p)
                    stack.append(p)
        return needed

    def _writers(self, order: list[str]) -> bool:
        """Whether any of these nodes writes files (then the run holds the output folder).
        A type that can never write is skipped without asking: well under a microsecond a
        node."""
        nodes = self.g.nodes
        for nid in order:
            node = nodes[nid]
            nt = node.type
            if nt is not None and not node.mute and nt.can_write and nt.writes(node.params):
                return True
        return False

    def _root_failures(self, nodes: list[str]) -> list[NodeFailure]:
        """The failures behind `nodes`: the failing ancestor first, then who it stopped."""
        return _root_failures(self._state, ((n, self._state[n]) for n in nodes))

    def _lookup(self, target: str) -> Any:
        nid, _, port = target.partition(".")
        outs = self.state(nid).outputs or {}
        if not port:
            return dict(outs)
        node = self.g.node(nid)
        if node.type is not None and node.type.output(port) is None:
            raise NodeError(f"{nid} has no output {port!r}")
        return outs.get(port)

    def _run(self, node: NodeInstance, st: NodeState, progress: ProgressFn | None,
             cancel: CancelToken | None) -> None:
        nid, nt = node.id, node.type
        if nt is None:
            self._fail(st, nid, f"unknown node type {node.type_name!r}: this install has no such "
                                "node (kept as a placeholder; saved back unchanged)")
            return
        if node.extra.get("bad_params"):  # kept by a repairing load: never run on the default
            self._fail(st, nid, "; ".join(bad_value_notes(nt, node.extra["bad_params"])))
            return
        if not st.dirty and nt.fingerprint is None and not st.written and (
                st.outputs is not None if st.failure is None else st.failure.upstream is not None):
            # up to date, with no file to look at: a hit, without resolving its params (the
            # editor's evaluation after an edit passes over every node of the graph)
            st.hits += 1
            return
        params = self._resolved_params(node, nt)
        if nt.fingerprint is not None:
            try:
                fp = nt.fingerprint(params)
            except Exception as exc:  # a broken fingerprint must not hide the node's own error
                fp = ("fingerprint-error", str(exc))
            if fp != st.fingerprint:
                st.fingerprint, st.dirty = fp, True
        if st.written and _identities(st.written) != st.written:
            st.dirty, st.key = True, None  # a file it wrote was deleted or changed: write again
        elif st.failure is not None and st.failure.upstream is None and nt.writes(params):
            st.dirty = True  # a refused write is retried: the user may have moved the file
        if not st.dirty and (st.outputs is not None or st.failure is not None):
            st.hits += 1
            return
        try:
            inputs, in_hashes = self._gather(node, nt, self.g.links_into(nid))
        except _Upstream as up:
            self._fail(st, nid, f"upstream failed: {up.node}", upstream=up.node)
            return
        flags = (b"B" if node.bypass else b"") + (b"M" if node.mute else b"")
        # A node that writes files is only up to date for the folder it wrote into, and
        # its work is the writing: such nodes key on the output folder, and only a store
        # that can put their files into this folder serves them (`get_written`), under a
        # key without the folder (the same files, written into another folder before).
        writes = nt.writes(params)
        # hashed once per run: a trace's params are most of a small graph's hashing
        params_hash = value_hash(params)
        parts = (nt.name.encode(), flags, params_hash, safe_hash(st.fingerprint))
        out_dir = str(self.g.out_dir.resolve()).encode() if writes else b""
        key = _combine(*parts, out_dir, *in_hashes.values())
        if key == st.key and st.failure is None and st.outputs is not None:
            st.dirty = False
            st.cutoffs += 1
            return
        store = self.g.result_store
        if writes and not hasattr(store, "get_written"):
            store = None
        store_key = _combine(*parts, b"", *in_hashes.values()) if writes else key
        if store is not None and not (node.mute or node.bypass):
            hit = (store.get_written(nid, nt.name, store_key, self.g.out_dir) if writes
                   else store.get(nid, nt.name, key))
            if hit is not None:
                outs, hashes, warned = hit
                st.hits += 1
                st.primed_warnings = ()  # the entry keeps the warnings of all its keys
                self._accept(st, nid, key, dict(outs), dict(hashes), list(warned))
                if writes:
                    st.written = _identities(_written_paths(nt, outs))
                return
        ctx = Context(nid, self.g.base_dir, self.g.out_dir, progress, cancel,
                      self.g.allow_outside)
        ctx.memo = st.memo  # every node's own scratch between evaluations
        # the keys computed elsewhere warn here, as if computed here (a farm's chunks)
        if st.primed_warnings:
            ctx.warnings += st.primed_warnings
            st.primed_warnings = ()
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            if node.mute:
                outs = {o.name: None for o in nt.outputs}
                hashes = {o.name: _NONE for o in nt.outputs}
            elif node.bypass:
                outs, hashes = self._bypass(nt, inputs, in_hashes)
            elif nt.is_keyed:
                outs, hashes = self._compute_keyed(ctx, st, nt, inputs, in_hashes, params,
                                                   params_hash)
            else:
                outs = self._compute_global(ctx, nt, inputs, params)
                _reuse_key_hashes(outs, st.outputs)
                hashes = {name: safe_hash(v) for name, v in outs.items()}
                st.changed_keys = None
        except Cancelled:
            raise
        except _Failed as f:
            self._fail(st, nid, f.message, tb=f.tb)
            return
        finally:
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            st.seconds += dt
            st.last_seconds = dt
            st.cpu_seconds += dc
            st.last_cpu_seconds = dc
        st.evals += 1
        self.last_run.append(nid)
        if store is not None and not (node.mute or node.bypass):
            if writes:
                store.put_written(nid, nt.name, store_key, outs, hashes, self.g.out_dir,
                                  list(ctx.warnings))
            else:
                store.put(nid, nt.name, key, outs, hashes, list(ctx.warnings))
        self._accept(st, nid, key, outs, hashes, ctx.warnings)
        if writes:
            st.written = _identities(_written_paths(nt, outs))

    def _accept(self, st: NodeState, nid: str, key: bytes, outs: dict[str, Any],
                hashes: dict[str, bytes], warnings: list[str]) -> None:
        changed = hashes != st.out_hashes
        st.outputs, st.out_hashes, st.key = outs, hashes, key
        st.failure, st.dirty, st.warnings = None, False, tuple(warnings)
        if self._own_failures:
            self._own_failures.pop(nid, None)
        if changed:
            for succ in self.g.dag.successors(nid):
                self.state(succ).dirty = True

    def _fail(self, st: NodeState, nid: str, message: str, tb: str = "",
              upstream: str | None = None) -> None:
        st.failure = NodeFailure(nid, message, tb, upstream)
        if upstream is None:
            self._own_failures[nid] = st.failure
        else:
            self._own_failures.pop(nid, None)
        st.written = ()
        st.outputs, st.out_hashes, st.key, st.dirty = None, {}, None, False
        st.global_key, st.key_sigs, st.out_items, st.out_key_hashes = None, {}, {}, {}
        st.hash_parts, st.key_list, st.in_tables = {}, None, ()
        for succ in self.g.dag.successors(nid):
            self.state(succ).dirty = True

    def _resolved_params(self, node: NodeInstance, nt: NodeType) -> dict[str, Any]:
        params = dict(node.params)
        for p in nt.params:
            if p.type == "path" and params.get(p.name):
                params[p.name] = str(resolve_path(self.g.base_dir, params[p.name]))
        return params

    def _unread(self, nid: str) -> frozenset[str]:
        """The linked inputs of `nid` its params make it not read (NodeType.reads); a muted
        or bypassed node passes its inputs on, so it reads them all."""
        node = self.g.nodes[nid]
        nt = node.type
        if nt is None or nt.reads is None or node.mute or node.bypass:
            return frozenset()
        return nt.unread(self._resolved_params(node, nt))

    def read_ancestors(self, targets: list[str]) -> set[str]:
        """`targets` and what they need, following only the links into inputs read."""
        seen, todo = set(targets), list(targets)
        while todo:
            nid = todo.pop()
            unread = self._unread(nid)
            for inp, src in self.g.inputs_of(nid).items():
                s_id = src.partition(".")[0]
                if inp not in unread and s_id not in seen:
                    seen.add(s_id)
                    todo.append(s_id)
        return seen

    def _gather(self, node: NodeInstance, nt: NodeType, links: Mapping[str, str]
                ) -> tuple[dict[str, Any], dict[str, bytes]]:
        """The values and hashes of a node's inputs; `links`: its {input: 'src.port'}."""
        inputs: dict[str, Any] = {}
        hashes: dict[str, bytes] = {}
        unread = self._unread(node.id) if nt.reads is not None else frozenset()
        for inp in nt.inputs:
            src = links.get(inp.name)
            if src is None or inp.name in unread:
                inputs[inp.name], hashes[inp.name] = None, _NONE
                continue
            s_id, _, s_port = src.partition(".")
            sst = self.state(s_id)
            if sst.failure is not None:
                raise _Upstream(sst.failure.upstream or s_id)
            outs = sst.outputs or {}
            inputs[inp.name] = outs.get(s_port)
            hashes[inp.name] = sst.out_hashes.get(s_port, _NONE)
        return inputs, hashes

    def _bypass(self, nt: NodeType, inputs: dict[str, Any],
                in_hashes: dict[str, bytes]) -> tuple[dict[str, Any], dict[str, bytes]]:
        outs = {o.name: inputs.get(nt.bypass[o.name]) if o.name in nt.bypass else None
                for o in nt.outputs}
        hashes = {o.name: in_hashes.get(nt.bypass[o.name], _NONE) if o.name in nt.bypass
                  else _NONE for o in nt.outputs}
        return outs, hashes

    def _check_required(self, nt: NodeType, inputs: dict[str, Any]) -> None:
        for inp in nt.inputs:
            if not inp.optional and inputs.get(inp.name) is None:
                raise _Failed(f"input {inp.name!r} ({inp.type}) is not connected or has no value")

    def _compute_global(self, ctx: Context, nt: NodeType, inputs: dict[str, Any],
                        params: dict[str, Any]) -> dict[str, Any]:
        self._check_required(nt, inputs)
        result = _call(nt.compute, ctx, inputs, params)
        return _check_outputs(nt, result, [o.name for o in nt.outputs])

    def _compute_keyed(self, ctx: Context, st: NodeState, nt: NodeType, inputs: dict[str, Any],
                       in_hashes: dict[str, bytes], params: dict[str, Any],
                       params_hash: bytes) -> tuple[dict[str, Any], dict[str, bytes]]:
        self._check_required(nt, inputs)
        keyed_names = [i.name for i in nt.inputs if i.keyed]
        keyed = {n: _as_keyed(n, inputs[n]) for n in keyed_names if inputs.get(n) is not None}
        others = [n for n in in_hashes if n not in keyed_names]
        metas = [_meta_hash(k) for k in keyed.values()]
        gkey = _combine(params_hash, *(in_hashes[n] for n in others), *metas)
        kvs = list(keyed.values())
        keys = _union_keys(kvs)
        keying = _keying(nt, params)
        # GLOBAL from keying_for: every key reads every key (a whole-clip solve). Its keys
        # are signed as LOCAL ones behind one digest of the whole clip, so any change
        # re-makes all keys (in one batch) without an O(keys^2) window signature.
        whole = keying.kind == "global"
        before, after = (0, 0) if whole else (keying.radius, keying.after)
        names = tuple(keyed)
        tables = tuple(kv.hash_table() for kv in kvs)
        same_global = gkey == st.global_key
        # An edit of the same keys (the usual case) is found by comparing the inputs' hash
        # tables with last time's in C, and the node's tables are updated in place: no
        # Python pass over the whole clip. Otherwise every key's signature is re-made.
        incremental = (same_global and st.key_list is not None and names == st.in_names
                       and keys == st.key_list)
        new_sigs: dict[int, bytes]
        if incremental:
            keys, pos = st.key_list, st.key_pos  # type: ignore[assignment]
            todo = _edited(keys, pos, st.in_tables, tables, before, after)
            if whole and todo:
                todo = list(keys)
                new_sigs = _clip_signatures(_key_signatures(keys, tables, 0, 0))
            else:
                new_sigs = {k: _window_sig(keys, pos[k], tables, before, after) for k in todo}
        else:
            pos = {k: i for i, k in enumerate(keys)}
            new_sigs = _key_signatures(keys, tables, before, after)
            if whole:
                new_sigs = _clip_signatures(new_sigs)
            old_sigs = st.key_sigs if same_global else {}
            todo = [k for k in keys if new_sigs[k] != old_sigs.get(k)]
        # Until this evaluation commits, the tables and ctx.memo may disagree (a cancel
        # inside `finish` leaves the memo half-updated): no edit may start from them.
        st.key_list = None
        keyed_outs = [o.name for o in nt.outputs if o.keyed]
        ctx.meta = {n: kv.meta for n, kv in keyed.items()}
        ctx.keys, ctx.radius, ctx.ahead, ctx.memo = keys, before, after, st.memo
        if whole:  # ctx.window(k) is the whole clip
            ctx.radius = ctx.ahead = len(keys)
        ctx._pos = pos
        ctx.changed = todo if incremental else None
        made: dict[int, dict[str, Any]] = {}
        if todo:
            if nt.compute_keys is not None:
                results = self._run_batch(ctx, nt, todo, inputs, keyed, params, keyed_outs)
            else:
                results = self._run_per_key(ctx, nt, todo, inputs, keyed, others, params,
                                            keyed_outs)
            made = dict(results)
            ctx.report(len(todo), len(todo), "")
        items, key_hashes = _key_tables(st, keyed_outs, keys, made, incremental)
        default_meta = kvs[0].meta if kvs else None
        metas_out = dict(_call(nt.meta, ctx, inputs, params)) if nt.meta else {}
        outs: dict[str, Any] = {}
        for n in keyed_outs:  # an input's meta passed on keeps its hash
            outs[n] = Keyed._sorted(items[n], metas_out.get(n, default_meta), key_hashes[n],
                                    kvs[0] if kvs else None)
        hashes = {n: _keyed_output_hash(st, n, outs[n], keys, todo if same_global else None)
                  for n in keyed_outs}
        rest = [o.name for o in nt.outputs if not o.keyed]
        if rest:
            extra = _check_outputs(nt, _call(nt.finish, ctx, dict(outs), inputs, params), rest)
            outs.update(extra)
            if self.g.result_store is None:
                # `finish` is a pure function of the node's inputs and keyed outputs: its
                # outputs are named by those hashes (hashing a long report on every
                # edit costs more than making it). A result store re-hashes the values it
                # decodes against the engine's hashes, so with one they hash by value.
                base = _combine(gkey, safe_hash(st.fingerprint),
                                *(in_hashes.get(n, _NONE) for n in keyed_names),
                                *hashes.values())
                hashes.update({n: _combine(base, b"finish", n.encode()) for n in extra})
            else:
                hashes.update({n: safe_hash(v) for n, v in extra.items()})
        # commit everything together, only now that the node succeeded
        if incremental:
            st.key_sigs.update(new_sigs)
        else:
            st.key_sigs = new_sigs
        st.global_key, st.out_items, st.out_key_hashes = gkey, items, key_hashes
        st.key_list, st.key_pos, st.in_names, st.in_tables = keys, pos, names, tables
        st.keys += len(todo)
        st.changed_keys = todo if same_global else None
        return outs, hashes

    def _run_batch(self, ctx: Context, nt: NodeType, todo: list[int], inputs: dict[str, Any],
                   keyed: dict[str, Keyed], params: dict[str, Any], keyed_outs: list[str]
                   ) -> list[tuple[int, dict[str, Any]]]:
        """One call for every dirty key; keyed inputs are handed over whole."""
        ctx.report(0, len(todo), f"{len(todo)} keys")
        kin = dict(inputs)
        kin.update(keyed)
        res = _call(nt.compute_keys, ctx, todo, kin, params)
        if not isinstance(res, Mapping):
            raise _Failed(f"{nt.name} compute_keys returned {type(res).__name__}, "
                          "not {key: outputs}")
        missing = [k for k in todo if k not in res]
        if missing:
            raise _Failed(f"{nt.name} compute_keys gave no result for keys {missing[:10]}"
                          + (" ..." if len(missing) > 10 else ""))
        expected = set(keyed_outs)
        out = []
        for k in todo:
            r = res[k]
            if not isinstance(r, Mapping) or r.keys() != expected:
                raise _Failed(f"key {k}: {nt.name} returned outputs "
                              f"{sorted(r) if isinstance(r, Mapping) else type(r).__name__}; "
                              f"expected {keyed_outs}")
            out.append((k, r if type(r) is dict else dict(r)))
        return out

    def _run_per_key(self, ctx: Context, nt: NodeType, todo: list[int], inputs: dict[str, Any],
                     keyed: dict[str, Keyed], others: list[str], params: dict[str, Any],
                     keyed_outs: list[str]) -> list[tuple[int, dict[str, Any]]]:
        windowed = ctx.radius or ctx.ahead
        out = []
        for n_done, k in enumerate(todo):
            ctx.report(n_done, len(todo), f"key {k}")
            win = ctx.window(k) if windowed else None
            kin: dict[str, Any] = {n: inputs[n] for n in others}
            for n in (i.name for i in nt.inputs if i.keyed):
                kv = keyed.get(n)
                if win is not None:
                    kin[n] = {w: kv[w] for w in win if kv is not None and w in kv}
                else:
                    kin[n] = kv.get(k) if kv is not None else None
            try:
                res = _call(nt.compute_key, ctx, k, kin, params)
                res = _check_outputs(nt, res, keyed_outs)
            except _Failed as f:
                raise _Failed(f"key {k}: {f.message}", f.tb) from None
            out.append((k, res))
        return out


def _root_failures(states: dict[str, NodeState], nodes: Iterable[tuple[str, NodeState]]
                   ) -> list[NodeFailure]:
    """The failures of these (node, state) pairs: the failing ancestor first, then who it
    stopped."""
    out: dict[str, NodeFailure] = {}
    for n, st in nodes:
        f = st.failure
        if f is None:
            continue
        if f.upstream is not None and states[f.upstream].failure is not None:
            out.setdefault(f.upstream, states[f.upstream].failure)  # type: ignore
        out.setdefault(n, f)
    return list(out.values())


def _keying(nt: NodeType, params: dict[str, Any]) -> Keying:
    """The keying these params need (`keying_for`), checked to be no wider than declared
    (the farm's chunk halos are sized by the declared one)."""
    if nt.keying_for is None:
        return nt.keying
    k = _call(nt.keying_for, params)
    if not isinstance(k, Keying):
        raise _Failed(f"{nt.name} keying_for gave {k!r}, not a Keying")
    if k.kind == "global":  # the whole clip: never chunked by the farm (batch/chunking.py)
        return k
    if k.radius > nt.keying.radius or k.after > nt.keying.after:
        raise _Failed(f"{nt.name} keying_for gave {k}, not GLOBAL, LOCAL or a window "
                      f"within {nt.keying}")
    return k


def _clip_signatures(items: dict[int, bytes]) -> dict[int, bytes]:
    """A whole-clip node's per-key signatures: one digest of every key's item (key
    number and input hashes, so an added or dropped key changes it too) before each
    key's own item."""
    digest = hashlib.blake2b(b"".join(items.values()), digest_size=16).digest()
    return {k: digest + v for k, v in items.items()}


def _key_tables(st: NodeState, names: list[str], keys: list[int],
                made: dict[int, dict[str, Any]], incremental: bool
                ) -> tuple[dict[str, dict[int, Any]], dict[str, dict[int, bytes]]]:
    """Per keyed output, {key: value} and {key: hash} for `keys`: the re-made keys from
    `made`, the rest kept. An edit copies last time's tables (C-level) and sets its keys;
    otherwise they are rebuilt in key order."""
    hashed = {k: {n: safe_hash(v) for n, v in res.items()} for k, res in made.items()}
    items: dict[str, dict[int, Any]] = {}
    key_hashes: dict[str, dict[int, bytes]] = {}
    for n in names:
        old_items, old_hashes = st.out_items.get(n, {}), st.out_key_hashes.get(n, {})
        if incremental:
            it, kh = dict(old_items), dict(old_hashes)
            for k, res in made.items():
                it[k], kh[k] = res[n], hashed[k][n]
        else:
            it = {k: made[k][n] if k in made else old_items[k] for k in keys}
            kh = {k: hashed[k][n] if k in made else old_hashes[k] for k in keys}
        items[n], key_hashes[n] = it, kh
    return items, key_hashes


def _edited(keys: list[int], pos: dict[int, int], old: tuple[dict[int, bytes], ...],
            new: tuple[dict[int, bytes], ...], before: int, after: int) -> list[int]:
    """The keys to re-make after an edit of the same keys: those whose window holds a key
    whose hash differs in any keyed input (a symmetric difference of the hash tables' items,
    done in C), sorted."""
    changed: set[int] = set()
    for o, t in zip(old, new, strict=True):
        if o is not t:
            changed.update(k for k, _ in o.items() ^ t.items())
    if not changed or not (before or after):
        return sorted(changed)
    out: set[int] = set()
    for k in changed:  # key j reads keys j-before .. j+after: k is read by k-after .. k+before
        i = pos[k]
        out.update(keys[max(0, i - after): i + before + 1])
    return sorted(out)


def _union_keys(kvs: list[Keyed]) -> list[int]:
    if not kvs:
        return []
    first = kvs[0].keys_sorted
    if all(len(kv) == len(first) for kv in kvs[1:]) and all(
            kv.keys_sorted == first for kv in kvs[1:]):
        return first
    return sorted(set().union(*(kv.keys() for kv in kvs)))


def _keyed_output_hash(st: NodeState, name: str, kv: Keyed, keys: list[int],
                       todo: list[int] | None) -> bytes:
    """`value_hash(kv)`, its per-key parts kept in `st.hash_parts`: when the keys are those
    of last time, only the re-made keys' parts (todo) are redone (None: all of them)."""
    last = st.hash_parts.get(name)
    if todo is None or last is None or last[0] != keys:
        parts = {k: b"%d=" % k + kv.key_hash(k) for k in keys}
    else:
        parts = last[1]
        for k in todo:
            parts[k] = b"%d=" % k + kv.key_hash(k)
    st.hash_parts[name] = (keys, parts)
    return keyed_hash(_meta_hash(kv), b"".join(parts.values()))


def _reuse_key_hashes(outs: dict[str, Any], last: dict[str, Any] | None) -> None:
    """A whole-clip node's keyed outputs take last time's per-key hashes of the values
    it handed on again (the same objects): a one-key edit of a trace hashes one key."""
    if not last:
        return
    for name, v in outs.items():
        old = last.get(name)
        if isinstance(v, Keyed) and isinstance(old, Keyed) and old is not v:
            v.reuse_hashes(old)


def _meta_hash(kv: Keyed) -> bytes:
    """A Keyed's meta hash, or (as safe_hash) a fresh digest when its meta is unhashable."""
    try:
        return kv.meta_hash()
    except Unhashable:
        return os.urandom(16)


def _sig_item(k: int, tables: tuple[dict[int, bytes], ...]) -> bytes:
    return k.to_bytes(8, "little", signed=True) + b"".join(t.get(k, _NONE16) for t in tables)


def _window_sig(keys: list[int], i: int, tables: tuple[dict[int, bytes], ...], before: int,
                after: int) -> bytes:
    return b"".join(_sig_item(k, tables) for k in keys[max(0, i - before): i + after + 1])


def _key_signatures(keys: list[int], tables: tuple[dict[int, bytes], ...], before: int,
                    after: int) -> dict[int, bytes]:
    """Per key: its number and the hashes of every keyed input in its window, as plain
    bytes (fixed-width items, so the concatenation is unambiguous and needs no hashing)."""
    if len(tables) == 1:
        t = tables[0]
        items = [k.to_bytes(8, "little", signed=True) + t[k] for k in keys]
    else:
        items = [_sig_item(k, tables) for k in keys]
    if not (before or after):
        return dict(zip(keys, items, strict=True))
    return {k: b"".join(items[max(0, i - before): i + after + 1]) for i, k in enumerate(keys)}


class _Upstream(Exception):
    def __init__(self, node: str):
        self.node = node


def _call(fn: Any, *args: Any) -> Any:
    try:
        return fn(*args)
    except (Cancelled, _Failed):
        raise
    except NodeError as exc:
        raise _Failed(str(exc)) from None
    except OSError as exc:  # a full disk, a read-only folder: the file and the reason
        where = f" {exc.filename}" if exc.filename else " its files"
        raise _Failed(f"cannot read or write{where}: {exc.strerror or exc}",
                      traceback.format_exc()) from None
    except Exception as exc:
        raise _Failed(f"{type(exc).__name__}: {exc}", traceback.format_exc()) from None


def _check_outputs(nt: NodeType, result: Any, expected: list[str]) -> dict[str, Any]:
    if not isinstance(result, Mapping):
        raise _Failed(f"{nt.name} returned {type(result).__name__}, not a dict of outputs")
    missing = [n for n in expected if n not in result]
    extra = [n for n in result if n not in expected]
    if missing or extra:
        raise _Failed(f"{nt.name} returned outputs {sorted(result)}; expected {expected}")
    return dict(result)


def _as_keyed(name: str, value: Any) -> Keyed:
    if isinstance(value, Keyed):
        return value
    if isinstance(value, Mapping) and all(isinstance(k, int) for k in value):
        return Keyed(value, getattr(value, "meta", None))
    raise _Failed(f"input {name!r} expects keyed values ({{frame: value}}), "
                  f"got {type(value).__name__}")


def _combine(*parts: bytes) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        h.update(len(p).to_bytes(4, "little"))
        h.update(p)
    return h.digest()



def _written_paths(nt: NodeType, outs: Mapping[str, Any]) -> tuple:
    paths: list[str] = []
    for o in nt.outputs:
        if o.type == "files" and isinstance(outs.get(o.name), (list, tuple)):
            paths += [str(p) for p in outs[o.name]]
    return tuple(paths)


def _identities(paths: tuple) -> tuple:
    """(path, size, mtime) of each file; compared with what was written to notice a file
    deleted or edited since, per node (two nodes with the same params are two writers)."""
    return tuple(file_identity(p[0] if isinstance(p, tuple) else p) for p in paths)
