"""What a Dask worker runs: plain JSON-able payloads in, small JSON-able results out.

A payload carries the graph *document* as JSON text, the shot's overrides, folders and
the pack config; node types come from the worker's own registry. Nothing here is
pickled but these plain dicts (Dask's own transport of them)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from ..document import graph_from_document, parse_document
from ..errors import NodeGraphError
from ..graph import Graph
from ..registry import Registry
from . import chunking
from .packs import worker_registry
from .store import _UMASK as UMASK
from .store import ResultStore


class _NeedCompute(Exception):
    """A region node missed the shared store: the shot is worth splitting."""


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


def file_writing_types(reg: Registry) -> set[str]:
    """Types with a `files` output: their job is a side effect, so never served from cache."""
    return {t.name for t in reg.types() if any(o.type == "files" for o in t.outputs)}


def make_store(payload: dict[str, Any], g: Graph, skip_nodes: set[str] = frozenset()
               ) -> ResultStore | None:
    root = payload.get("config", {}).get("store")
    if not root:
        return None
    skip = file_writing_types(g.registry) | {t for t in g.registry.names()
                                              if t.startswith(chunking.SLICE_PREFIX)}
    return ResultStore(root, skip_types=skip, skip_nodes=set(skip_nodes))


# --- results ------------------------------------------------------------------------

def _failures(g: Graph) -> list[dict[str, str]]:
    return [{"node": f.node, "message": f.message, "traceback": f.traceback}
            for f in g.errors.values() if f.upstream is None]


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

def _evaluate_shot(payload: dict[str, Any], g: Graph, store: ResultStore | None,
                   t0: float, extra: dict[str, Any]) -> dict[str, Any]:
    final = Path(payload["out_dir"])
    staging = _staging_dir(final)
    try:
        g.out_dir = staging
        g.result_store = store
        g.evaluate(raise_errors=False)
        errors = _failures(g)
        files = _written(g)
        if not errors:
            publish(staging, final)
            files = _relocate(files, staging, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return {"shot": payload.get("shot"), "status": "failed" if errors else "done",
            "seconds": time.perf_counter() - t0, "errors": errors,
            "files": [] if errors else files, "stats": _stats(g, store),
            "worker": os.getpid(), **extra}


def run_shot(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one shot; with `payload['chunking']`, first decide whether to split it.

    Returns {"status": "split", "chunks": [...]} when the region's keyed solve missed the
    shared store and has enough keys; the runner then submits chunk tasks and run_final."""
    t0 = time.perf_counter()
    try:
        g = build_graph(payload)
        store = make_store(payload, g)
        plan = payload.get("chunking")
        if plan and store is not None:
            chunks = _plan_split(g, store, plan)
            if chunks:
                return {"shot": payload.get("shot"), "status": "split", "chunks": chunks,
                        "seconds": time.perf_counter() - t0, "worker": os.getpid()}
        return _evaluate_shot(payload, g, store, t0, {})
    except Exception as exc:  # a broken shot is reported, never raised into the batch
        return _error_result(payload, exc, t0)


def _plan_split(g: Graph, store: ResultStore, plan: dict[str, Any]) -> list[dict[str, Any]]:
    region = chunking.find_region(g)
    if not region.nodes:
        return []
    g.result_store = store
    g.evaluate(*region.sources, raise_errors=False)
    if any(s.partition(".")[0] in g.errors for s in region.sources):
        return []
    keys = chunking.region_keys(g, region)
    n_chunks = min(int(plan.get("chunks", 2)), len(keys) // max(1, int(plan.get("min_keys", 1))))
    if n_chunks < 2:
        return []
    g.result_store = _ProbeStore(store, set(region.nodes))
    try:
        g.evaluate(*region.nodes, raise_errors=False)
    except _NeedCompute:
        return chunking.plan_chunks(keys, n_chunks, region.halo)
    finally:
        g.result_store = store
    return []  # every region node is already in the store


def run_chunk(payload: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the region on one slice of keys; store the owned keys' per-key results."""
    t0 = time.perf_counter()
    try:
        full = build_graph(payload)
        region = chunking.find_region(full)
        doc, strip, ports = chunking.chunk_document(full, region, payload["slice"])
        reg = chunking.chunk_registry(full.registry, strip, ports)
        g = graph_from_document(doc, payload["base_dir"], reg)
        store = make_store(payload, g, skip_nodes=set(region.nodes))
        g.result_store = store
        g.evaluate(*region.nodes, raise_errors=False)
        parts, values, keys = {}, {}, {}
        for nid in region.nodes:
            if nid in g.errors:
                continue
            info, outs = chunking.extract_keys(g, nid, payload["keys"])
            parts[nid], values[nid] = info, outs
            keys[nid] = g.stats[nid]["keys"]
        name = chunking.chunk_name(parts)
        ok = _put_chunk(store, name, parts, values) if store is not None else []
        return {"shot": payload.get("shot"), "status": "done", "chunk": name, "nodes": ok,
                "keys_computed": keys, "seconds": time.perf_counter() - t0,
                "worker": os.getpid()}
    except Exception as exc:  # the final task recomputes whatever a chunk could not give
        return _error_result(payload, exc, t0)


def _put_chunk(store: ResultStore, name: str, parts: dict[str, Any],
               values: dict[str, Any]) -> list[str]:
    """Store what can be encoded (node by node); returns the stored node ids."""
    from .codec import Uncodable, encode

    good = []
    for nid in parts:
        try:
            encode(values[nid])
            good.append(nid)
        except Uncodable:
            continue
    store.put_chunk(name, {"nodes": {n: parts[n] for n in good}},
                    {n: values[n] for n in good})
    return good


def run_final(payload: dict[str, Any], *chunk_results: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the whole shot with the engine's per-key cache primed from the chunks."""
    t0 = time.perf_counter()
    try:
        g = build_graph(payload)
        store = make_store(payload, g)
        primed: dict[str, int] = {}
        for res in chunk_results:
            got = store.get_chunk(res["chunk"]) if store and res.get("chunk") else None
            if got is None:
                continue
            body, values = got
            for nid, info in body["nodes"].items():
                if nid in g.nodes:
                    n = chunking.prime_keys(g, nid, info, values[nid])
                    primed[nid] = primed.get(nid, 0) + n
        chunk_keys: dict[str, int] = {}
        for res in chunk_results:
            for nid, n in res.get("keys_computed", {}).items():
                chunk_keys[nid] = chunk_keys.get(nid, 0) + n
        extra = {"chunks": len(chunk_results), "primed_keys": primed,
                 "chunk_keys_computed": chunk_keys,
                 "chunk_workers": sorted({r.get("worker") for r in chunk_results
                                          if r.get("worker")}),
                 "chunk_errors": [e for r in chunk_results for e in r.get("errors", [])]}
        return _evaluate_shot(payload, g, store, t0, extra)
    except Exception as exc:
        return _error_result(payload, exc, t0)
