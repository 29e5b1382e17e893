"""Dask worker preload: `dask worker tcp://HOST:8786 --preload nodegraph.batch.preload`.

Imports the installed node packs and builds the worker's registry when the worker starts,
so a farm's first shot on each worker does not pay for them (about 2-4 s of imports), and
gives the worker the C heap settings node code runs best with (`keep_worker_heap`)."""

from __future__ import annotations

import os
from typing import Any

TRIM_VAR = "MALLOC_TRIM_THRESHOLD_"


def dask_trim_default() -> str | None:
    """The malloc trim threshold Dask's nanny puts in a worker's environment
    (`distributed.nanny.pre-spawn-environ`), as text; None when it sets none."""
    try:
        import dask
        import distributed  # noqa: F401 (its defaults join dask's config on import)

        value = dask.config.get(f"distributed.nanny.pre-spawn-environ.{TRIM_VAR}", None)
    except ImportError:
        return None
    return None if value is None else str(value)


def keep_worker_heap() -> bool:
    """Let the worker keep the C heap it frees (`nodegraph.heap.keep_freed_memory`);
    whether the thresholds were set.

    Dask's nanny starts every worker with MALLOC_TRIM_THRESHOLD_=65536 (so a long-lived
    worker hands freed memory back to the system), and the engine leaves malloc alone
    wherever a MALLOC_ variable is set. A shot's nodes free and make the same
    few-hundred-kB numpy temporaries over and over; with a 64 kB trim threshold each comes
    back as fresh pages, faulted in again: ~4,000 page faults a walk-cycle shot, against
    ~10 with the heap kept, and 17-19% more CPU per shot in a plain process, 2-13% in a
    worker (docs/farm.md "Where a shot's time goes"). So when the variable holds exactly the
    value Dask's config gave the nanny it is Dask's default, not the user's choice: it is
    dropped and the engine's setting applied. Any other value stands."""
    from ..heap import keep_freed_memory

    dask_value = dask_trim_default()
    if dask_value is not None and os.environ.get(TRIM_VAR) == dask_value:
        del os.environ[TRIM_VAR]
        keep_freed_memory.cache_clear()  # decided before the variable went, maybe
    return keep_freed_memory()


def one_opencv_thread() -> bool:
    """Run OpenCV single-threaded in this worker; whether it was set.

    A worker runs one task per thread, one thread per core, and Dask starts it with one
    BLAS thread (OMP_NUM_THREADS=1) for the same reason. OpenCV's own pool (a thread per
    core) was left: two workers on 2 cores then ran 6 threads, and a split shot's chunks,
    running at once, paid for each other's pool. The two-view shot's bounding-volume scale
    took 0.39-0.63 CPU s beside another shot in half the runs against 0.29-0.31 with one
    OpenCV thread (docs/farm.md). `OPENCV_FOR_THREADS_NUM` set by the user stands."""
    if os.environ.get("OPENCV_FOR_THREADS_NUM"):
        return False
    try:
        import cv2
    except ImportError:
        return False
    cv2.setNumThreads(1)
    return True


def dask_setup(worker: Any = None) -> None:
    from . import tasks  # noqa: F401 (the task code itself)
    from .packs import worker_registry

    keep_worker_heap()
    one_opencv_thread()
    worker_registry()  # the registry a batch without --pack uses, cached per process
