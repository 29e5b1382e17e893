"""rotograph's own node library, grouped by pipeline stage.

`register(registry)` is the pack's entry point (group `rotograph.nodes`): it collects
`PORT_TYPES` and `NODE_TYPES` from every module of the stage packages.
`register_viewers(viewers)` (group `rotograph.viewers`) adds the stages' editor viewers.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from typing import Any

STAGES = ("nodes.rotoscope", "nodes.editing", "nodes.output")
# the stages' node categories in pipeline order, with their title colours in the editor
CATEGORIES = (("rotoscope", (52, 101, 164)), ("editing", (78, 140, 60)),
              ("output", (170, 96, 40)))


def _stage_modules(errors: list[str]) -> list[Any]:
    """Every stage module; one that fails to import is reported and skipped, not fatal."""
    mods = []
    for stage in STAGES:
        pkg = importlib.import_module(stage)
        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
            if info.name.startswith("_"):
                continue
            try:
                mods.append(importlib.import_module(f"{stage}.{info.name}"))
            except Exception as exc:
                errors.append(f"{stage}.{info.name}: {type(exc).__name__}: {exc}")
    return mods


def register(registry: Any) -> None:
    from . import hashers, ports, upgrades

    hashers.install()
    upgrades.install(registry)  # documents saved before a node type changed still load
    for name, colour in CATEGORIES:
        registry.add_category(name, colour)
    importlib.import_module(f"{__name__}.store_types").install()  # what the batch store holds
    for name, parent in ports.PORT_TYPES:
        registry.add_port_type(name, parent)
    errors: list[str] = []
    mods = _stage_modules(errors)
    for msg in errors:
        registry.load_errors.append(msg)
        print(f"warning: node module {msg}", file=sys.stderr)
    for mod in mods:
        for name, parent in getattr(mod, "PORT_TYPES", ()):
            registry.add_port_type(name, parent)
    for mod in mods:
        for node_type in getattr(mod, "NODE_TYPES", ()):
            registry.add(node_type)


def register_viewers(viewers: Any) -> None:
    """The editor viewers of each stage (its `viewers` package's VIEWER_TYPES)."""
    for stage in STAGES:
        try:
            mod = importlib.import_module(f"{stage}.viewers")
        except ModuleNotFoundError:
            continue
        for vt in getattr(mod, "VIEWER_TYPES", ()):
            viewers.add(vt)
