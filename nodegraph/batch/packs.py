"""The worker's node registry: installed packs plus packs the batch names in its config.

Graph files stay pure data: extra node types come from importable modules the runner
lists (`--pack module:function`), never from anything a graph document says."""

from __future__ import annotations

import functools
import importlib
import sys
from collections.abc import Sequence

from ..errors import NodeGraphError
from ..registry import Registry


def load_pack(spec: str, registry: Registry) -> None:
    """Call `function(registry)` for a 'module:function' spec."""
    module, sep, func = spec.partition(":")
    if not sep or not module or not func:
        raise NodeGraphError(f"--pack {spec!r}: expected MODULE:FUNCTION")
    try:
        fn = getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as exc:
        raise NodeGraphError(f"--pack {spec!r}: cannot load it ({exc})") from None
    fn(registry)


@functools.lru_cache(maxsize=8)
def _registry(packs: tuple[str, ...], sys_path: tuple[str, ...]) -> Registry:
    for p in sys_path:
        if p not in sys.path:
            sys.path.insert(0, p)
    reg = Registry()
    reg.load_entry_points()
    for spec in packs:
        load_pack(spec, reg)
    return reg


def worker_registry(packs: Sequence[str] = (), sys_path: Sequence[str] = ()) -> Registry:
    """One registry per (packs, path) per process: tasks in a worker share it."""
    return _registry(tuple(packs), tuple(sys_path))
