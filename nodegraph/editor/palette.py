"""Searchable node palette (Tab menu): rank registered node types against a query."""

from __future__ import annotations

from dataclasses import dataclass

from ..declare import NodeType


@dataclass(frozen=True)
class PaletteEntry:
    name: str  # full type name, e.g. "pack.node"
    category: str
    doc: str
    score: int


def _score(query: str, nt: NodeType) -> int | None:
    """Higher is better; None = no match. Every query word must occur somewhere."""
    q = query.lower().split()
    if not q:
        return 0
    name = nt.name.lower()
    short = name.rsplit(".", 1)[-1]
    doc = nt.doc.lower()
    total = 0
    for word in q:
        if short.startswith(word):
            total += 100
        elif word in short:
            total += 60
        elif word in name:
            total += 40
        elif _subsequence(word, short):
            total += 20
        elif word in doc:
            total += 5
        else:
            return None
    return total


def _subsequence(word: str, text: str) -> bool:
    """'tsk' matches 'timing_stick': letters in order (as fuzzy finders do)."""
    it = iter(text)
    return all(c in it for c in word)


def search(types: list[NodeType], query: str, limit: int = 30,
           order: tuple[str, ...] = ()) -> list[PaletteEntry]:
    hits = []
    for nt in types:
        s = _score(query, nt)
        if s is not None:
            hits.append(PaletteEntry(nt.name, nt.category, nt.doc.split("\n", 1)[0], s))
    hits.sort(key=lambda e: (-e.score, _cat_rank(e.category, order), e.name))
    return hits[:limit]


def _cat_rank(category: str, order: tuple[str, ...]) -> int:
    return order.index(category) if category in order else len(order)


def by_category(types: list[NodeType], order: tuple[str, ...] = ()) -> dict[str, list[str]]:
    """{category: [type names]} in menu order (the packs' declared order, then others)."""
    out: dict[str, list[str]] = {}
    for nt in sorted(types, key=lambda t: (_cat_rank(t.category, order), t.category, t.name)):
        out.setdefault(nt.category, []).append(nt.name)
    return out


def find_nodes(nodes: dict[str, str], query: str, limit: int = 10) -> list[str]:
    """The graph's nodes (id -> type name) whose id holds every query word (or whose type
    does, for the words the id lacks), the id's own matches first, then shorter ids: the
    palette's "go to" list, for a graph too big to look through."""
    words = query.lower().split()
    if not words:
        return []
    hits = []
    for nid, type_name in nodes.items():
        low, tlow = nid.lower(), type_name.lower()
        if not all(w in low or w in tlow for w in words):
            continue
        own = sum(w in low for w in words)
        hits.append((-own, not low.startswith(words[0]), len(nid), nid))
    hits.sort()
    return [h[-1] for h in hits[:limit]]
