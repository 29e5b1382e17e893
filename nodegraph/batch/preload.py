"""Dask worker preload: `dask worker tcp://HOST:8786 --preload nodegraph.batch.preload`.

Imports the installed node packs and builds the worker's registry when the worker starts,
so a farm's first shot on each worker does not pay for them (about 2-4 s of imports)."""

from __future__ import annotations

from typing import Any


def dask_setup(worker: Any = None) -> None:
    from . import tasks  # noqa: F401 (the task code itself)
    from .packs import worker_registry

    worker_registry()  # the registry a batch without --pack uses, cached per process
