"""Copy/paste as graph-document fragments: the nodes and the links among them."""

from __future__ import annotations

import copy
from typing import Any

from .. import commands as cmd
from ..document import FORMAT, VERSION
from ..graph import Graph, NodeInstance


def copy_fragment(g: Graph, node_ids: list[str]) -> dict[str, Any]:
    """A graph document holding `node_ids` and only the links between them."""
    doc = g.to_document()
    keep = set(node_ids)
    nodes = {nid: copy.deepcopy(spec) for nid, spec in doc["nodes"].items() if nid in keep}
    links = [[s, d] for s, d in doc["links"]
             if s.split(".", 1)[0] in keep and d.split(".", 1)[0] in keep]
    return {"format": FORMAT, "version": VERSION, "nodes": nodes, "links": links, "meta": {}}


def paste_command(g: Graph, fragment: dict[str, Any],
                  offset: tuple[float, float] = (40.0, 40.0)) -> tuple[cmd.Batch, list[str]]:
    """One undoable command adding the fragment's nodes (fresh ids) and internal links."""
    if fragment.get("format") != FORMAT:
        raise ValueError("the clipboard does not hold graph nodes")
    taken = set(g.nodes)
    rename: dict[str, str] = {}
    new_nodes: list[NodeInstance] = []
    for old_id, spec in fragment.get("nodes", {}).items():
        new_id = _fresh_id(old_id, taken)
        taken.add(new_id)
        rename[old_id] = new_id
        pos = spec.get("pos", [0, 0])
        node = g.make_node(spec["type"], new_id, spec.get("params", {}),
                           (pos[0] + offset[0], pos[1] + offset[1]))
        node.bypass = bool(spec.get("bypass", False))
        node.mute = bool(spec.get("mute", False))
        new_nodes.append(node)
    commands: list[cmd.Command] = [cmd.AddNode(n) for n in new_nodes]
    for src, dst in fragment.get("links", []):
        s_node, s_port = src.split(".", 1)
        d_node, d_port = dst.split(".", 1)
        if s_node in rename and d_node in rename:
            commands.append(cmd.Connect(f"{rename[s_node]}.{s_port}", f"{rename[d_node]}.{d_port}"))
    return cmd.Batch(commands, label="paste"), [n.id for n in new_nodes]


def _fresh_id(old: str, taken: set[str]) -> str:
    if old not in taken:
        return old
    base = old.rstrip("0123456789") or old
    n = 2
    while f"{base}{n}" in taken:
        n += 1
    return f"{base}{n}"
