"""Autosave to a side file and crash recovery.

The side file is a full graph document (compact JSON) written atomically beside the graph
(`name.graph.json` -> `.name.graph.json.autosave`), or in the config folder for an
untitled graph. It is removed on a clean save or close; one left behind that is newer
than the graph means the editor did not close cleanly, and recovery is offered."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

from ..document import document_text
from ..fileio import atomic_write
from ..graph import Graph
from .recent import config_dir

INTERVAL_S = 60.0


def side_file(graph_path: Path | None) -> Path:
    if graph_path is None:
        return config_dir() / "untitled.graph.json.autosave"
    graph_path = Path(graph_path)
    return graph_path.with_name(f".{graph_path.name}.autosave")


def recovery_for(graph_path: Path | None) -> Path | None:
    """The side file to offer for recovery, if one is newer than the graph file."""
    side = side_file(graph_path)
    if not side.exists():
        return None
    if graph_path is not None and Path(graph_path).exists():
        if side.stat().st_mtime_ns <= Path(graph_path).stat().st_mtime_ns:
            return None
    return side


def discard(graph_path: Path | None) -> None:
    with contextlib.suppress(FileNotFoundError):
        side_file(graph_path).unlink()


SHARE = 0.1  # an autosave after an evaluation waits so saving takes at most this share


class Autosaver:
    """Writes the side file every INTERVAL_S while there are unsaved edits, after each
    evaluation (unless saving would take more than SHARE of the time: a 20,000-node
    graph's compact document takes ~0.25 s to write, on the editor's thread, then it
    waits ten times that), and on demand."""

    def __init__(self, interval: float = INTERVAL_S, clock=time.monotonic,
                 timer=time.perf_counter):
        self.interval = interval
        self._clock = clock
        self._timer = timer  # measures a save's cost
        self._last = clock()
        self._cost = 0.0  # seconds the last save took
        self._owed = False  # an evaluation's autosave waits for its turn
        self._saved_version = -1
        self.last_path: Path | None = None

    def due(self, g: Graph) -> bool:
        if not g.modified or g.version == self._saved_version:
            return False
        waited = self._clock() - self._last
        return waited >= self.interval or (self._owed and waited >= self._cost / SHARE)

    def after_evaluation(self, g: Graph) -> Path | None:
        """Autosave on evaluation, too: now, or (a big graph) once its turn comes (tick)."""
        if self._clock() - self._last >= self._cost / SHARE:
            return self.save(g)
        self._owed = True
        return None

    def save(self, g: Graph) -> Path | None:
        """Write the side file now (after an evaluation, or when due); None if nothing new."""
        if not g.modified or g.version == self._saved_version:
            return None
        path = side_file(g.path)
        t0 = self._timer()
        try:
            atomic_write(path, document_text(g, compact=True))  # (on the editor's thread)
        except OSError:
            return None  # a failed autosave must never disturb editing
        self._cost = self._timer() - t0
        self._saved_version, self._last, self.last_path = g.version, self._clock(), path
        self._owed = False
        return path

    def tick(self, g: Graph) -> Path | None:
        return self.save(g) if self.due(g) else None
