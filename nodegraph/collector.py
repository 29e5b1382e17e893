"""Pausing Python's cyclic garbage collector over work that only builds objects.

Loading or checking a big graph allocates hundreds of thousands of objects that all stay
alive (nodes, params, the networkx graph's dicts). Each allocation run past the
collector's thresholds starts a collection, and every so often a full one walks every live
object: on a 20,000-node chain that was about 2 s of a 3 s `rotograph check`, growing
faster than the graph. Nothing cyclic is freed by pausing it there, so the work is left
to the next collection after it (bench/scale.py measures it; docs/farm.md gives the
figures)."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_paused() -> Iterator[None]:
    """Disable the cyclic collector inside the block and restore its previous state after
    it (a caller that had it disabled keeps it disabled; nested blocks are fine). Disabling
    measured faster than `gc.freeze()` here: objects made inside the block are not frozen,
    and collecting at the end would walk them all once more."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
