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

from typing import Any

from ..graph import Graph
from . import chunking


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


def plan_remote(g: Graph, sinks: list[str], stored: set[str]) -> tuple[list[str], list[str]]:
    """(writers to evaluate on an idle worker, writers to evaluate here): a writer can go
    when every node it reads from is in `stored` (its output entry is in the store).
    One always stays here, so this task computes while it waits: the one with the most
    inputs (the preview reads footage, trace and rig besides the clip)."""
    able = [s for s in sinks
            if all(src.partition(".")[0] in stored for src in g.inputs_of(s).values())]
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
