"""What a running node sees of the engine: progress, cancellation, folders, warnings."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

from .errors import Cancelled, NodeError
from .fileio import posix_separators
from .outputs import Outputs, Recognise, output_path

ProgressFn = Callable[[str, int, int, str], None]  # (node id, done, total, message)


def resolve_path(base_dir: Path, path: str | Path) -> Path:
    """`~` expanded; a relative path taken from `base_dir` (the graph file's folder). A
    graph saved on Windows names `data\\cam01.mp4`: where no file has that name, it is
    `data/cam01.mp4` (a glob too)."""
    p = Path(path).expanduser()
    full = p if p.is_absolute() else (base_dir / p).resolve()
    text = str(path)
    if "\\" in text and posix_separators(text) != text and not full.exists():
        return resolve_path(base_dir, posix_separators(text))
    return full


class CancelToken:
    """Set from any thread (the editor's Cancel button); checked by nodes as they report."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def cancel(self) -> None:
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()


class Context:
    def __init__(self, node_id: str, base_dir: Path, out_dir: Path,
                 progress: ProgressFn | None = None, cancel: CancelToken | None = None,
                 allow_outside: bool = False):
        self.node_id = node_id
        self.base_dir = base_dir
        self.out_dir = out_dir
        self.allow_outside = allow_outside
        self._progress = progress
        self._cancel = cancel
        self.warnings: list[str] = []
        # Keyed nodes: the `meta` of each keyed input (shared per-value facts), by input name.
        self.meta: dict[str, object] = {}
        # Keyed nodes: every key of the keyed inputs, sorted (windows count in this order),
        # and the window's reach before and after a key; `window(key)` gives the keys a
        # key's window holds.
        self.keys: list[int] = []
        self.radius = 0
        self.ahead = 0
        self._pos: dict[int, int] | None = None
        # Keyed nodes, for `finish`: the keys whose inputs or outputs may differ from when
        # `finish` last ran on this node (keys the same, params and other inputs too), so
        # per-key report parts kept in `memo` need re-making only there (`KeyParts`).
        # None: anything may have changed (a first run, a param, keys added or removed).
        self.changed: list[int] | None = None
        # A dict the engine keeps for this node between evaluations, for reusing parts
        # of the work (per-key parts of `finish` reports, a document's parsed keys).
        # Entries must be checked against what they were made from (per-key hashes, the
        # same source text): the memo must never change a result.
        self.memo: dict[str, object] = {}

    def window(self, key: int) -> list[int]:
        """The keys of `key`'s window (itself for LOCAL nodes), as the engine counts them."""
        if self._pos is None:
            self._pos = {k: i for i, k in enumerate(self.keys)}
        i = self._pos[key]
        return self.keys[max(0, i - self.radius): i + self.ahead + 1]

    def position(self, key: int) -> int:
        """Where `key` is in `keys` (the engine keeps this map between evaluations)."""
        if self._pos is None:
            self._pos = {k: i for i, k in enumerate(self.keys)}
        return self._pos[key]

    def resolve(self, path: str | Path) -> Path:
        """A path from a param, relative to the graph file's folder."""
        return resolve_path(self.base_dir, path)

    def write_folder(self, param: str, path: str | Path, also: Path | None = None) -> Path:
        """A folder a param names for this node to write into (a cache), relative to the
        graph file's folder: it must lie under the output folder (or `also`, the node's
        own default place) unless the run allows writing outside it, so a shared graph
        file cannot make a node write anywhere."""
        full = self.resolve(path)
        base = Path(self.out_dir).expanduser().resolve()
        roots = [base] + ([Path(also).expanduser().resolve()] if also is not None else [])
        if self.allow_outside or any(full == r or r in full.parents for r in roots):
            return full
        raise NodeError(f"{param} {str(path)!r:.80} is outside the output folder {base}: "
                        "give a folder under it, or run with --allow-outside to allow this")

    def outputs(self, overwrite: bool = False, recognise: Recognise | None = None) -> Outputs:
        """This node's files for this evaluation (the one write path: see `outputs.py`)."""
        return Outputs(self.out_dir, self.node_id, overwrite, self.allow_outside, recognise,
                       self.report)

    def output_path(self, filename: str, ext: str,
                    suffixes: tuple[str, ...] | None = None) -> Path:
        return output_path(self.out_dir, self.node_id, filename, ext, suffixes,
                           self.allow_outside)

    def check_cancelled(self) -> None:
        if self._cancel is not None and self._cancel.cancelled:
            raise Cancelled(f"cancelled while evaluating {self.node_id}")

    def report(self, done: int, total: int, message: str = "") -> None:
        self.check_cancelled()
        if self._progress is not None:
            self._progress(self.node_id, done, total, message)

    def warn(self, message: str) -> None:
        self.warnings.append(message)
