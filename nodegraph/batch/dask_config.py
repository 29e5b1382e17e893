"""The Dask settings a batch's cluster runs with: no diagnostics for a dashboard it has not.

Left at Dask's defaults, every worker's event loop samples the running task's stack every
10 ms for the dashboard's profile (in Python, in the loop's thread), measures its own
latency every 20 ms and reads the process's CPU and memory every 0.5 s, and the scheduler
does the last two as well. Measured on the two-view template's long shot (476 keys,
docs/farm.md "Splitting a long shot"): a computing worker's other threads took ~10% of
its task's CPU, an idle worker and the scheduler ~5% of a core each; with the settings
below ~2%, ~1% and ~2%. A whole shot on a 2-core machine hardly notices (that CPU runs
on the other, idle core), but a split shot keeps both cores computing, so there it is
taken from the chunks. `rotograph batch` starts its local cluster with these; a farm's
`dask worker` / `dask scheduler` take them from the environment (docs/farm.md)."""

from __future__ import annotations

from typing import Any

LEAN: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,  # the dashboard's task profiles
    "distributed.admin.tick.interval": "1s",  # the event-loop latency watchdog (20 ms)
    "distributed.admin.system-monitor.interval": "5s",  # CPU / memory plots (0.5 s)
}


def lean() -> Any:
    """A context (dask.config.set) in which a LocalCluster and its workers get `LEAN`:
    the scheduler reads it when made and each nanny hands it to its worker process."""
    import dask

    return dask.config.set(LEAN)


def environment() -> dict[str, str]:
    """`LEAN` as the environment variables a `dask worker` or `dask scheduler` reads."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
            for key, value in LEAN.items()}
