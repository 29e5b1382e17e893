"""Big graphs for the editor bench and tests: a chain and a wide fan, laid out on a grid.

Both are made of `editing.exaggerate` nodes from bench/scale.py's chain generator (the same
types and params), placed as a TD would lay them out: the chain in rows, left to right,
the fan's root on the left and its leaves in columns to its right. The root has no clip,
so every node fails upstream: the editor draws error badges, the engine does no work."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scale import chain_document  # noqa: E402

STEP = (260.0, 170.0)  # grid spacing (document units): an exaggerate node is ~200 x 110
PER_LINE = 50  # nodes in a row (chain) or a column (fan)


def chain_graph(n: int) -> dict:
    """n nodes, each fed by the one before, in rows of PER_LINE."""
    doc = chain_document(n)
    for i, node in enumerate(doc["nodes"].values()):
        node["pos"] = [STEP[0] * (i % PER_LINE), STEP[1] * (i // PER_LINE)]
    return doc


def wide_graph(n: int) -> dict:
    """One root feeding n - 1 leaves, the leaves in columns of PER_LINE."""
    doc = chain_document(n)
    doc["links"] = [["n0.clip", f"n{i}.clip"] for i in range(1, n)]
    for i, node in enumerate(doc["nodes"].values()):
        if i == 0:
            node["pos"] = [0.0, STEP[1] * min(PER_LINE, n - 1) / 2]
        else:
            k = i - 1
            node["pos"] = [STEP[0] * (1 + k // PER_LINE), STEP[1] * (k % PER_LINE)]
    return doc


SHAPES = {"chain": chain_graph, "wide": wide_graph}
