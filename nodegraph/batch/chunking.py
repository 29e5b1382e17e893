"""Split a shot's keyed nodes across workers.

The *region* is the set of keyed nodes (LOCAL or window(n); not those whose params key
them over the whole clip) whose inputs all come from
outside and upstream of the region or from region nodes' keyed outputs: it runs key by
key up to the first GLOBAL node. The shot's task evaluates the region's upstream once and
stores, per chunk, the region's outside inputs (keyed ones cut to the chunk's slice of
keys plus a halo of sum-of-radii neighbours for window nodes). A chunk task evaluates the
region alone on that slice, its inputs given by loader nodes (never re-running the
upstream: a decoder, a scan of a whole input), and stores each owned key's outputs with the
engine's own per-key signatures. The shot's task primes the engine's per-key cache with
them; the engine's own signature checks decide what it reuses, so a chunk that does not
match (different params, inputs, meta) is simply recomputed."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from typing import Any

from ..declare import GLOBAL, NodeType, Output, Param
from ..graph import Graph
from ..keyed import Keyed
from ..registry import Registry

LOADER_PREFIX = "batch.chunk_input."
LOADER_NODE = "__batch_input_"


@dataclass(frozen=True)
class Region:
    nodes: tuple[str, ...]  # in topological order
    roots: tuple[tuple[str, str], ...]  # (source "node.port", region "node.input") links
    halo: int  # neighbours a chunk needs on each side (sum of window radii)

    @property
    def sources(self) -> list[str]:
        return sorted({src for src, _ in self.roots})


def find_region(g: Graph) -> Region:
    """The chunkable keyed nodes of a loaded graph (empty when there are none)."""
    region: list[str] = []
    tainted: set[str] = set()  # region nodes and everything downstream of one
    roots: list[tuple[str, str]] = []
    for nid in g.topological():
        node_roots = _region_roots(g, nid, region, tainted)
        if node_roots is not None:
            region.append(nid)
            roots += node_roots
            tainted.add(nid)
            tainted |= g.descendants(nid)
    halo = sum(g.nodes[n].type.keying.radius for n in region)  # type: ignore[union-attr]
    return Region(tuple(region), tuple(roots), halo)


def _region_roots(g: Graph, nid: str, region: list[str], tainted: set[str]
                  ) -> list[tuple[str, str]] | None:
    """The root links of `nid` if it may join the region, else None."""
    node = g.nodes[nid]
    nt = node.type
    if nt is None or not nt.is_keyed or node.bypass or node.mute:
        return None
    if nt.keying_for is not None and \
            nt.keying_for(node.params).kind == "global":  # params hold every default
        return None  # a whole-clip solve: a chunk of keys would solve another problem
    linked = g.inputs_of(nid)
    roots, keyed_links = [], 0
    for inp in nt.inputs:
        src = linked.get(inp.name)
        if src is None:
            continue
        s_node, _, s_port = src.partition(".")
        s_type = g.nodes[s_node].type
        s_out = s_type.output(s_port) if s_type is not None else None
        if inp.keyed and s_node in region and s_out is not None and s_out.keyed:
            keyed_links += 1
        elif s_node in tainted:
            return None  # needs a whole-sequence value computed after part of the region
        elif inp.keyed:
            roots.append((src, f"{nid}.{inp.name}"))
            keyed_links += 1
    return roots if keyed_links else None


def region_keys(g: Graph, region: Region) -> list[int]:
    """Every key the region's evaluated sources carry."""
    keys: set[int] = set()
    for src in region.sources:
        value = g.value(src)
        if isinstance(value, Keyed) or isinstance(value, dict):
            keys |= {int(k) for k in value}
    return sorted(keys)


def plan_chunks(keys: list[int], n_chunks: int, halo: int, first_weight: float = 1.0,
                stop: int | None = None) -> list[dict[str, list[int]]]:
    """Contiguous runs of `keys[:stop]` (all of them by default): each chunk owns `keys`
    and evaluates `slice` (with halo, from every key). The first chunk gets
    `first_weight` times the others' share of the keys."""
    n = len(keys) if stop is None else stop
    n_chunks = max(1, min(n_chunks, n))
    total = first_weight + n_chunks - 1
    bounds = [0] + [round((first_weight + i) / total * n) for i in range(n_chunks)]
    out = []
    for a, b in zip(bounds, bounds[1:], strict=False):
        if a == b:
            continue
        out.append({"keys": keys[a:b], "slice": keys[max(0, a - halo): b + halo]})
    return out


