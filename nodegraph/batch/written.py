"""Files that writer nodes wrote, kept in the result store and written again elsewhere.

A writer (a node with a `files` output: previews, BVH, glTF, plots) keys on its output
folder, so a re-run into a new folder used to render everything again although the
inputs and params were the same. The store keeps such a node's files (their bytes, paths
relative to the output folder) with its other outputs; a later shot with the same key
gets them written into its own folder, recorded in that folder's ownership record as the
node itself would have, instead of rendering again. A node that wrote outside its output
folder, or whose target files already exist, is never served this way (it runs)."""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import atomic_write

# The output folders' ownership record, as the write path (nodes/output/common.py) keeps
# it: {"format": "rotograph.outputs", "version": 1, "files": {name: {...}}}.
OWNERS, OWNERS_FORMAT, OWNERS_VERSION = ".rotograph-outputs.json", "rotograph.outputs", 1


def collect(outputs: dict[str, Any], ports: list[str], out_dir: Path
            ) -> tuple[dict[str, Any], list[dict[str, Any]], list[np.ndarray]] | None:
    """(outputs with each files port as paths relative to `out_dir`, one record per file
    (path, owner entry), the files' bytes); None when a file is outside `out_dir` or gone."""
    base = out_dir.resolve()
    plain, records, blobs = dict(outputs), [], []
    for port in ports:
        rels = []
        for f in outputs.get(port) or []:
            p = Path(f).resolve()
            try:
                rel = p.relative_to(base)
                data = p.read_bytes()
            except (ValueError, OSError):
                return None
            rels.append(rel.as_posix())
            records.append({"path": rel.as_posix(), "owner": _owner_entry(p)})
            blobs.append(np.frombuffer(data, np.uint8))
        plain[port] = rels
    return plain, records, blobs


def place(plain: dict[str, Any], ports: list[str], records: list[dict[str, Any]],
          blobs: list[np.ndarray], out_dir: Path) -> dict[str, Any] | None:
    """Write the stored files under `out_dir` and record them; the outputs as the node
    would have returned them. None (nothing written) if a target already exists."""
    base = out_dir.resolve()
    targets = [base / r["path"] for r in records]
    if any(t.exists() or base not in t.parents for t in targets):
        return None  # someone's file (or a name climbing out): let the node decide
    for t, blob in zip(targets, blobs, strict=True):
        t.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(t, np.ascontiguousarray(blob, np.uint8).tobytes())
    _record_owners(targets, [r.get("owner") for r in records])
    outs = dict(plain)
    for port in ports:
        outs[port] = [str(base / rel) for rel in plain.get(port) or []]
    return outs


def _owner_entry(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads((path.parent / OWNERS).read_text(encoding="utf-8"))
        entry = doc["files"][path.name] if doc.get("format") == OWNERS_FORMAT else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return entry if isinstance(entry, dict) else None


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """The write path's lock on a folder's ownership record."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(folder / (OWNERS + ".lock"), "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _record_owners(targets: list[Path], entries: list[dict[str, Any] | None]) -> None:
    """Add the placed files to their folders' ownership records (same bytes, same digest
    as when the node wrote them; the time is now)."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    by_folder: dict[Path, list[tuple[Path, dict[str, Any]]]] = {}
    for t, e in zip(targets, entries, strict=True):
        if e is not None:
            by_folder.setdefault(t.parent, []).append((t, e))
    for folder, items in by_folder.items():
        with _locked(folder):
            try:
                doc = json.loads((folder / OWNERS).read_text(encoding="utf-8"))
                files = doc["files"] if doc.get("format") == OWNERS_FORMAT else {}
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                files = {}
            for t, e in items:
                files[t.name] = {**e, "written": stamp}
            doc = {"format": OWNERS_FORMAT, "version": OWNERS_VERSION, "files": files}
            atomic_write(folder / OWNERS, json.dumps(doc, indent=1, sort_keys=True) + "\n")
