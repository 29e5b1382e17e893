"""A task's phases on the wall clock, comparable across the farm's processes.

Each task (a shot, a chunk, a shot's writers) records its phases as
`[name, start, end, thread_cpu, process_cpu]`: start and end in seconds since the epoch
(`time.time()`: one clock for every process of a machine, so a shot's phases and its chunk
task's line up), the CPU seconds of the task's own thread and of its whole process over
the phase. The two CPU figures differ by what the worker's other threads (Dask's event
loop, its profiler, heartbeats) took meanwhile: work a CPU model of the task's thread does
not count. The list is plain JSON and small (a dozen phases a task), so it rides in the
task's result."""

from __future__ import annotations

import time
from typing import Any


class Timeline:
    """Consecutive phases: `mark(name)` ends the open phase and opens `name`."""

    def __init__(self, first: str = "start"):
        self.events: list[list[Any]] = []
        self._open = (first, time.time(), time.thread_time(), time.process_time())

    def mark(self, name: str) -> None:
        self._close()
        self._open = (name, time.time(), time.thread_time(), time.process_time())

    def _close(self) -> None:
        name, t, thread, proc = self._open
        self.events.append([name, round(t, 6), round(time.time(), 6),
                            round(time.thread_time() - thread, 6),
                            round(time.process_time() - proc, 6)])

    def done(self) -> list[list[Any]]:
        """The phases, the open one closed (call once, at the task's end)."""
        self._close()
        self._open = ("after-done", time.time(), time.thread_time(), time.process_time())
        return self.events


def merge(*parts: list[list[Any]] | None) -> list[list[Any]]:
    """Phases of several recorders in start order."""
    return sorted((e for p in parts if p for e in p), key=lambda e: e[1])