def plan_pool(keys: list[int], start: int, halo: int, pieces: int
              ) -> list[dict[str, list[int]]]:
    """`keys[start:]` as up to `pieces` contiguous pieces of decreasing size (4:3:2:1 for
    four), each with its halo as `plan_chunks` gives it: a split's pool, whose pieces
    whichever chunk is done first takes next (so a chunk whose keys cost more than
    planned takes fewer of them), the large pieces first and the last ones small, so the
    chunks end within a small piece of each other."""
    rest = len(keys) - start
    pieces = max(0, min(pieces, rest))
    total = pieces * (pieces + 1) // 2
    out, a, acc = [], start, 0
    for i in range(pieces):
        acc += pieces - i
        b = start + round(acc / total * rest)
        if b > a:
            out.append({"keys": keys[a:b], "slice": keys[max(0, a - halo): b + halo]})
        a = b
    return out


def side_nodes(g: Graph, region: Region) -> list[str]:
    """The nodes a split shot evaluates beside its chunks: neither in the region nor after
    it, nor needed for what enters it (the two-view template's sync, which only the
    preview and interpolation after the region read: in-betweening that interpolates does
    not read the footage, NodeType.reads)."""
    inside = set(region.nodes)
    after = set(inside)
    for nid in region.nodes:
        after |= g.descendants(nid)
    before = g.needs(*region.nodes)
    return [n for n in g.topological() if n not in after and n not in before]


# --- the chunk graph -----------------------------------------------------------------

def external_links(g: Graph, region: Region) -> list[tuple[str, str]]:
    """Every (source "node.port", region "node.input") link that enters the region."""
    inside = set(region.nodes)
    out = []
    for nid in region.nodes:
        for inp, src in sorted(g.inputs_of(nid).items()):
            if src.partition(".")[0] not in inside:
                out.append((src, f"{nid}.{inp}"))
    return out


def slice_keyed(value: Keyed, keys: list[int]) -> Keyed:
    """The keys of `value` in `keys`, keeping meta and the per-key hashes, so the region's
    key signatures (and its global key, built from metas) are those of the whole shot."""
    wanted = set(keys)
    return Keyed({k: value[k] for k in value if k in wanted}, value.meta,
                 {k: value.key_hash(k) for k in value if k in wanted})


def read_input(store: Any, source: str, spec: dict[str, Any]) -> Any:
    """One input of a chunk (`source`, "node.port") from the store (`store`: a
    ResultStore), as its loader's `spec` names it; RuntimeError when it is not there."""
    if "node_key" in spec:  # the source node's own entry in the store
        got = store.get_output(bytes.fromhex(spec["node_key"]), spec["port"], spec.get("keys"))
    else:  # a value the shot's task stored for its chunks
        got = store.get_input(spec["entry"], source)
    if got is None:
        raise RuntimeError(f"chunk input {source} is not in the store")
    value = got[0]
    if spec.get("keys") is not None and isinstance(value, Keyed):
        value = slice_keyed(value, spec["keys"])
    return value


