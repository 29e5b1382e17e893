"""Upgrades of graph documents saved before this pack changed a node type.

Each is registered with `Registry.add_upgrade` (docs/design.md, "Changing a node type"):
a pure function document -> document that copies what it changes, skips anything
malformed (the loader reports that, with its place) and finds nothing to do in a
document it already upgraded.
"""

from __future__ import annotations

import copy
from typing import Any

SOLVE, CONSTRAINED = "rotoscope.solve", "rotoscope.constrained_solve"
# rotoscope.solve's params for its former constrained refinement, now the constrained
# solve's own (same names, same meaning).
_SOLVE_REFINE_PARAMS = ("temporal", "loss_px")
_CONSTRAINED_INPUTS = ("trace", "rig")  # moved off the analytic solve onto the refinement
NODE_SPACING = 240.0  # editor units between the analytic solve and its refinement


def _nodes(doc: dict[str, Any]) -> dict[str, Any] | None:
    nodes = doc.get("nodes")
    return nodes if isinstance(nodes, dict) else None


def _links(doc: dict[str, Any]) -> list[Any]:
    links = doc.get("links")
    return links if isinstance(links, list) else []


def _free_id(nodes: dict[str, Any], base: str) -> str:
    nid, n = base, 2
    while nid in nodes:
        nid, n = f"{base}{n}", n + 1
    return nid


def _ref(lk: Any, end: int) -> tuple[str, str] | None:
    """(node, port) of one end of a well-formed link, else None."""
    if not (isinstance(lk, list) and len(lk) == 2 and isinstance(lk[end], str)):
        return None
    node, _, port = lk[end].rpartition(".")
    return (node, port) if node else None


def split_constrained_solve(doc: dict[str, Any]) -> dict[str, Any]:
    """`rotoscope.solve` with method "constrained" -> the analytic `rotoscope.solve` feeding
    a `rotoscope.constrained_solve`, the one door to the constrained solver.

    The refinement gets the old node's `temporal` and `loss_px` (its other params at their
    defaults, which are what the old method used), the trace and rig links, a link from
    the solve's skeleton source, and takes over every downstream link of `poses` and
    `report`. Every `rotoscope.solve` loses the params it no longer has."""
    nodes = _nodes(doc)
    if nodes is None or not any(isinstance(s, dict) and s.get("type") == SOLVE
                                and isinstance(s.get("params"), dict)
                                and any(k in s["params"] for k in ("method",
                                                                   *_SOLVE_REFINE_PARAMS))
                                for s in nodes.values()):
        return doc
    doc = copy.deepcopy(doc)
    nodes = doc["nodes"]
    links = _links(doc)
    for nid, spec in list(nodes.items()):
        if not (isinstance(spec, dict) and spec.get("type") == SOLVE
                and isinstance(spec.get("params"), dict)):
            continue
        params = spec["params"]
        method = params.pop("method", "analytic")
        refine = {k: params.pop(k) for k in _SOLVE_REFINE_PARAMS if k in params}
        if method != "constrained":  # its trace and rig inputs fed only the refinement
            links[:] = [lk for lk in links if _ref(lk, 1) not in
                        {(nid, port) for port in _CONSTRAINED_INPUTS}]
            continue
        cid = _free_id(nodes, f"{nid}_constrained")
        pos = spec.get("pos", [0, 0])
        if isinstance(pos, list) and len(pos) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in pos):
            pos = [pos[0] + NODE_SPACING, pos[1]]
        nodes[cid] = {"type": CONSTRAINED, "params": refine, "pos": pos}
        _rewire(links, nid, cid)
    return doc


def _rewire(links: list[Any], nid: str, cid: str) -> None:
    """Links of the old solve node `nid` as the split needs them (in place)."""
    added = [[f"{nid}.poses", f"{cid}.poses"]]
    for lk in links:
        src, dst = _ref(lk, 0), _ref(lk, 1)
        if src is None or dst is None:
            continue
        if dst[0] == nid and dst[1] in _CONSTRAINED_INPUTS:
            lk[1] = f"{cid}.{dst[1]}"
        elif dst == (nid, "skeleton"):
            added.append([lk[0], f"{cid}.skeleton"])
        elif src[0] == nid and src[1] in ("poses", "report"):
            lk[0] = f"{cid}.{src[1]}"
    links.extend(added)


TRACE, OLD_TRACE_PARAM, TRACE_PARAM = "rotoscope.stick_trace", "json", "trace"


def rename_trace_param(doc: dict[str, Any]) -> dict[str, Any]:
    """`rotoscope.stick_trace`'s inline trace param was named `json`; it is `trace`."""
    nodes = _nodes(doc)
    if nodes is None or not any(isinstance(s, dict) and s.get("type") == TRACE
                                and isinstance(s.get("params"), dict)
                                and OLD_TRACE_PARAM in s["params"] for s in nodes.values()):
        return doc
    doc = copy.deepcopy(doc)
    for spec in doc["nodes"].values():
        if (isinstance(spec, dict) and spec.get("type") == TRACE
                and isinstance(spec.get("params"), dict) and OLD_TRACE_PARAM in spec["params"]):
            params = spec["params"]
            value = params.pop(OLD_TRACE_PARAM)
            params.setdefault(TRACE_PARAM, value)
    return doc


UPGRADES = (("split_constrained_solve", split_constrained_solve),
            ("rename_trace_param", rename_trace_param))


def install(registry: Any) -> None:
    for name, upgrade in UPGRADES:
        registry.add_upgrade(name, upgrade)
