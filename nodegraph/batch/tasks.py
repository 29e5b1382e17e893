"""What a Dask worker runs: plain JSON-able payloads in, small JSON-able results out.

A payload carries the graph *document* as JSON text, the shot's overrides, folders and
the pack config; node types come from the worker's own registry. Nothing here is
pickled but these plain dicts (Dask's own transport of them)."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
import traceback
import uuid
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..document import graph_from_document, parse_document
from ..errors import NodeGraphError
from ..fileio import replace_best_effort
from ..graph import Graph
from ..keyed import Keyed
from ..registry import Registry
from . import chunking, sinks
from .packs import worker_registry
from .store import UMASK, ResultStore
from .timeline import Timeline

# The shot's own chunk gets this many times a chunk task's keys before this worker has
# measured the region: a chunk task's keys also pay for their inputs read from the store
# and their results stored and read back (two-view template, 2,016 keys, store format 2:
# a chunk task's key ~1.3-1.5 ms of CPU plus ~0.015 s per task, a key computed in place
# ~1.2-1.3 ms; with format 1's per-key JSON it was ~2.4 ms against ~1.3).
# Once the region's rate is known, `_own_weight` balances the two from the rates.
OWN_CHUNK_WEIGHT = 1.6  # until this worker has split the region (then `_own_weight`)
MAX_OWN_WEIGHT = 8.0
# A shot is split only when the split is estimated to shorten it by more than this many
# CPU seconds (the plan's `min_gain`; 0 or less: split whenever workers are idle). The
# estimate (`_split_saving`) is the region's keyed work less what the split still leaves
# on this task's critical path: the longer of its own chunk and a chunk task (whose keys
# cost more than keys computed in place, plus a fixed cost per task), reading the moved
# keys' results back and a fixed cost per split. The region's reports (its nodes'
# `finish`) stay here either way and are not counted as moved. Rates are measured in
# this worker process by region (node types and params): the keyed work per key from a
# chunk computed in place (or, before any split, from a whole shot's node seconds), the
# rest from this worker's previous splits of the region; until then the defaults below
# (measured on the two-view template at 476 and 2,016 keys). With no rate at all the shot
# is split (and so measured).
MIN_SPLIT_GAIN_S = 0.2
CHUNK_KEY_EXTRA_S = 0.4e-3  # a chunk task's key's store round trip on top of its work
# a chunk task's fixed CPU: its graphs, reading its inputs' entries (476-key two-view
# clip, store format 2, in one process: 53-183 keys took 0.014 s + 1.29 ms a key; it was
# ~0.1 s with format 1, and a fixed cost above the real one made a short chunk's keys
# look free: ever fewer of them, then ever more)
CHUNK_TASK_S = 0.015
PRIME_KEY_COST = 0.05  # reading a moved key's results back, against computing it here
SPLIT_FIXED_S = 0.05  # the probe of the store, the chunk graphs, submitting
_REGION_RATE: dict[str, float] = {}
# region -> chunk_key, prime_key (CPU s a key) and delay: the wall seconds a chunk task
# spends on the way, from its submission to its start and from its end to its result
# back here (the scheduler's round trips), which its worker's CPU does not show
_SPLIT_COST: dict[str, dict[str, float]] = {}
# region -> CPU s of the nodes a split evaluates beside its chunks (chunking.side_nodes):
# this task's own chunk takes that many seconds' fewer keys
_SIDE_COST: dict[str, float] = {}
# The split's pool: this share of the keys, cut into up to POOL_PIECES pieces of
# decreasing size, which whichever chunk is done first takes next (`ResultStore.claim`).
# On a 2-core machine a key costs ~1.2-2x more while the other worker computes too, by
# how busy the machine is, so shares fixed ahead from measured rates ended up to 0.14 s
# apart on the 476-key two-view clip (its chunks take ~0.25 s); the pool's last piece
# (a thirtieth of the keys here) bounds how far apart they end.
POOL_SHARE = 0.3
MAX_POOL_SHARE = 0.9
POOL_PIECES = 4
POOL_SHOT = "shot"  # the shot's own task, as a claimant of the pool's pieces
# A task waiting for its chunks (its writers', its side task) holds its thread this long
# before it secedes. A thread freed by seceding is one the scheduler fills at once: with
# the side task queued behind the chunk on the other worker, it moved that task here
# (0.3 s of sync), and this task, its chunks done, then waited for the thread back
# (`rejoin`) while the other core sat idle. Chunks that end together are back well
# within it; a chunk re-run here after its worker was lost still runs, that much later.
HOLD_S = 1.0
MIN_OWN_WEIGHT = 0.25  # the task's own chunk keeps at least this share of a chunk task's
# The side nodes go to an idle worker as a task of their own (`run_side`) from the shot's
# start, beside its upstream, once they are known to cost at least this many CPU seconds
# (a task's round trip and graph cost ~0.01-0.02 s; a still picture's source is cheaper
# here). Until measured they are evaluated here, beside the chunk tasks.
SIDE_TASK_MIN_S = 0.05
# regions whose side nodes a side task could not leave in the store (footage read otherwise
# than it says is not stored: its node warns in every run): this process no longer sends
# them ahead, where the work would only be done twice
_SIDE_UNSTORED: set[str] = set()
_REGIONS: weakref.WeakKeyDictionary[Graph, tuple[int, chunking.Region]] = \
    weakref.WeakKeyDictionary()


class _NeedCompute(Exception):
    """A region node missed the shared store: the shot is worth splitting."""


class _RecordingStore:
    """Delegates to the shared store and remembers each node's key (chunks then read the
    region's inputs from the entries the shot's task found or wrote)."""

    def __init__(self, inner: ResultStore):
        self.inner = inner
        self.keys: dict[str, bytes] = {}

    def get(self, node: str, type_name: str, key: bytes) -> Any:
        self.keys[node] = key
        return self.inner.get(node, type_name, key)

    def put(self, node: str, type_name: str, key: bytes, *rest: Any) -> None:
        self.keys[node] = key
        self.inner.put(node, type_name, key, *rest)

    # Writers are stored as usual but not recorded: their entries hold files, not values
    # a loader reads.
    def get_written(self, *args: Any) -> Any:
        return self.inner.get_written(*args)

    def put_written(self, *args: Any) -> None:
        self.inner.put_written(*args)


class _DeferringStore(_RecordingStore):
    """A `_RecordingStore` that keeps the puts back until `flush`: a split shot's task
    stores the values after its region (the region's whole outputs, the chain after it)
    while its writers' task runs, not before it is sent; only what that task reads must
    be in the store first. The values are the engine's own, handed on unchanged."""

    def __init__(self, inner: ResultStore):
        super().__init__(inner)
        self.pending: dict[str, list[tuple[Any, ...]]] = {}

    def put(self, node: str, type_name: str, key: bytes, *rest: Any) -> None:
        self.keys[node] = key
        self.pending.setdefault(node, []).append((node, type_name, key, *rest))

    def flush(self, nodes: set[str] | None = None) -> None:
        """Store the kept puts (of `nodes` only, when given)."""
        for node in [n for n in self.pending if nodes is None or n in nodes]:
            for args in self.pending.pop(node):
                self.inner.put(*args)


class _ProbeStore:
    """Delegates to the shared store, but stops evaluation at a region node's first miss."""

    def __init__(self, inner: ResultStore, region: set[str]):
        self.inner, self.region = inner, region

    def get(self, node: str, type_name: str, key: bytes) -> Any:
        hit = self.inner.get(node, type_name, key)
        if hit is None and node in self.region:
            raise _NeedCompute(node)
        return hit

    def put(self, *args: Any) -> None:
        self.inner.put(*args)


# --- building the graph in the worker -------------------------------------------------

def apply_overrides(g: Graph, overrides: dict[str, Any]) -> None:
    """{'node.param': value}: text is coerced by the declared type, as `--set` does."""
    for ref, value in overrides.items():
        node, dot, param = ref.partition(".")
        if not dot or not node or not param:
            raise NodeGraphError(f"override {ref!r}: expected NODE.PARAM")
        g.set_param(node, param, value if isinstance(value, str) else value,
                    from_text=isinstance(value, str))


def build_graph(payload: dict[str, Any], registry: Registry | None = None) -> Graph:
    cfg = payload.get("config", {})
    reg = registry or worker_registry(cfg.get("packs", ()), cfg.get("sys_path", ()))
    doc = parse_document(payload["document"], payload.get("template", "graph"))
    g = graph_from_document(doc, payload["base_dir"], reg)
    apply_overrides(g, payload.get("overrides", {}))
    return g


def make_store(payload: dict[str, Any], g: Graph, skip_nodes: set[str] = frozenset()
               ) -> ResultStore | None:
    cfg = payload.get("config", {})
    if not cfg.get("store"):
        return None
    # Writers never reach get/put (the engine asks get_written/put_written for them, and
    # a node that writes only on request is stored like any other when it does not).
    skip = {t for t in g.registry.names() if t.startswith(chunking.LOADER_PREFIX)}
    return ResultStore(cfg["store"], skip_types=skip, skip_nodes=set(skip_nodes),
                       max_bytes=cfg.get("store_max_bytes"), files_ports=files_ports(g.registry))


def files_ports(reg: Registry) -> dict[str, list[str]]:
    """Each writer type's `files` outputs: the store keeps and places those files."""
    out = {t.name: [o.name for o in t.outputs if o.type == "files"] for t in reg.types()}
    return {name: ports for name, ports in out.items() if ports}


# --- results ------------------------------------------------------------------------

def _failures(g: Graph) -> list[dict[str, str]]:
    return [{"node": f.node, "message": f.message, "traceback": f.traceback}
            for f in g.errors.values() if f.upstream is None]


def _warnings(g: Graph) -> dict[str, list[str]]:
    """Each node's warnings (computed here or kept with its stored result)."""
    return {n: w for n in g.nodes if (w := g.warnings(n))}


def _stats(g: Graph, store: ResultStore | None) -> dict[str, dict[str, Any]]:
    stats = g.stats
    for nid, counts in (store.counts if store else {}).items():
        if nid in stats:
            stats[nid].update({f"store_{k}": v for k, v in counts.items()})
    return stats


def _written(g: Graph) -> list[str]:
    files: list[str] = []
    for nid in g.topological():
        nt = g.nodes[nid].type
        for out in nt.outputs if nt is not None else ():
            if out.type == "files":
                files += [str(p) for p in (g.value(f"{nid}.{out.name}") or [])]
    return files


def _error_result(payload: dict[str, Any], exc: BaseException, t0: float) -> dict[str, Any]:
    msg = str(exc) if isinstance(exc, NodeGraphError) else f"{type(exc).__name__}: {exc}"
    return {"shot": payload.get("shot"), "status": "failed", "seconds": time.perf_counter() - t0,
            "errors": [{"node": "", "message": msg, "traceback": traceback.format_exc()}],
            "files": [], "stats": {}}


# --- atomic per-shot outputs -----------------------------------------------------------

def _staging_dir(final: Path) -> Path:
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
    staging.chmod(0o777 & ~UMASK)  # mkdtemp makes it private; the published folder is not
    return staging


def publish(staging: Path, final: Path) -> None:
    """Swap the shot's finished folder in; the old one is kept until the new one is there."""
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.rename(final, old / "shot")
    os.rename(staging, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _relocate(files: list[str], staging: Path, final: Path) -> list[str]:
    out = []
    for f in files:
        p = Path(f)
        with contextlib.suppress(ValueError):
            p = final / p.resolve().relative_to(staging.resolve())
        out.append(str(p))
    return out


# --- the tasks --------------------------------------------------------------------------

def run_shot(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one shot into its staging folder and publish it when no node failed.

    With `payload['chunking']` and a shared store, a keyed region that misses the store and
    has enough keys is first split into chunk tasks (see `_split`)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    tl = Timeline("build")
    try:
        g = build_graph(payload)
        store = make_store(payload, g)
        final = Path(payload["out_dir"])
        staging = _staging_dir(final)
        try:
            g.out_dir = staging  # before anything runs: upstream writers write here too
            g.result_store = store
            plan = payload.get("chunking")
            late = bool(plan) and store is not None and bool(_writers_side(g))
            side = _fork_side(payload, g, store, tl) if plan and store is not None \
                and not late else None
            extra = _split(payload, g, store, plan, tl, side, late) \
                if plan and store is not None else {}
            known = extra.pop("_keys", {})  # the upstream's store keys (of a split)
            late_side = extra.pop("_late_side", None)
            if side is not None:  # its values are in the store before anything reads them
                extra.update(side.finish(tl))
                save_rates(store, side.rid)
            if extra.get("chunks"):  # the chunks' workers are idle now: share the writers
                extra.update(_fork_sinks(payload, g, store, tl,
                                         sum(extra.get("chunk_owned_keys", ())), known,
                                         late_side))
            elif late:  # not split: the side nodes only writers read still go to an idle
                late_side = _fork_side(payload, g, store, tl, late=True)  # worker, and
                if late_side is not None:  # run while this task evaluates the rest
                    tl.mark("beside_side")
                    g.evaluate(*_writers_inputs_besides(g, late_side.nodes),
                               raise_errors=False)
            if late_side is not None:
                if not late_side.finished:
                    extra.update(late_side.finish(tl))
                save_rates(store, late_side.rid)
            tl.mark("evaluate")
            t_eval, c_eval = time.perf_counter(), time.process_time()
            g.evaluate(raise_errors=False)
            t_eval, c_eval = time.perf_counter() - t_eval, time.process_time() - c_eval
            if plan and not extra.get("chunks"):  # the shot computed its region itself
                region = _region_of(g)
                if region.nodes:
                    record_region_rate(g, region, whole=True)
                    save_rates(store, _region_id(g, region))
                    _record_writers(g, store, len(chunking.region_keys(g, region)))
            errors = _failures(g)
            files = _written(g)
            tl.mark("publish")
            if not errors:
                publish(staging, final)
                files = _relocate(files, staging, final)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return {"shot": payload.get("shot"), "status": "failed" if errors else "done",
                "seconds": time.perf_counter() - t0, "errors": errors,
                "cpu_seconds": time.process_time() - cpu0,
                "files": [] if errors else files, "stats": _stats(g, store),
                "warnings": _warnings(g),
                # after a split, what follows the chunks
                "evaluate_seconds": t_eval, "evaluate_cpu_seconds": c_eval,
                "store_cpu_seconds": _store_cpu(store), "worker": os.getpid(),
                "timeline": tl.done(), **extra}
    except Exception as exc:  # a broken shot is reported, never raised into the batch
        return _error_result(payload, exc, t0)


def _store_cpu(store: ResultStore | None) -> dict[str, float]:
    return {k: round(v, 4) for k, v in sorted(store.cpu.items())} if store else {}


def _split(payload: dict[str, Any], g: Graph, store: ResultStore, plan: dict[str, Any],
           tl: Timeline | None = None, side: _SideJob | None = None, late: bool = False
           ) -> dict[str, Any]:
    """Evaluate the region's upstream here (once); when the region misses the store, run it
    as chunk tasks on idle workers and prime this graph's per-key caches with their results.
    With `side` (the side nodes sent ahead to an idle worker, `_fork_side`), that worker
    counts as idle once it is done with them, and its chunk task takes fewer keys. With
    `late` (only writers read the side nodes, `_writers_side`), they are sent
    after the chunk tasks, to queue behind one on its worker: the chunks then start at
    once and split the keys evenly, and the side task runs while this task evaluates
    what follows the region (its job is in the result as `_late_side`).

    Returns what to add to the shot's result ({} when the shot is not split)."""
    tl = tl or Timeline()
    tl.mark("upstream")
    t_start, c_start = time.perf_counter(), time.process_time()
    region = _region_of(g)
    if not region.nodes:
        return {}
    links = chunking.external_links(g, region)
    recorder = _evaluate_upstream(g, store, links)
    if recorder is None:
        return {}
    tl.mark("idle_threads")
    client = _worker_client()
    idle = _idle_workers(client) if client is not None else None
    if idle is not None and side is not None:
        idle = side.freed(idle)  # its worker takes a chunk task once done with the side
    n_keys = len(chunking.region_keys(g, region))
    n_chunks = _chunk_count(idle, plan, n_keys)
    if n_chunks < 2:
        return {}
    rid = _region_id(g, region)
    load_rates(store, rid)
    late = late and _side_task_due(rid)
    away = side.remaining() if side is not None else \
        (_late_away(rid, n_keys, n_chunks) if late else None)
    saving = _split_saving(rid, n_keys, n_chunks, away)
    min_gain = float(plan.get("min_gain", 0.0))
    if saving is not None and min_gain > 0 and saving < min_gain:
        return {"split": f"not worth it: a split would save ~{saving:.2f} CPU s "
                         f"(less than {min_gain:g})"}
    tl.mark("probe")
    if not _misses(g, store, region):
        return {}
    tl.mark("store_inputs")
    t_split, c_split = time.perf_counter(), time.process_time()
    entry = f"{payload.get('shot')}-{uuid.uuid4().hex}"
    keys = chunking.region_keys(g, region)
    n_fixed, pool = _pool(keys, region.halo, n_chunks, plan, entry)
    plans = chunking.plan_chunks(keys, n_chunks, region.halo,
                                 _own_weight(rid, n_fixed, n_chunks, away), stop=n_fixed)
    # This task computes the first chunk itself, from the values it holds, while the
    # others run as tasks: its share needs no store round trip and its thread no wait.
    payloads = _chunk_payloads(payload, g, store, recorder, region, links, plans[1:], entry,
                               pool)
    if payloads is None:
        return {}  # an input the store cannot hold faithfully: evaluate the shot whole
    rule = _pool_rule(rid, late, n_keys, n_chunks, len(plans[0]["keys"]))
    for p in payloads:
        p["pool_rule"] = rule
    tl.mark("submit")
    t_submit, c_submit = time.perf_counter(), time.process_time()
    t_submit_epoch = time.time()
    futures = _submit_chunks(client, payloads, idle or {})
    late_side = _fork_side(payload, g, store, tl, idle or {}, late=True) if late else None
    tl.mark("side")
    # what the rest of the shot needs that neither enters the region nor follows it (a
    # sync of the footage the writers read) is evaluated here while the chunk tasks run
    beside = chunking.side_nodes(g, region) if side is None and late_side is None else []
    if beside:
        g.evaluate(*beside, raise_errors=False)
    t_own, c_own = time.perf_counter(), time.process_time()
    if side is None and late_side is None:
        _SIDE_COST[rid] = c_own - c_submit
    tl.mark("own_chunk")
    own = _own_chunk(g, region, links, plans[0])
    own_taken = _take_pool(g, store, region, links, pool, own)
    tl.mark("wait_chunks")
    t_wait, c_wait, waited = time.perf_counter(), time.process_time(), time.time()
    results = [own["result"], *_gather_chunks(client, futures, payloads)]
    back = time.time()
    tl.mark("prime")
    t_prime, c_prime = time.perf_counter(), time.process_time()
    primed = _prime(g, store, results[1:], own["primed"])
    for name in [p["name"] for p in payloads] + [piece["claim"] for piece in pool]:
        store.drop_chunks(name)  # they served their one shot: keep the store lean
    t_end, c_end = time.perf_counter(), time.process_time()
    # (a chunk task queued behind the side task on its worker waited for that, not for
    # the scheduler: its way counts from the later of the two)
    since = max(t_submit_epoch, (side.ended() if side is not None else None) or 0.0)
    delay = None if futures is None else max(
        _transit(r.get("timeline"), since, waited, back) for r in results[1:])
    record_split_cost(rid, results[1:], c_end - c_prime, delay)
    if own["result"]["owned_keys"]:  # what a key cost this task here, all told (the rule's)
        _SPLIT_COST.setdefault(rid, {})["own_key"] = (c_wait - c_own) / own["result"]["owned_keys"]
    save_rates(store, rid)
    for res, ch in zip(results, plans, strict=True):  # a failed chunk task's: as planned
        res.setdefault("owned_keys", len(ch["keys"]))
    report = _split_report(results, primed, {"upstream": t_split - t_start,
                                             "store_inputs": t_submit - t_split,
                                             "side": t_own - t_submit,
                                             "own_chunk": t_wait - t_own,
                                             "wait_chunks": t_prime - t_wait,
                                             "prime": t_end - t_prime},
                           {"upstream": c_split - c_start, "store_inputs": c_submit - c_split,
                            "side": c_own - c_submit, "own_chunk": c_wait - c_own,
                            "wait_chunks": c_prime - c_wait, "prime": c_end - c_prime})
    # the chunk tasks' phases on the wall clock, and when this task submitted them
    return {**report, **_pool_report(pool, results, own_taken),
            "chunk_timelines": [r.get("timeline", []) for r in results[1:]],
            "pool_weighed": [r.get("pool_weighed", []) for r in results[1:]],
            "pool_rule": rule,
            "chunk_submitted": t_submit_epoch, "_keys": dict(recorder.keys),
            "_late_side": late_side}


@dataclass
class _SentWriters:
    """A writers' task sent to a worker (`_send_writers`), and what it needs back."""

    client: Any  # the worker's Dask client (None outside a worker: the task runs in turn)
    future: Any
    task: dict[str, Any]
    remote: list[str]
    local: list[str]
    wid: str
    submitted: float


def _fork_sinks(payload: dict[str, Any], g: Graph, store: ResultStore,
                tl: Timeline | None = None, n_keys: int = 0,
                known: dict[str, bytes] | None = None, side: _SideJob | None = None
                ) -> dict[str, Any]:
    """Evaluate up to the last writers; send those whose inputs the store can hold to an
    idle worker (`run_sinks`) and evaluate the others here meanwhile (see `sinks`), shared
    by their measured costs (`sinks.plan_by_cost`; `n_keys`: the clip's keys). An input
    read from a node's own entry (`known`: the store keys the upstream's evaluation used)
    or else stored for the task (footage, a writer's value); the store puts of what the
    sent writers do not read are made here after sending them, beside the writers that
    stay. The shot's evaluation then finds the sent writers' files in the store. `side`:
    the side task sent after the chunks (`_split`'s `late`), which only writers read: what
    else the writers read is evaluated first and stored while it ends, and the writers
    that do not read it are sent before it is awaited, to queue behind it on its worker
    (they start the moment it ends, not once this task has its values). Returns what to
    add to the shot's result ({} when nothing was sent, or only the side task's)."""
    tl = tl or Timeline()
    writers = sinks.sink_writers(g)
    if len(writers) < 2 and side is None:
        return {}
    tl.mark("sinks_inputs")
    t0, c0 = time.perf_counter(), time.process_time()
    recorder = _DeferringStore(store)
    recorder.keys.update(known or {})
    entry = f"{payload.get('shot')}-{uuid.uuid4().hex}-writers"
    late: dict[str, Any] = {}
    sent: _SentWriters | None = None
    try:
        try:
            g.result_store = recorder
            if side is not None:
                g.evaluate(*_writers_inputs_besides(g, side.nodes), raise_errors=False)
                recorder.flush()  # beside the side task's end, not after it
                if n_keys:  # a split shot: how long its side task may take unnoticed
                    record_after(side.rid, time.process_time() - c0, n_keys)
                if side.worker is not None and len(writers) >= 2:
                    tl.mark("sinks_submit")
                    sent = _send_writers(payload, g, store, recorder, writers, n_keys,
                                         entry, {side.worker: 1}, side.nodes)
                late = side.finish(tl)
                tl.mark("sinks_side_inputs")
            g.evaluate(*sinks.sources_of(g, writers), raise_errors=False)
        finally:
            g.result_store = store
        if sent is None:  # (sent ahead, none could go: those that need the side may now)
            tl.mark("sinks_idle_threads")
            client = _worker_client()
            idle = _idle_workers(client) if client is not None else {}
            if (client is None or idle) and len(writers) >= 2:
                tl.mark("sinks_submit")
                sent = _send_writers(payload, g, store, recorder, writers, n_keys, entry,
                                     idle)
        if sent is None:
            return late
        tl.mark("sinks_local")
        t_local, c_local = time.perf_counter(), time.process_time()
        g.evaluate(*sent.local, raise_errors=False)
        tl.mark("sinks_puts")
        c_puts = time.process_time()
        had_puts = bool(recorder.pending)
        recorder.flush()
        c_puts = time.process_time() - c_puts
    finally:
        recorder.flush()  # whatever happens, the values are stored as in any shot
    tl.mark("sinks_wait")
    t_wait, c_wait = time.perf_counter(), time.process_time()
    waited = time.time()
    try:
        result = _gather_chunks(sent.client, None if sent.future is None else [sent.future],
                                [sent.task], run=run_sinks)[0]
    finally:
        store.drop_chunks(entry)
    t_end, c_end = time.perf_counter(), time.process_time()
    # the task's wall seconds on the way (the scheduler's round trips; None: run here)
    delay = None if sent.future is None else _transit(result.get("timeline"), sent.submitted,
                                                      waited, time.time())
    _record_sink_costs(g, store.root, sent.wid, n_keys, sent.local, result,
                       c_puts if had_puts else None, delay)
    return {**late, "sinks_remote": sent.remote, "sinks_local": sent.local,
            "sinks_computed": sent.task["sinks"]["computed"],
            "sink_timeline": result.get("timeline", []), "sink_submitted": sent.submitted,
            "sink_worker": result.get("worker"),
            "sink_task_cpu_seconds": round(result.get("cpu_seconds", 0.0), 4),
            "sink_task_seconds": round(result.get("seconds", 0.0), 4),
            "sink_store_cpu_seconds": round(sum(result.get("store_cpu_seconds", {}).values()), 4),
            "sink_errors": result.get("errors", []),
            "sinks_seconds": {"evaluate": round(t_local - t0, 4),
                              "local": round(t_wait - t_local, 4),
                              "wait": round(t_end - t_wait, 4)},
            "sinks_cpu_seconds": {"evaluate": round(c_local - c0, 4),
                                  "local": round(c_wait - c_local, 4),
                                  "wait": round(c_end - c_wait, 4)},
            "sinks_deferred_puts_cpu_seconds": round(c_puts, 4)}


def _send_writers(payload: dict[str, Any], g: Graph, store: ResultStore,
                  recorder: _DeferringStore, writers: list[str], n_keys: int, entry: str,
                  idle: dict[str, int], side: list[str] = ()) -> _SentWriters | None:
    """Submit the writers that can go (`sinks.plan_by_cost`) as a writers' task to `idle`
    (run here in turn outside a worker); None when none can. `side`: nodes not evaluated
    yet (the late side task's): no writer that needs them, however far up, goes."""
    blocked = set(side)
    sources = sinks.sources_of(g, writers)
    recorder.flush({src.partition(".")[0] for src in sources})
    stored = {n for n in recorder.keys
              if n not in g.errors and n not in blocked and _stored_spec(recorder, n)}
    # the other inputs are stored for the task if it takes their writer (footage as
    # references; a value the store cannot hold keeps its writer here)
    others = {src.partition(".")[0] for src in sources} - stored - set(g.errors) - blocked
    # a writer that needs the side nodes, through whatever it reads, stays here
    stay = {w for w in writers if g.needs(w) & blocked} if blocked else set()
    wid = sinks.writers_id(g, writers)
    costs = sinks.writer_costs(store.root, wid)
    deferred = (costs or {}).get("puts", 0.0) * n_keys if recorder.pending else 0.0
    # inputs cheaper to compute there than to load (the preview's in-betweened trace)
    region = _region_of(g)
    after = set(region.nodes).union(*(g.descendants(n) for n in region.nodes))
    comp = {src: got for src, got in sinks.computed(g, sources, costs, n_keys, after).items()
            if not got[0] & blocked}
    # (a loader not measured yet counts as free: sent once, it is measured; its
    # node's own CPU is no guide: the sync's scan gives a light reference)
    inputs_s = {src: cpu for src, (_, cpu) in comp.items()}
    remote, local = sinks.plan_by_cost(g, writers, stored | others, costs, n_keys, deferred,
                                       inputs_s, stay)
    nodes = _sink_nodes(g, remote, comp)
    specs = _sink_specs(g, store, recorder, nodes, entry)
    if specs is None:  # an input the store cannot hold: only the stored ones go
        remote, local = sinks.plan_by_cost(g, writers, stored, costs, n_keys, deferred,
                                           inputs_s, stay)
        nodes = _sink_nodes(g, remote, comp)
        specs = _sink_specs(g, store, recorder, nodes, entry)
    if not remote or specs is None:
        return None
    doc, ports = sinks.sink_document(g, nodes, str(store.root), specs)
    task = {**payload, "sinks": {"document": doc, "ports": ports, "nodes": remote,
                                 "computed": [n for n in nodes if n not in remote]}}
    task.pop("chunking", None)
    client = _worker_client()
    key = f"rotograph-sinks-{payload.get('shot')}-{uuid.uuid4().hex}"
    submitted = time.time()
    future = None if client is None else client.submit(run_sinks, task, pure=False,
                                                       key=key, **_placed(idle))
    return _SentWriters(client, future, task, remote, local, wid, submitted)


def _writers_inputs_besides(g: Graph, side: list[str]) -> list[str]:
    """What the last writers read ("node.port"), less the `side` nodes' outputs: what a
    shot evaluates while its side task runs."""
    return [s for s in sinks.sources_of(g, sinks.sink_writers(g))
            if s.partition(".")[0] not in side]


def _sink_nodes(g: Graph, remote: list[str],
               comp: dict[str, tuple[set[str], float]]) -> list[str]:
    """The writers' task's nodes: the sent writers and the inputs it computes itself."""
    nodes = set(remote)
    for src in sinks.sources_of(g, remote):
        nodes |= comp.get(src, (set(), 0.0))[0]
    return g.topological(nodes)


def _sink_specs(g: Graph, store: ResultStore, recorder: _RecordingStore, nodes: list[str],
                entry: str) -> dict[str, Any] | None:
    """The loaders' specs of what the writers' task's `nodes` read from outside them: a
    node's own entry where the store holds it, else the value stored for the task under
    `entry`; None (nothing left behind) when one cannot be stored faithfully."""
    specs: dict[str, Any] = {}
    own: dict[str, Any] = {}
    inside = set(nodes)
    for src in sinks.sources_of(g, nodes):
        if src.partition(".")[0] in inside:
            continue
        spec = _stored_spec(recorder, src)
        if spec is None:
            own[src] = g.value(src)
            spec = {"entry": entry}
        specs[src] = spec
    if own and not store.put_inputs(entry, own):
        store.drop_chunks(entry)
        return None
    return specs


def _record_sink_costs(g: Graph, root: Path, wid: str, n_keys: int, local: list[str],
                       result: dict[str, Any], puts: float | None,
                       delay: float | None = None) -> None:
    """Learn the writers' costs from a split shot: the ones evaluated here from this
    graph, the sent ones and their loaders from their task's report (not from a task
    that failed), and the puts made beside them."""
    here = {n: g.stats[n]["cpu_seconds"] for n in local
            if g.stats.get(n, {}).get("evals") and n not in g.errors}
    there, loaders, fixed = {}, {}, None
    if result.get("status") == "done" and not result.get("errors"):
        there = dict(result.get("writer_cpu_seconds", {}))
        loaders = dict(result.get("loader_cpu_seconds", {}))
        fixed = result.get("cpu_seconds", 0.0) - sum(there.values()) - sum(loaders.values()) \
            - sum(result.get("computed_cpu_seconds", {}).values())
    sinks.record_costs(root, wid, n_keys, {**there, **here}, loaders,
                       fixed if there else None, puts, delay if there else None)


def _record_writers(g: Graph, store: ResultStore | None, n_keys: int) -> None:
    """Learn the writers' costs from a shot that ran whole (what the next split shares)."""
    writers = sinks.sink_writers(g)
    if store is None or len(writers) < 2:
        return
    cpu = {n: g.stats[n]["cpu_seconds"] for n in writers
           if g.stats.get(n, {}).get("evals") and n not in g.errors}
    sinks.record_costs(store.root, sinks.writers_id(g, writers), n_keys, cpu)


def run_sinks(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate a shot's writers alone from their stored inputs (`payload['sinks']`), into
    a folder of their own; the store keeps their files for the shot's task."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    tl = Timeline("build")
    try:
        spec = payload["sinks"]
        cfg = payload.get("config", {})
        reg = chunking.chunk_registry(
            worker_registry(cfg.get("packs", ()), cfg.get("sys_path", ())), set(),
            set(spec["ports"]))
        g = graph_from_document(spec["document"], payload["base_dir"], reg)
        computed = spec.get("computed", [])  # evaluated here, never read from the store
        store = _evaluate_beside(payload, g, "writers", tl, skip=set(computed))
        stats = g.stats

        def cpu(n: str) -> float:
            return stats.get(n, {}).get("cpu_seconds", 0.0)

        loaders = {g.nodes[n].params["source"]: cpu(n) for n in g.nodes
                   if g.nodes[n].type_name.startswith(chunking.LOADER_PREFIX)}
        return {"shot": payload.get("shot"), "status": "done", "nodes": spec["nodes"],
                # what each part cost here: the shot's task shares the next writers by it
                "writer_cpu_seconds": {n: cpu(n) for n in spec["nodes"]},
                "loader_cpu_seconds": loaders,
                "computed_cpu_seconds": {n: cpu(n) for n in computed},
                **_beside_result(g, store, t0, cpu0, tl)}
    except Exception as exc:  # the shot's task computes whatever did not come back
        return _error_result(payload, exc, t0)


class _SideJob:
    """The side nodes (`chunking.side_nodes`: the footage's sync on the two-view template)
    sent to an idle worker at the shot's start (`run_side`), beside the upstream and the
    task's own chunk; the store then holds their values (footage as references) and
    files, which this task's evaluation reads. Outside a worker the task ran them in
    turn, before anything else (counted apart, as chunk tasks are)."""

    def __init__(self, rid: str, nodes: list[str], client: Any, future: Any,
                 worker: str | None, result: dict[str, Any] | None,
                 task: dict[str, Any] | None = None):
        self.rid, self.nodes, self.client, self.future = rid, nodes, client, future
        self.worker, self.result = worker, result
        self._task = task  # outside a worker, sent late: run in turn when awaited
        self.submitted, self._cpu0 = time.time(), time.thread_time()
        self._finished = False

    def remaining(self) -> float:
        """CPU seconds its worker is still estimated busy with it: the region's measured
        side cost less the CPU this task's thread spent since (on a busy machine both slow
        alike, where the wall clock would say it is done); 0 once done or not measured.
        Run in turn here, it counts from its end, as if it had run beside this task."""
        if self.future is not None and self.future.done():
            return 0.0
        return max(0.0, _SIDE_COST.get(self.rid, 0.0) - (time.thread_time() - self._cpu0))

    def ended(self) -> float | None:
        """When (epoch seconds) its task ended, once it has; None before, or unknown."""
        if self.result is None and self.future is not None and self.future.done():
            self._gather()
        timeline = (self.result or {}).get("timeline")
        return timeline[-1][2] if timeline else None

    def freed(self, idle: dict[str, int]) -> dict[str, int]:
        """`idle` with this job's worker counted idle: its thread is free for a chunk task
        once it is done with the side nodes (queued there behind them)."""
        if self.worker is None or self.worker in idle:
            return idle
        return {**idle, self.worker: 1}

    def _gather(self) -> None:
        if self.future is None and self._task is not None:
            self.result = run_side(self._task)
            return
        try:
            self.result = _gather_chunks(self.client, [self.future], [])[0]
        except Exception as exc:  # its worker lost: this task evaluates the side nodes
            self.result = {"status": "failed", "errors": [
                {"node": "", "message": f"{type(exc).__name__}: {exc}"}]}

    @property
    def finished(self) -> bool:
        """Whether `finish` was called (its values are then in the store)."""
        return self._finished

    def finish(self, tl: Timeline) -> dict[str, Any]:
        """Wait for it (seceding, as for chunks) and learn its cost; what the shot's result
        says of it."""
        self._finished = True
        tl.mark("side_wait")
        t_wait = time.perf_counter()
        if self.result is None:
            self._gather()
        res = self.result or {}
        if res.get("status") == "done" and not res.get("errors"):
            _SIDE_COST[self.rid] = float(res.get("cpu_seconds", 0.0))
            if set(res.get("stored", [])) != set(self.nodes):
                _SIDE_UNSTORED.add(self.rid)
        return {"side_remote": self.nodes, "side_worker": res.get("worker"),
                "side_stored": res.get("stored", []),
                "side_task_cpu_seconds": round(res.get("cpu_seconds", 0.0), 4),
                "side_task_seconds": round(res.get("seconds", 0.0), 4),
                "side_wait_seconds": round(time.perf_counter() - t_wait, 4),
                "side_timeline": res.get("timeline", []), "side_submitted": self.submitted,
                "side_errors": res.get("errors", [])}


def _region_of(g: Graph) -> chunking.Region:
    """`chunking.find_region(g)`, found once per version of the graph (a split shot asks
    for it five times: one pass over the graph each)."""
    got = _REGIONS.get(g)
    if got is None or got[0] != g.version:
        got = _REGIONS[g] = (g.version, chunking.find_region(g))
    return got[1]


def _writers_side(g: Graph) -> list[str]:
    """The side nodes (`chunking.side_nodes`) that only writers read (the two-view sync,
    which only the preview reads): nothing between the region and the writers waits for
    them, so a split sends them after its chunks. [] when there are none."""
    region = _region_of(g)
    if not region.nodes:
        return []
    side = chunking.side_nodes(g, region)
    if not side:
        return []
    inside, writers = set(side), set(sinks.sink_writers(g))
    readers = [n for n in g.nodes if n not in inside and n not in writers]
    early = g.needs(*readers) & inside if readers else set()
    return [n for n in side if n not in early]


def _side_task_due(rid: str) -> bool:
    """Whether `_fork_side` sends this region's side nodes as a task of their own (the
    region's rates measured them, dear enough, their values storable)."""
    return _SIDE_COST.get(rid, 0.0) >= SIDE_TASK_MIN_S and rid not in _SIDE_UNSTORED


def _fork_side(payload: dict[str, Any], g: Graph, store: ResultStore, tl: Timeline,
               idle: dict[str, int] | None = None, late: bool = False) -> _SideJob | None:
    """Send the side nodes to an idle worker as a task of their own, from the shot's start,
    when they need nothing the region's upstream computes (so nothing is computed twice)
    and are known to cost enough (`SIDE_TASK_MIN_S`, from this region's rates); None
    otherwise (a split then evaluates them here, beside its chunk tasks). `idle`: the
    workers to send it to (a split's chunk workers: it queues behind a chunk there);
    `late`: only the side nodes no node but a writer reads go (`_writers_side`; this task
    evaluates the others, a video source the chain after the region reads its rate from)."""
    region = _region_of(g)
    if not region.nodes:
        return None
    side = chunking.side_nodes(g, region)
    if not side or not g.needs(*side) <= set(side):
        return None
    if late:
        side = _writers_side(g)
    rid = _region_id(g, region)
    load_rates(store, rid)
    if not _side_task_due(rid):
        return None  # not measured (a split measures it here) or cheaper than a task
    client = _worker_client()
    if idle is None:
        idle = _idle_workers(client) if client is not None else {}
    if client is not None and not idle:
        return None
    tl.mark("side_submit")
    task = {**payload, "side": side}
    task.pop("chunking", None)
    if client is None:  # outside a worker: in turn, here (sent late: when awaited)
        return _SideJob(rid, side, None, None, None, None if late else run_side(task),
                        task if late else None)
    worker = max(sorted(idle), key=lambda a: idle[a])  # one worker: the chunk queues there
    future = client.submit(run_side, task, pure=False,
                           key=f"rotograph-side-{payload.get('shot')}-{uuid.uuid4().hex}",
                           **_placed({worker: idle[worker]}))
    return _SideJob(rid, side, client, future, worker, None)


def run_side(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate a shot's side nodes (`payload['side']`) into a folder of their own; the
    store keeps their values and files for the shot's task (a node whose values the store
    cannot hold is simply evaluated there again)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    tl = Timeline("build")
    try:
        g = build_graph(payload)
        store = _evaluate_beside(payload, g, "side nodes", tl, payload["side"])
        counts = store.counts
        stored = [n for n in payload["side"]
                  if counts.get(n, {}).get("puts") or counts.get(n, {}).get("hits")]
        return {"shot": payload.get("shot"), "status": "done", "nodes": payload["side"],
                "stored": stored, **_beside_result(g, store, t0, cpu0, tl)}
    except Exception as exc:  # the shot's task computes whatever did not come back
        return _error_result(payload, exc, t0)


def _evaluate_beside(payload: dict[str, Any], g: Graph, what: str, tl: Timeline,
                     targets: list[str] | None = None, skip: set[str] = frozenset()
                     ) -> ResultStore:
    """Evaluate part of a shot on another worker (its writers, its side nodes) into a
    scratch folder: the shared store keeps the values and files for the shot's task
    (`skip`: nodes neither read from it nor stored)."""
    store = make_store(payload, g, skip_nodes=skip)
    if store is None:
        raise NodeGraphError(f"a shot's {what} elsewhere need the shared result store")
    folder = Path(tempfile.mkdtemp(prefix=".beside-"))
    try:
        g.out_dir, g.result_store = folder, store
        tl.mark("evaluate")
        g.evaluate(*(targets or ()), raise_errors=False)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return store


def _beside_result(g: Graph, store: ResultStore, t0: float, cpu0: float, tl: Timeline
                   ) -> dict[str, Any]:
    """What a task beside the shot's reports: its times, store CPU, timeline, errors."""
    return {"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - cpu0,
            "worker": os.getpid(), "store_cpu_seconds": _store_cpu(store),
            "timeline": tl.done(),
            "errors": [{"node": f.node, "message": f.message} for f in g.errors.values()
                       if f.upstream is None]}


def _region_id(g: Graph, region: chunking.Region) -> str:
    spec = [[g.nodes[n].type_name, g.nodes[n].params] for n in region.nodes]
    return hashlib.blake2b(json.dumps(spec, sort_keys=True, default=str).encode(),
                           digest_size=16).hexdigest()


def _own_weight(rid: str, n_keys: int, n_chunks: int, away: float | None = None) -> float:
    """How many times a chunk task's keys this task computes itself: so that its chunk
    and each chunk task take about as long, from this worker's measured rates (the
    default weight until it has measured this region). `away`: the side nodes run as a
    task of their own on a chunk task's worker, which starts its chunk that many seconds
    later (None: they are evaluated here, beside the chunk tasks)."""
    rate = _REGION_RATE.get(rid)
    if rate is None or rate <= 0:
        return OWN_CHUNK_WEIGHT
    cost = _SPLIT_COST.get(rid, {})
    chunk_key = cost.get("chunk_key", rate + CHUNK_KEY_EXTRA_S)
    delay = cost.get("delay", 0.0)  # the chunk task's wall seconds on the way
    # evaluated here beside the chunk tasks, or (negative) ahead of one chunk task there
    side = _SIDE_COST.get(rid, 0.0) if away is None else -away
    # rate * own_keys + side == chunk_key * task_keys + CHUNK_TASK_S + delay,
    # own + (n - 1) tasks = keys
    task_keys = (rate * n_keys + side - CHUNK_TASK_S - delay) / \
        (chunk_key + rate * (n_chunks - 1))
    if task_keys <= 0:
        return MAX_OWN_WEIGHT
    floor = MIN_OWN_WEIGHT if side > 0 else 1.0
    return min(MAX_OWN_WEIGHT, max(floor, (n_keys - (n_chunks - 1) * task_keys) / task_keys))


def _split_saving(rid: str, n_keys: int, n_chunks: int, away: float | None = None
                  ) -> float | None:
    """CPU seconds a split into `n_chunks` would take off this shot's critical path
    (negative: it would lengthen it); None when the region was not measured here yet.
    `away` as for `_own_weight`: the side nodes then run beside this task split or not,
    and delay one chunk task by that much."""
    rate = _REGION_RATE.get(rid)
    if rate is None:
        return None
    cost = _SPLIT_COST.get(rid, {})
    chunk_key = cost.get("chunk_key", rate + CHUNK_KEY_EXTRA_S)
    prime_key = cost.get("prime_key", PRIME_KEY_COST * rate)
    weight = _own_weight(rid, n_keys, n_chunks, away)
    share = n_keys / (weight + n_chunks - 1)  # a chunk task's keys
    # the side nodes: serial in a whole shot, beside the chunks in a split; or a task of
    # their own either way, ahead of one chunk task
    side = _SIDE_COST.get(rid, 0.0) if away is None else 0.0
    own = rate * weight * share + side
    task = chunk_key * share + CHUNK_TASK_S + cost.get("delay", 0.0) + (away or 0.0)
    return rate * n_keys + side - max(own, task) - prime_key * share * (n_chunks - 1) \
        - SPLIT_FIXED_S


def _rates_file(store: ResultStore, rid: str) -> Path:
    return store.root / "rates" / f"{rid}.json"


def load_rates(store: ResultStore | None, rid: str) -> None:
    """Take a region's rates another worker (or an earlier batch) measured and kept with
    the store, when this process has none: the farm learns a region once."""
    if store is None or rid in _REGION_RATE:
        return
    try:
        got = json.loads(_rates_file(store, rid).read_text(encoding="utf-8"))
        rates = {k: float(got[k]) for k in ("rate", "chunk_key", "prime_key", "delay", "side",
                                            "put_key", "after_key", "own_key") if k in got}
    except (OSError, ValueError, TypeError, AttributeError):
        return
    if not all(0.0 <= v < 1e3 for v in rates.values()) or "rate" not in rates:
        return  # not finite or not sensible: measure again
    _REGION_RATE[rid] = rates.pop("rate")
    if "side" in rates:
        _SIDE_COST.setdefault(rid, rates.pop("side"))
    if "chunk_key" in rates and "prime_key" in rates:
        _SPLIT_COST.setdefault(rid, rates)


def save_rates(store: ResultStore | None, rid: str) -> None:
    """Keep this process's rates of a region with the store (atomic; best effort)."""
    if store is None or rid not in _REGION_RATE:
        return
    side = {"side": _SIDE_COST[rid]} if rid in _SIDE_COST else {}
    replace_best_effort(_rates_file(store, rid), json.dumps(
        {"rate": _REGION_RATE[rid], **_SPLIT_COST.get(rid, {}), **side}))


def record_split_cost(rid: str, chunk_results: list[dict[str, Any]], prime_cpu: float,
                      delay: float | None = None) -> None:
    """Remember what the moved keys cost: a chunk task's CPU per key (less its fixed
    cost) and reading the results back, per moved key; and a chunk task's `delay` on the
    way (`_transit`; None: not measured, the chunks ran here in turn)."""
    # a chunk whose nodes failed stopped early: its CPU says nothing of what its keys
    # cost, and taken as their cost it made the next split hand it ever more keys
    done = [r for r in chunk_results if r.get("status") == "done" and r.get("keys_computed")
            and not r.get("errors")]
    keys = sum(max(r["keys_computed"].values()) for r in done)
    if not keys:
        return
    cpu = sum(r.get("cpu_seconds", 0.0) - CHUNK_TASK_S for r in done)
    kept = {k: v for k, v in _SPLIT_COST.get(rid, {}).items() if k in ("after_key", "own_key")}
    puts = [(e[3], r.get("owned_keys", 0)) for r in done for e in r.get("timeline") or ()
            if e[0] == "put"]
    stored = sum(n for _, n in puts)
    _SPLIT_COST[rid] = {**kept, "chunk_key": max(cpu / keys, 0.0), "prime_key": prime_cpu / keys,
                        **({} if delay is None else {"delay": delay}),
                        **({"put_key": sum(c for c, _ in puts) / stored} if stored else {})}


def record_after(rid: str, cpu: float, n_keys: int) -> None:
    """Remember the CPU seconds a split shot's task of `n_keys` keys spent, its chunks
    primed, before it needed the side task sent after them (the chain after the region),
    a key (it grows with the clip; the side task, a sync's scan, does not): what that
    side task may take on its worker without delaying the shot (`_late_away`)."""
    _SPLIT_COST.setdefault(rid, {})["after_key"] = max(0.0, cpu) / max(1, n_keys)


def _late_away(rid: str, n_keys: int, n_chunks: int) -> float:
    """Seconds a side task sent after the chunks (`_split`'s `late`) keeps its chunk
    task's worker busy beyond this task's own work once the chunks are back (priming them,
    the chain after the region): that worker's chunk task should end that much before
    this task's chunk. 0 until a split measured the chain after the region."""
    cost = _SPLIT_COST.get(rid, {})
    if "after_key" not in cost:
        return 0.0
    after = cost["after_key"] * n_keys
    prime = cost.get("prime_key", 0.0) * n_keys / max(1, n_chunks)
    return max(0.0, _SIDE_COST.get(rid, 0.0) - after - prime - cost.get("delay", 0.0))


def _pool_rule(rid: str, late: bool, n_keys: int, n_chunks: int, own_keys: int
               ) -> dict[str, float] | None:
    """What a chunk task weighs before it takes a piece of the pool (`_pool_weighing`), from
    this worker's rates: this task's CPU seconds a key in its own chunk (`own_key`, as the last
    split measured it, all told) and when it starts its
    own chunk of `own_keys` keys (`own_start`, epoch seconds; `own_cpu`, its CPU seconds);
    a chunk task's CPU seconds to store a key (`put_key`); the way back (`delay`, wall
    seconds) and what a late side task keeps its worker busy beyond this task's work
    after the chunks (`away`, `_late_away`). None until the region was split once (a
    chunk task then takes every piece but the last)."""
    rate, cost = _REGION_RATE.get(rid), _SPLIT_COST.get(rid, {})
    if not rate or "put_key" not in cost:
        return None
    own_key = cost.get("own_key", rate)  # its own chunk's CPU a key in the last split
    return {"own_key": own_key, "own_start": time.time(), "own_cpu": own_key * own_keys,
            "put_key": cost["put_key"], "delay": cost.get("delay", 0.0),
            "away": _late_away(rid, n_keys, n_chunks) if late else 0.0}


def _pool_weighing(rule: dict[str, float], rest: list[dict[str, Any]], owned: int,
                   key_cpu: float, stretch: float, now: float, shot_until: float = 0.0
                   ) -> tuple[float, float]:
    """(the chunk's way back with the first of the pool's pieces not yet taken, the work the
    pieces left would keep the shot's task busy), wall seconds (`rest`: that piece and those
    after it): taking it gets the shot done sooner than leaving them all to the shot's task
    while the first is less. It owns `owned` keys so far, at `key_cpu` CPU seconds a key,
    and its wall clock runs `stretch` times its CPU (the machine's other load, which slows
    both tasks alike). Taken, the piece delays the chunk's way back (its keys' work and
    puts, the way, a late side task's excess); left, the shot's task computes it with the
    rest after its own chunk: worth it while that would keep the shot's task busier than the
    chunk's way back. The shot's task is busy until the later of its own chunk's end and
    `shot_until` (the pieces it took, `_busy_until`)."""
    k = len(rest[0]["keys"])
    # the shot's clock is another machine's on a farm: never more than its whole chunk
    own = rule["own_cpu"] * stretch
    shot_busy = max(min(own, max(0.0, rule["own_start"] + own - now)), shot_until - now)
    left = shot_busy + sum(len(p["keys"]) for p in rest) * rule["own_key"] * stretch
    back = (k * key_cpu + rule["put_key"] * (owned + k) + rule["away"]) * stretch \
        + rule["delay"]
    return back, left


def _transit(timeline: list[list[Any]] | None, submitted: float, waited: float,
             back: float) -> float:
    """Wall seconds a chunk task spent on the way (epoch times): from its submission to its
    first phase, and from the later of its last phase's end and this task's start of
    waiting to its result being back here. 0 without its timeline."""
    if not timeline:
        return 0.0
    return max(0.0, timeline[0][1] - submitted) + max(0.0, back - max(timeline[-1][2], waited))


def record_region_rate(g: Graph, region: chunking.Region, rid: str | None = None,
                       whole: bool = False) -> None:
    """Remember the region's CPU seconds per key from `g`'s stats (a graph that computed
    the region's keys itself: the task's own chunk, or a whole shot: its node seconds
    also hold the region's reports, which a split does not move, so a chunk's rate is
    kept when there is one)."""
    rid = rid or _region_id(g, region)
    if whole and rid not in _SIDE_COST:  # what a split would evaluate beside its chunks
        stats = g.stats
        _SIDE_COST[rid] = sum(stats.get(n, {}).get("cpu_seconds", 0.0)
                              for n in chunking.side_nodes(g, region))
    if whole and rid in _REGION_RATE:
        return
    stats = g.stats
    per = [stats[n] for n in region.nodes if n in stats]
    keys = max((s.get("keys", 0) for s in per), default=0)
    if keys:
        _REGION_RATE[rid] = sum(s.get("cpu_seconds", 0.0) for s in per) / keys


def _region_on(full: Graph, region: chunking.Region, values: dict[str, Any],
               plan: dict[str, list[int]]) -> Graph:
    """The region alone, evaluated on `plan`'s slice in this process: its outside inputs
    are `values` (source "node.port" -> value; the keyed roots are cut to the slice here)."""
    roots = {src for src, _ in region.roots}
    cut = {src: chunking.slice_keyed(v, plan["slice"]) if src in roots and isinstance(v, Keyed)
           else v for src, v in values.items()}
    doc, strip, ports = chunking.chunk_document(full, region, "", {src: {} for src in cut})
    cg = graph_from_document(doc, str(full.base_dir),
                             chunking.chunk_registry(full.registry, strip, ports, cut))
    cg.evaluate(*region.nodes, raise_errors=False)
    return cg


def _own_chunk(g: Graph, region: chunking.Region, links: list[tuple[str, str]],
               plan: dict[str, list[int]], record: bool = True) -> dict[str, Any]:
    """Evaluate the region on `plan`'s slice in this process, its inputs this graph's own
    values (no store), and prime this graph with the owned keys' results (`record`: learn
    the region's rate per key from it)."""
    from ..evaluate import KeyCache

    t0, cpu0 = time.perf_counter(), time.process_time()
    cg = _region_on(g, region, {src: g.value(src) for src in {src for src, _ in links}}, plan)
    if record:
        record_region_rate(cg, region, _region_id(g, region))
    primed, computed = {}, {}
    for nid in region.nodes:
        if nid in cg.errors:
            continue
        cache = cg.key_cache(nid)
        owned = [k for k in plan["keys"] if k in cache.entries and k in cache.sigs]
        primed[nid] = g.prime_key_cache(nid, KeyCache(
            cache.global_key, {k: cache.sigs[k] for k in owned},
            {k: cache.entries[k] for k in owned}, cache.warnings))
        computed[nid] = cg.stats[nid]["keys"]
    result = {"status": "done", "keys_computed": computed, "worker": os.getpid(),
              "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - cpu0,
              "owned_keys": len(plan["keys"]), "errors": _own_errors(cg)}
    return {"result": result, "primed": primed}


def _own_errors(g: Graph) -> list[dict[str, str]]:
    """The failures of `g`'s nodes that are their own (not a failed upstream's)."""
    return [{"node": f.node, "message": f.message} for f in g.errors.values()
            if f.upstream is None]


def _take_pool(g: Graph, store: ResultStore, region: chunking.Region,
               links: list[tuple[str, str]], pool: list[dict[str, Any]],
               own: dict[str, Any]) -> list[int]:
    """Compute here, after this task's own chunk, each piece of the pool no chunk task took
    first (`ResultStore.claim`), folding it into `own`; the pieces' indices taken."""
    taken = []
    res = own["result"]
    for j, piece in enumerate(pool):
        if not store.claim(piece["claim"], POOL_SHOT):
            continue
        more = _own_chunk(g, region, links, piece, record=False)
        taken.append(j)
        _fold(res, more["result"])
        for nid, n in more["primed"].items():
            own["primed"][nid] = own["primed"].get(nid, 0) + n
    return taken


def _fold(res: dict[str, Any], more: dict[str, Any]) -> None:
    """Add the piece `more` computed in the same task to its result `res`."""
    for nid, n in more["keys_computed"].items():
        res["keys_computed"][nid] = res["keys_computed"].get(nid, 0) + n
    for k in ("seconds", "cpu_seconds", "owned_keys"):
        res[k] += more[k]
    res["errors"] += more["errors"]


def _evaluate_upstream(g: Graph, store: ResultStore, links: list[tuple[str, str]]
                       ) -> _RecordingStore | None:
    """Evaluate what enters the region, recording each node's store key; None when one of
    those sources failed (the shot then runs whole and reports it)."""
    recorder = _recorded_evaluate(g, store, sorted({src for src, _ in links}))
    if any(src.partition(".")[0] in g.errors for src, _ in links):
        return None
    return recorder


def _recorded_evaluate(g: Graph, store: ResultStore, targets: list[str]) -> _RecordingStore:
    """Evaluate `targets` ("node.port") recording each node's store key."""
    recorder = _RecordingStore(store)
    g.result_store = recorder
    try:
        g.evaluate(*targets, raise_errors=False)
    finally:
        g.result_store = store
    return recorder


def _stored_spec(recorder: _RecordingStore, src: str, keys: list[int] | None = None
                 ) -> dict[str, Any] | None:
    """A loader's spec reading `src` ("node.port", or a node) from its node's own entry
    in the store (cut to `keys` when given); None when the store does not hold it."""
    s_node, _, s_port = src.partition(".")
    key = recorder.keys.get(s_node)
    if key is None or not recorder.inner.has(key):
        return None
    return {"node_key": key.hex(), "port": s_port, "keys": keys}


def _chunk_count(idle: dict[str, int] | None, plan: dict[str, Any], n_keys: int) -> int:
    """How many chunks: at most the plan's, one per idle thread (`idle`, None outside a
    worker: the plan's) plus this task's own, and never fewer than `min_keys` keys per
    chunk."""
    n_idle = sum(idle.values()) if idle is not None else int(plan.get("chunks", 2)) - 1
    return min(int(plan.get("chunks", 2)), 1 + n_idle,
               n_keys // max(1, int(plan.get("min_keys", 1))))


def _pool(keys: list[int], halo: int, n_chunks: int, plan: dict[str, Any], entry: str
          ) -> tuple[int, list[dict[str, Any]]]:
    """(how many keys the chunks own from the start, the pool's pieces: the rest of the
    keys, each piece with the name it is claimed by). The plan's `pool` (share of the
    keys, POOL_SHARE by default; 0: none) and `min_keys` (the smallest piece) size it."""
    share = min(MAX_POOL_SHARE, max(0.0, float(plan.get("pool", POOL_SHARE))))
    min_keys = max(1, int(plan.get("min_keys", 1)))
    n_pool = int(len(keys) * share)
    pieces = min(POOL_PIECES, n_pool // min_keys)
    if pieces < 1 or len(keys) - n_pool < n_chunks * min_keys:
        return len(keys), []
    start = len(keys) - n_pool
    return start, [{**p, "claim": f"{entry}-pool{j}"}
                   for j, p in enumerate(chunking.plan_pool(keys, start, halo, pieces))]


def _pool_report(pool: list[dict[str, Any]], results: list[dict[str, Any]],
                 own_taken: list[int]) -> dict[str, Any]:
    """The pool's pieces (their keys) and which chunk took each (0: this task's own; None:
    no one, the shot's evaluation computed them)."""
    who: list[int | None] = [None] * len(pool)
    for j in own_taken:
        who[j] = 0
    for i, res in enumerate(results[1:], start=1):
        for j in res.get("pool_taken", ()):
            if 0 <= j < len(pool):
                who[j] = i
    return {"pool_keys": [len(p["keys"]) for p in pool], "pool_taken": who}


def _chunk_payloads(payload: dict[str, Any], g: Graph, store: ResultStore,
                    recorder: _RecordingStore, region: chunking.Region,
                    links: list[tuple[str, str]], plans: list[dict[str, list[int]]],
                    entry: str, pool: list[dict[str, Any]]) -> list[dict[str, Any]] | None:
    """One payload per chunk plan, its inputs named in the store: a source already stored is
    read from its own entry, any other value is stored for the chunk (keyed ones cut to
    its slice and the `pool`'s, whose pieces it may take). None (and nothing left behind)
    when a value cannot be stored faithfully."""
    roots = {src for src, _ in region.roots}
    sources = sorted({src for src, _ in links})
    pooled = {k for piece in pool for k in piece["slice"]}
    payloads: list[dict[str, Any]] = []
    for i, ch in enumerate(plans, start=1):
        name = f"{entry}-{i}"
        specs, own = {}, {}
        for src in sources:
            spec = _stored_spec(recorder, src, ch["slice"] if src in roots else None)
            if spec is not None:
                specs[src] = spec  # a piece the chunk takes reads its own keys from it
                continue
            cut = sorted(pooled.union(ch["slice"])) if src in roots else None
            value = g.value(src)
            cuttable = cut is not None and isinstance(value, Keyed)
            own[src] = chunking.slice_keyed(value, cut) if cuttable else value
            specs[src] = {"entry": name}
        if own and not store.put_inputs(name, own):
            for p in [*payloads, {"name": name}]:
                store.drop_chunks(p["name"])
            return None
        payloads.append({**payload, "keys": ch["keys"], "slice": ch["slice"], "inputs": specs,
                         "name": name, "pool": list(pool)})
    return payloads


def _prime(g: Graph, store: ResultStore, results: list[dict[str, Any]],
           primed: dict[str, int]) -> dict[str, int]:
    """Hand the chunks' stored per-key results to this graph; keys primed per node (added
    to `primed`, those already primed)."""
    primed = dict(primed)
    for res in results:
        got = store.get_chunk(res["chunk"]) if res.get("chunk") else None
        for nid, info in (got[0]["nodes"].items() if got else ()):
            if nid in g.nodes:
                primed[nid] = primed.get(nid, 0) + chunking.prime_keys(g, nid, info,
                                                                       got[1][nid])
    return primed


def _split_report(results: list[dict[str, Any]], primed: dict[str, int],
                  seconds: dict[str, float], cpu: dict[str, float]) -> dict[str, Any]:
    """What the shot's result says about its split (the shot's own costs in `seconds`).
    `results[0]` is the chunk this task computed: its CPU time is within the shot's
    `cpu_seconds`; the other chunks' is in `chunk_task_cpu_seconds`."""
    computed: dict[str, int] = {}
    for res in results:
        for nid, n in res.get("keys_computed", {}).items():
            computed[nid] = computed.get(nid, 0) + n
    return {"chunks": len(results), "primed_keys": primed, "chunk_keys_computed": computed,
            "chunk_workers": sorted({r["worker"] for r in results if r.get("worker")}),
            "chunk_seconds": [round(r.get("seconds", 0.0), 4) for r in results],
            "chunk_cpu_seconds": [round(r.get("cpu_seconds", 0.0), 4) for r in results],
            "chunk_owned_keys": [r.get("owned_keys", 0) for r in results],
            "chunk_task_cpu_seconds": round(sum(r.get("cpu_seconds", 0.0)
                                                for r in results[1:]), 4),
            "split_seconds": {k: round(v, 4) for k, v in seconds.items()},
            "split_cpu_seconds": {k: round(v, 4) for k, v in cpu.items()},
            "chunk_store_cpu_seconds": [round(sum(r.get("store_cpu_seconds", {}).values()), 4)
                                        for r in results],
            "chunk_errors": [e for r in results for e in r.get("errors", [])]}


def _misses(g: Graph, store: ResultStore, region: chunking.Region) -> bool:
    """Whether some region node misses the shared store (stops at the first miss)."""
    g.result_store = _ProbeStore(store, set(region.nodes))
    try:
        g.evaluate(*region.nodes, raise_errors=False)
    except _NeedCompute:
        return True
    finally:
        g.result_store = store
    return False


def _worker_client() -> Any:
    """The Dask client of the worker running this task, or None outside a worker."""
    try:
        from distributed import get_client, get_worker

        get_worker()
        return get_client()
    except (ImportError, ValueError):
        return None


def _idle_workers(client: Any) -> dict[str, int]:
    """Worker address -> its threads with nothing to do now: only those make a split worth
    it (on a busy cluster the other shots already use every core). This task's thread is
    counted busy even where the scheduler no longer counts it: once a task has seceded
    to wait (for its chunks), the scheduler takes it for a long-running task that leaves
    its thread free, and would place the next task there, behind this one."""
    try:
        from distributed import get_worker

        worker = get_worker()
        own, this = worker.address, worker.get_current_task()
        processing = client.processing()
        idle = {}
        for addr, n in client.nthreads().items():
            busy = set(processing.get(addr, ()))
            if addr == own:
                busy.add(this)
            if n > len(busy):
                idle[addr] = n - len(busy)
        return idle
    except Exception:
        return {}


def _submit_chunks(client: Any, payloads: list[dict[str, Any]], idle: dict[str, int]
                   ) -> list[Any] | None:
    """The chunks as Dask tasks on the idle workers (None outside a worker:
    `_gather_chunks` runs them)."""
    if client is None:
        return None
    return [client.submit(run_chunk, p, pure=False, key=f"rotograph-chunk{i}-{p['name']}",
                          **_placed(idle)) for i, p in enumerate(payloads)]


def _placed(idle: dict[str, int]) -> dict[str, Any]:
    """Submit options that send a task to the idle workers: left to itself the scheduler
    may queue it behind the submitting task on that task's own worker (see
    `_idle_workers`), where it runs only once that task waits: in turn, not beside it.
    Loose, so a task whose worker is lost still runs elsewhere."""
    return {"workers": sorted(idle), "allow_other_workers": True} if idle else {}


def _gather_chunks(client: Any, futures: list[Any] | None, payloads: list[dict[str, Any]],
                   run: Any = None) -> list[dict[str, Any]]:
    """Chunk results (or `run`'s); outside a worker they run here in turn. On a worker
    this task first waits holding its thread, up to HOLD_S; then it secedes (a task the
    scheduler gave its own worker, or re-ran there after losing its worker, then runs on
    its thread)."""
    if futures is None:
        return [(run or run_chunk)(p) for p in payloads]
    from distributed import rejoin, secede, wait

    with contextlib.suppress(TimeoutError):
        wait(futures, timeout=HOLD_S)
    if all(f.done() for f in futures):
        return client.gather(futures)
    secede()
    try:
        return client.gather(futures)
    finally:
        rejoin()


def run_chunk(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the region alone on one slice of keys, from its stored inputs, then each
    piece of the split's pool (`payload['pool']`) that the shot's task or another chunk
    task has not taken first; store the owned keys' per-key results. Returns a small plain
    dict (the chunk's store name)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    tl = Timeline("build")
    try:
        full = build_graph(payload)
        region = chunking.find_region(full)
        store = make_store(payload, full, skip_nodes=set(region.nodes))
        if store is None:
            raise NodeGraphError("chunks need the shared result store")
        tl.mark("evaluate")
        work = _chunk_work(payload, store, full, region)
        tl.mark("put")
        # Per run (not by content): the shot's task deletes it once primed.
        name = f"{payload['name']}.out-{chunking.chunk_name(work.parts)[:16]}"
        ok = _put_chunk(store, name, work.parts, work.outs)
        return {"shot": payload.get("shot"), "status": "done", "chunk": name, "nodes": ok,
                "store_cpu_seconds": _store_cpu(store), "timeline": tl.done(),
                "keys_computed": work.keys, "seconds": time.perf_counter() - t0,
                "cpu_seconds": time.process_time() - cpu0,  # < seconds: it waited for a core
                "worker": os.getpid(), "owned_keys": work.owned, "pool_taken": work.taken,
                "pool_weighed": work.weighed,
                "errors": work.errors}
    except Exception as exc:  # the shot's task recomputes whatever a chunk could not give
        return _error_result(payload, exc, t0)


@dataclass
class _ChunkWork:
    """What a chunk task computed: per node its keys' signatures and hashes (`parts`),
    values (`outs`) and keys evaluated (`keys`, halos included); its nodes' own failures;
    the keys it owns and the pool's pieces it took."""
    parts: dict[str, Any] = field(default_factory=dict)
    outs: dict[str, dict[int, Any]] = field(default_factory=dict)
    keys: dict[str, int] = field(default_factory=dict)
    errors: list[dict[str, str]] = field(default_factory=list)
    owned: int = 0
    taken: list[int] = field(default_factory=list)
    weighed: list[list[float]] = field(default_factory=list)  # [piece, way back, left]

    def add(self, g: Graph, region: chunking.Region, owned: list[int]) -> None:
        """Collect the `owned` keys the region graph `g` evaluated."""
        self.owned += len(owned)
        self.errors += _own_errors(g)
        for nid in region.nodes:
            if nid in g.errors:
                continue
            info, got = chunking.extract_keys(g, nid, owned)
            self.keys[nid] = self.keys.get(nid, 0) + g.stats[nid]["keys"]
            if nid not in self.parts:
                self.parts[nid], self.outs[nid] = info, got
            elif self.parts[nid]["gkey"] == info["gkey"]:  # else the shot's task recomputes
                part = self.parts[nid]
                part["sigs"].update(info["sigs"])
                part["hashes"].update(info["hashes"])
                part["warnings"] += [w for w in info["warnings"] if w not in part["warnings"]]
                self.outs[nid].update(got)


def _chunk_work(payload: dict[str, Any], store: ResultStore, full: Graph,
                region: chunking.Region) -> _ChunkWork:
    """A chunk task's own keys, then each piece of the pool it takes, in turn, while
    `_pool_weighing` says so (`payload['pool_rule']`; without it, every piece but the
    last): a chunk task's keys still have to be stored and sent back, which the shot's
    task can spend computing the pieces left. A piece's inputs are read when it is taken
    (a source's own entry: its keys only)."""
    rule = payload.get("pool_rule")
    pool = payload.get("pool", [])
    pool = pool if rule else pool[:-1]
    plan: dict[str, Any] | None = {"keys": payload["keys"], "slice": payload["slice"]}
    work, j, cpu0, t0 = _ChunkWork(), 0, time.process_time(), time.time()
    shot_until = 0.0  # when the shot's task is done with the pieces it took (epoch)
    while plan is not None:
        values = {src: chunking.read_input(store, src, {**spec, "keys": plan["slice"]}
                                           if spec.get("keys") is not None else spec)
                  for src, spec in payload["inputs"].items()}
        work.add(_region_on(full, region, values, plan), region, plan["keys"])
        plan = None
        cpu, now = time.process_time() - cpu0, time.time()
        stretch = min(4.0, max(1.0, (now - t0) / cpu)) if cpu > 0 else 1.0
        while j < len(pool) and plan is None:
            other = store.claim_of(pool[j]["claim"]) if rule else None
            if other is not None and other[0] != payload["name"]:
                # taken: the shot's task (or another chunk) computes it from then on
                shot_until = max(shot_until, _busy_until(rule, pool[j], other[1], stretch, now))
                j += 1
                continue
            if rule and other is None:  # (its own claim of a run before: taken again)
                back, left = _pool_weighing(rule, pool[j:], work.owned,
                                            cpu / max(1, work.owned), stretch, now, shot_until)
                work.weighed.append([j, round(back, 4), round(left, 4)])
                if back >= left:
                    break
            if store.claim(pool[j]["claim"], payload["name"]):
                plan = pool[j]
                work.taken.append(j)
            j += 1
    return work


def _busy_until(rule: dict[str, float], piece: dict[str, Any], since: float, stretch: float,
                now: float) -> float:
    """When (epoch seconds) whoever took `piece` at `since` is estimated done with it, at
    the shot's rate a key (a claim's time is its file's: clamped to the piece's length, as
    another machine's clock may be off)."""
    length = len(piece["keys"]) * rule["own_key"] * stretch
    return now + min(length, max(0.0, since + length - now))


def _put_chunk(store: ResultStore, name: str, parts: dict[str, Any],
               values: dict[str, Any]) -> list[str]:
    """Store the nodes whose per-key values come back faithfully; returns their ids."""
    from .value_codec import Uncodable, decode, encode

    good = dict(values)
    while good:
        try:
            encoded = encode(good)
        except Uncodable:  # find the node that cannot be stored and leave it out
            good = {n: v for n, v in good.items() if _codable(v)}
            continue
        bad = _unfaithful(decode(*encoded), parts)
        if not bad:
            store.put_chunk(name, {"nodes": {n: parts[n] for n in good}}, None, encoded)
            break
        good = {n: v for n, v in good.items() if n not in bad}
    return list(good)


def _codable(value: Any) -> bool:
    from .value_codec import Uncodable, encode

    try:
        encode(value)
        return True
    except Uncodable:
        return False


def _unfaithful(back: dict[str, Any], parts: dict[str, Any]) -> set[str]:
    """Nodes whose decoded per-key outputs do not hash as the engine hashed them."""
    from ..hashing import Unhashable, value_hash

    bad = set()
    for nid, outs in back.items():
        try:
            if not all(value_hash(outs[int(k)][port]) == bytes.fromhex(h)
                       for k, hashes in parts[nid]["hashes"].items()
                       for port, h in hashes.items()):
                bad.add(nid)
        except (Unhashable, KeyError, TypeError, ValueError):
            bad.add(nid)
    return bad
