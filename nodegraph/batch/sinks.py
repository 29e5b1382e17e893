"""A split shot's last writers shared with the idle worker.

After a split the chunk tasks' workers are idle while the shot's task evaluates the rest
of the graph, most of it one chain (footholds, interpolation, timing, ...) that ends in
several writers side by side (BVH, glTF, the preview). Writers whose every input is a
value the shared store holds faithfully can be evaluated on an idle worker from those
stored values (loader nodes, as a chunk's inputs are), and their files kept with their
outputs in the store (`put_written`); the shot's task meanwhile evaluates the writers
that cannot go (an input the store cannot hold: an open video), then evaluates the graph
as usual and the engine places the remote writers' files from the store, checked
against its own keys (a writer that missed is simply computed here). The files are the
same bytes: the same node code on the same values."""

from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path
from typing import Any

from ..fileio import replace_best_effort
from ..graph import Graph
from . import chunking

# A writers' task's own CPU beside its writers and loaders (its graph, the round trip)
# until one was measured (two-view template: ~0.01-0.02 s)
TASK_FIXED_S = 0.015
MAX_PLANNED = 10  # writers shared by trying every subset up to this many (else by inputs)


def sink_writers(g: Graph) -> list[str]:
    """Writers nothing reads from (in topological order): the graph's last work items."""
    out = []
    for nid in g.topological():
        node = g.nodes[nid]
        nt = node.type
        if nt is None or node.mute or node.bypass or g.dag.out_degree(nid):
            continue
        if nt.writes(node.params):  # as the engine asks it: params hold every default
            out.append(nid)
    return out


def sources_of(g: Graph, nodes: list[str]) -> list[str]:
    """Every "node.port" that feeds one of `nodes`."""
    return sorted({src for nid in nodes for src in g.inputs_of(nid).values()})


def plan_remote(g: Graph, sinks: list[str], stored: set[str],
                stay: set[str] = frozenset()) -> tuple[list[str], list[str]]:
    """(writers to evaluate on an idle worker, writers to evaluate here): a writer can go
    when every node it reads from is in `stored` (its output entry is in the store) and
    it is not in `stay`. One always stays here, so this task computes while it waits:
    the one with the most inputs (the preview reads footage, trace and rig besides the
    clip)."""
    able = _able(g, sinks, stored, stay)
    if len(able) == len(sinks) and able:
        able.remove(max(able, key=lambda s: len(g.inputs_of(s))))
    local = [s for s in sinks if s not in able]
    return able, local


def sink_document(g: Graph, nodes: list[str], store: str, specs: dict[str, Any]
                  ) -> tuple[dict[str, Any], list[str]]:
    """(document of `nodes` alone, their inputs given by loader nodes reading the store
    as `specs[source]` says; the loaders' port types)."""
    region = chunking.Region(tuple(nodes), (), 0)
    doc, _, ports = chunking.chunk_document(g, region, store, specs)
    return doc, sorted(ports)


def _able(g: Graph, sinks: list[str], stored: set[str], stay: set[str] = frozenset()
          ) -> list[str]:
    return [s for s in sinks if s not in stay
            and all(src.partition(".")[0] in stored for src in g.inputs_of(s).values())]


def plan_by_cost(g: Graph, sinks: list[str], stored: set[str], costs: dict[str, Any] | None,
                 n_keys: int, here_s: float = 0.0, inputs_s: dict[str, float] | None = None,
                 stay: set[str] = frozenset()) -> tuple[list[str], list[str]]:
    """(remote, local) as `plan_remote`, but shared by the writers' measured costs
    (`costs`, from `writer_costs`: CPU s per key of each writer and of each loader a
    remote one needs, and the writers' task's fixed CPU) so that the two sides end
    together: the fewest seconds for the longer of this task's writers plus `here_s`
    (other work it does meanwhile: the deferred store puts) and the writers' task.
    `inputs_s`: CPU s of an input the task would compute rather than load (`computed`).
    One writer always stays here, and those in `stay`. Without a cost for every writer:
    `plan_remote`."""
    per = (costs or {}).get("writers", {})
    able = _able(g, sinks, stored, stay)
    if not able or any(s not in per for s in sinks) or len(sinks) > MAX_PLANNED:
        return plan_remote(g, sinks, stored, stay)
    loaders = {src: n_keys * v for src, v in costs.get("loaders", {}).items()}  # type: ignore[union-attr]
    loaders.update(inputs_s or {})
    # its fixed CPU and its wall seconds on the way (the scheduler's round trips)
    fixed = float(costs.get("fixed", TASK_FIXED_S)) + float(costs.get("delay", 0.0))  # type: ignore[union-attr]
    best: tuple[float, int, list[str]] | None = None
    for n in range(1, len(able) + 1):
        for remote in itertools.combinations(able, n):
            if len(remote) == len(sinks):
                continue
            there = fixed + n_keys * sum(per[s] for s in remote) + sum(
                loaders.get(src, 0.0) for src in sources_of(g, list(remote)))
            here = here_s + n_keys * sum(per[s] for s in sinks if s not in remote)
            cand = (max(here, there), n, list(remote))
            if best is None or cand[:2] < best[:2]:
                best = cand
    if best is None:
        return [], list(sinks)
    return best[2], [s for s in sinks if s not in best[2]]


