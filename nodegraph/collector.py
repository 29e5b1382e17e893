"""Python's cyclic garbage collector over work that builds many live objects: paused
over a load or a check, run less often over an evaluation.

Loading or checking a big graph allocates hundreds of thousands of objects that all stay
alive (nodes, params, the networkx graph's dicts). Each allocation run past the
collector's thresholds starts a collection, and every so often a full one walks every live
object: on a 20,000-node chain that was about 2 s of a 3 s `rotograph check`, growing
faster than the graph. Nothing cyclic is freed by pausing it there, so the work is left
to the next collection after it (bench/scale.py: `check_gc_s`)."""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from .heap import keep_freed_memory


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


_GC_LOCK = threading.Lock()
_GC_STATE: dict = {"depth": 0, "saved": (700, 10, 10), "froze": False}
GC_YOUNG_THRESHOLD = 50_000  # allocations between young collections while evaluating


@contextmanager
def fewer_collections() -> Iterator[None]:
    """Evaluations allocate many objects that live on (every keyframe's values). CPython's
    cyclic collector, run every 700 allocations by default, then keeps re-scanning the
    growing heap: ~40% of reading a 10,000-key trace. While evaluating, collect young
    objects far less often (reference counting still frees everything acyclic at once;
    cycles wait a little longer). Nested and threaded evaluations share one setting.

    What was alive before the evaluation (the imported modules, the graph's nodes and
    params, earlier values) is frozen over it (`gc.freeze`: set apart, not scanned): a full
    collection that falls inside an evaluation walks only what the evaluation made, not
    every object of the process. On a 20,000-node chain one full collection walked the
    whole heap for 0.27-0.5 CPU s of a 0.9-1.3 s evaluation, a cost that grows with
    everything alive, not with the evaluation's work (bench/scale.py `evaluate_gc_s`).
    Unfrozen afterwards (back into the oldest generation), so a cycle among those objects
    that the evaluation made garbage is freed by the next full collection after it. A
    process that froze objects itself (a pre-fork server) is left frozen as it was.
    The C heap keeps what it frees from then on (`heap.keep_freed_memory`)."""
    keep_freed_memory()
    with _GC_LOCK:
        if _GC_STATE["depth"] == 0:
            _GC_STATE["saved"] = gc.get_threshold()
            t0, *rest = _GC_STATE["saved"]
            if t0:  # 0: the collector is off; leave it so
                gc.set_threshold(max(t0, GC_YOUNG_THRESHOLD), *rest)
            _GC_STATE["froze"] = gc.get_freeze_count() == 0
            if _GC_STATE["froze"]:
                gc.freeze()
        _GC_STATE["depth"] += 1
    try:
        yield
    finally:
        with _GC_LOCK:
            _GC_STATE["depth"] -= 1
            if _GC_STATE["depth"] == 0:
                gc.set_threshold(*_GC_STATE["saved"])
                if _GC_STATE["froze"]:
                    gc.unfreeze()
