"""Evaluation off the render thread: one background thread, cancellable, with progress.

The Graph is not thread-safe, so edits never run while an evaluation does: the editor
queues them (EditorState.submit), cancels the running evaluation, and applies them once
the worker is idle. The render thread only reads the snapshot fields below."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from ..context import CancelToken
from ..errors import Cancelled
from ..graph import Graph


@dataclass
class EvalResult:
    seconds: float
    evaluated: list[str]  # nodes that actually ran (not cache hits or cutoffs)
    cancelled: bool = False
    error: str = ""  # an unexpected engine error (node failures stay on their nodes)


@dataclass
class Progress:
    running: str = ""  # node being evaluated
    node: dict[str, tuple[int, int, str]] = field(default_factory=dict)  # node -> done, total


class EvalWorker:
    def __init__(self, graph: Graph):
        self.graph = graph
        self.progress = Progress()
        self.last: EvalResult | None = None
        self.results = 0  # bumped when an evaluation ends; the editor watches it
        self._cancel: CancelToken | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def busy(self) -> bool:
        t = self._thread
        return t is not None and t.is_alive()

    def start(self, targets: tuple[str, ...] = ()) -> bool:
        """Start evaluating `targets` (node ids; none: the whole graph) and what they need;
        False if an evaluation is already running."""
        with self._lock:
            if self.busy:
                return False
            self._cancel = CancelToken()
            self.progress = Progress()
            self._thread = threading.Thread(target=self.run, args=(self._cancel, targets),
                                            name="rotograph-eval", daemon=True)
            self._thread.start()
            return True

    def cancel(self) -> None:
        if self._cancel is not None:
            self._cancel.cancel()

    def wait(self, timeout: float | None = None) -> bool:
        t = self._thread
        if t is not None:
            t.join(timeout)
        return not self.busy

    def _on_progress(self, node: str, done: int, total: int, message: str) -> None:
        if node == "":
            self.progress.running = message  # graph level: the node about to run
        else:
            self.progress.node[node] = (done, total, message)

    def run(self, cancel: CancelToken | None, targets: tuple[str, ...] = ()) -> None:
        """One evaluation on the calling thread (start() runs it on the worker thread)."""
        g = self.graph
        t0 = time.perf_counter()
        result = EvalResult(0.0, [])
        try:
            g.evaluate(*targets, progress=self._on_progress, cancel=cancel, raise_errors=False,
                       values=False)
        except Cancelled:
            result.cancelled = True
        except Exception as exc:  # an engine bug must not kill the editor's thread silently
            result.error = f"{type(exc).__name__}: {exc}"
        result.seconds = time.perf_counter() - t0
        # (not every node's stats compared before and after: 2 x 0.1 s at 20,000 nodes)
        result.evaluated = g.last_evaluated
        self.progress = Progress()
        self.last = result
        self.results += 1
