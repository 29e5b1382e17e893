"""Progress on the command line: one bar over the graph, the running node's message beside it."""

from __future__ import annotations

import sys
from typing import Any


class CliProgress:
    """A tqdm bar when stderr is a terminal and not --quiet; silent otherwise."""

    def __init__(self, enabled: bool | None = None):
        if enabled is None:
            enabled = sys.stderr.isatty()
        self._bar: Any = None
        self.enabled = enabled

    def __call__(self, node: str, done: int, total: int, message: str) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="node", leave=False, file=sys.stderr)
        if node == "":  # graph-level: `message` is the node about to run
            self._bar.n = done
            self._bar.set_description(message or "done")
        else:
            self._bar.set_postfix_str(f"{node}: {done}/{total} {message}"[:60])
        self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