def computed(g: Graph, sources: list[str], costs: dict[str, Any] | None, n_keys: int,
             after: set[str]) -> dict[str, tuple[set[str], float]]:
    """src -> (the nodes a writers' task evaluates itself rather than load `src`, their CPU
    s): the nodes src's node needs (`Graph.needs`), when none follows the region (`after`)
    or writes files, this shot computed every one (so their CPU is known) and together
    they cost less than loading `src` did (its loader's measured CPU; decoding a long
    in-betweened trace costs more than reading the trace file and in-betweening again)."""
    loaders = (costs or {}).get("loaders", {})
    stats = g.stats
    out = {}
    for src in sources:
        if src not in loaders:
            continue  # not measured: loaded (and so measured)
        need = g.needs(src.partition(".")[0])
        nodes = [g.nodes[n] for n in need]
        if need & after or any(n.type is None or n.type.writes(n.params) for n in nodes) \
                or not all(stats.get(n, {}).get("evals") for n in need):
            continue
        cpu = sum(stats[n].get("cpu_seconds", 0.0) for n in need)
        if cpu < loaders[src] * n_keys:
            out[src] = (need, cpu)
    return out


# --- the writers' measured costs, kept with the store beside the region's rates -------

_COSTS: dict[str, dict[str, Any]] = {}  # writers_id -> costs (this process's latest)


def writers_id(g: Graph, sinks: list[str]) -> str:
    """The writers' identity for their costs: their ids, types and params (not the
    clip: costs are kept per key)."""
    spec = [[n, g.nodes[n].type_name, g.nodes[n].params] for n in sinks]
    return hashlib.blake2b(json.dumps(spec, sort_keys=True, default=str).encode(),
                           digest_size=16).hexdigest()


def _costs_file(root: Path, wid: str) -> Path:
    return root / "rates" / f"writers-{wid}.json"


def writer_costs(root: Path, wid: str) -> dict[str, Any] | None:
    """The costs of these writers the store keeps (the latest any worker measured, or an
    earlier batch: a small file, read each time, so a worker does not share by its own
    old figures after another one learnt better), else this process's; None when none
    were measured or they are not sane."""
    try:
        got = json.loads(_costs_file(root, wid).read_text(encoding="utf-8"))
        costs = {"writers": {str(k): float(v) for k, v in got["writers"].items()},
                 "loaders": {str(k): float(v) for k, v in got.get("loaders", {}).items()},
                 "fixed": float(got.get("fixed", TASK_FIXED_S)),
                 "delay": float(got.get("delay", 0.0)), "puts": float(got.get("puts", 0.0))}
    except (OSError, ValueError, TypeError, AttributeError, KeyError):
        return _COSTS.get(wid)
    values = [*costs["writers"].values(), *costs["loaders"].values(), costs["fixed"],
              costs["delay"], costs["puts"]]
    if not all(0.0 <= v < 1e3 for v in values):
        return _COSTS.get(wid)
    _COSTS[wid] = costs
    return costs


def record_costs(root: Path | None, wid: str, n_keys: int, writers: dict[str, float],
                 loaders: dict[str, float] | None = None, fixed: float | None = None,
                 puts: float | None = None, delay: float | None = None) -> None:
    """Keep what these writers (and a writers' task's loaders, its fixed CPU and wall
    seconds on the way, the store puts a split defers beside them) cost in this shot,
    per key of its clip (the fixed parts as they are); the parts not measured here keep
    their last figures. Saved with the store (atomic, best effort)."""
    if n_keys <= 0:
        return
    old = (writer_costs(root, wid) if root is not None else _COSTS.get(wid)) or {}
    costs = {"writers": {**old.get("writers", {}),
                         **{n: s / n_keys for n, s in writers.items()}},
             "loaders": {**old.get("loaders", {}),
                         **{n: s / n_keys for n, s in (loaders or {}).items()}},
             "fixed": old.get("fixed", TASK_FIXED_S) if fixed is None else max(0.0, fixed),
             "delay": old.get("delay", 0.0) if delay is None else max(0.0, delay),
             "puts": old.get("puts", 0.0) if puts is None else puts / n_keys}
    _COSTS[wid] = costs
    if root is None:
        return
    replace_best_effort(_costs_file(root, wid), json.dumps(costs))