def _loader_compute(ctx: Any, inputs: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    from .store import ResultStore

    return {"value": read_input(ResultStore(params["store"]), params["source"],
                                params["spec"])}


def loader_type(port_type: str) -> NodeType:
    """A node giving one stored input of the region: chunks never re-run the upstream."""
    return NodeType(LOADER_PREFIX + port_type, "batch", "An input of a chunk, from the store.",
                    outputs=(Output("value", port_type),),
                    params=(Param("store", "str", ""), Param("source", "str", ""),
                            Param("spec", "json", {})),
                    compute=_loader_compute, keying=GLOBAL)


def memory_loader_type(port_type: str, values: dict[str, Any]) -> NodeType:
    """A loader giving the value this process already holds (`values[source]`): the shot's
    own chunk reads nothing from the store."""
    def compute(ctx: Any, inputs: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
        return {"value": values[params["source"]]}

    return dataclasses.replace(loader_type(port_type), compute=compute)


def _without_finish(nt: NodeType) -> NodeType:
    """The chunk's view of a region type: keyed outputs only (finish needs every key)."""
    keyed = tuple(o for o in nt.outputs if o.keyed)
    if len(keyed) == len(nt.outputs):
        return nt
    return dataclasses.replace(nt, outputs=keyed, finish=None,
                               bypass={o: i for o, i in nt.bypass.items()
                                       if any(k.name == o for k in keyed)})


def chunk_registry(base: Registry, strip: set[str], ports: set[str],
                   values: dict[str, Any] | None = None) -> Registry:
    """The chunk graph's types; its loaders read the store, or `values` when given."""
    reg = Registry(port_types=list(base.port_types().items()))
    for t in base.types():
        reg.add(_without_finish(t) if t.name in strip else t)
    for port in sorted(ports):
        reg.add(loader_type(port) if values is None else memory_loader_type(port, values))
    return reg


def chunk_document(g: Graph, region: Region, store: str, specs: dict[str, Any]
                   ) -> tuple[dict[str, Any], set[str], set[str]]:
    """(document of the region alone, its outside inputs given by loader nodes reading the
    store as `specs[source]` says; region types whose finish is stripped; port types)."""
    doc = g.to_document()
    inside = set(region.nodes)
    nodes = {n: spec for n, spec in doc["nodes"].items() if n in inside}
    links = [[src, dst] for src, dst in doc["links"]
             if src.partition(".")[0] in inside and dst.partition(".")[0] in inside]
    loaders: dict[str, str] = {}
    ports: set[str] = set()
    for src, dst in external_links(g, region):
        if src not in loaders:
            s_node, _, s_port = src.partition(".")
            port_type = g.nodes[s_node].type.output(s_port).type  # type: ignore[union-attr]
            loaders[src] = f"{LOADER_NODE}{len(loaders)}"
            nodes[loaders[src]] = {"type": LOADER_PREFIX + port_type,
                                   "params": {"store": store, "source": src,
                                              "spec": specs[src]}}
            ports.add(port_type)
        links.append([f"{loaders[src]}.value", dst])
    strip = {g.nodes[n].type_name for n in region.nodes}
    return {**doc, "nodes": nodes, "links": links}, strip, ports


def chunk_name(parts: dict[str, Any]) -> str:
    h = hashlib.blake2b(digest_size=16)
    for nid in sorted(parts):
        p = parts[nid]
        h.update(nid.encode() + b"|" + p["gkey"].encode())
        for k in sorted(p["sigs"], key=int):
            h.update(f"{k}:{p['sigs'][k]}".encode())
    return h.hexdigest()


# --- engine per-key state, through the engine's public key-cache API ----------------

def extract_keys(g: Graph, nid: str, owned: list[int]) -> tuple[dict[str, Any], dict[int, Any]]:
    """(signatures, hashes and the node's warnings as JSON, {key: outputs}) of the owned
    keys a node computed."""
    cache = g.key_cache(nid)
    keys = [k for k in owned if k in cache.entries and k in cache.sigs]
    info = {"gkey": (cache.global_key or b"").hex(),
            "sigs": {str(k): cache.sigs[k].hex() for k in keys},
            "hashes": {str(k): {p: h.hex() for p, h in cache.entries[k][1].items()}
                       for k in keys},
            "warnings": list(cache.warnings)}
    return info, {k: cache.entries[k][0] for k in keys}


def prime_keys(g: Graph, nid: str, info: dict[str, Any], outs: dict[int, Any]) -> int:
    """Hand the engine per-key results computed elsewhere; returns how many keys."""
    from nodegraph.evaluate import KeyCache

    sigs = {int(k): bytes.fromhex(v) for k, v in info["sigs"].items()}
    entries = {int(k): (outs[int(k)], {p: bytes.fromhex(h) for p, h in hashes.items()})
               for k, hashes in info["hashes"].items()}
    warned = info.get("warnings", [])
    return g.prime_key_cache(nid, KeyCache(bytes.fromhex(info["gkey"]), sigs, entries,
                                           tuple(w for w in warned if isinstance(w, str))))
