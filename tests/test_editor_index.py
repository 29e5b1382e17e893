"""The node editor's index of a big graph after an edit: made again only when a node or a
link was added or removed; a param, a flag or a move only reads the positions again."""

from __future__ import annotations

import editor_nodes
import numpy as np

from nodegraph.editor import culling
from nodegraph.graph import Graph


def chain(n: int) -> Graph:
    g = Graph(editor_nodes.registry())
    g.add_node("test.value", "v", {"value": 1.0}, pos=(0.0, 0.0))
    for k in range(1, n):
        g.add_node("test.add", f"a{k}", {"offset": 1.0}, pos=(260.0 * k, 0.0))
        g.connect(f"a{k - 1}.x" if k > 1 else "v.x", f"a{k}.a")
    return g


def test_a_param_or_a_move_keeps_the_index_and_reads_the_positions():
    g = chain(6)
    idx = culling.build_index(g, {}, {})
    g.set_param("a3", "offset", 4.0)
    same = culling.current_index(idx, g, {}, {})
    assert same.ids is idx.ids and same.links_of is idx.links_of
    assert same is not idx  # a new object: the editor chooses the drawn nodes again
    g.move_node("a2", (10.0, 900.0))
    g.set_bypass("a4", True)
    moved = culling.current_index(same, g, {}, {})
    assert moved.ids is idx.ids
    assert moved.pos[moved.row["a2"]].tolist() == [10.0, 900.0]
    fresh = culling.build_index(g, {}, {})
    assert np.array_equal(moved.pos, fresh.pos) and moved.links_of == fresh.links_of
    g.undo()  # the bypass
    g.undo()  # the move
    back = culling.current_index(moved, g, {}, {})
    assert back.pos[back.row["a2"]].tolist() == [520.0, 0.0]


def test_a_node_or_a_link_added_or_removed_makes_the_index_again():
    g = chain(4)
    idx = culling.build_index(g, {}, {})
    g.disconnect("a3.a")
    unlinked = culling.current_index(idx, g, {}, {})
    assert unlinked.ids is not idx.ids and ("a2.x", "a3.a") not in unlinked.links_of.get("a3", [])
    g.connect("v.x", "a3.a")
    relinked = culling.current_index(unlinked, g, {}, {})
    assert ("v.x", "a3.a") in relinked.links_of["a3"]
    g.add_node("test.add", "new", pos=(5.0, 5.0))
    added = culling.current_index(relinked, g, {}, {})
    assert "new" in added.row and added.pos[added.row["new"]].tolist() == [5.0, 5.0]
    g.remove_node("new")
    assert "new" not in culling.current_index(added, g, {}, {}).row
    other = chain(4)  # another graph of the same shape: its own index
    assert culling.current_index(added, other, {}, {}).made_for[0] is other
