"""Files that writer nodes wrote, kept in the result store and written again elsewhere.

A writer (a node with a `files` output: previews, BVH, glTF, plots) keys on its output
folder, so a re-run into a new folder used to render everything again although the
inputs and params were the same. The store keeps such a node's files (their bytes, paths
relative to the output folder) with its other outputs; a later shot with the same key
gets them written into its own folder through the one write path (`nodegraph.outputs`:
atomic, ownership-checked, recorded in the folder's manifest as the node's) instead of
rendering again. A node that wrote outside its output folder, or whose files name that
folder (an absolute path in them would point back to the old one), is never stored; one
whose target files are someone else's is not served (it runs and reports it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import NodeGraphError
from ..outputs import write_files


def collect(outputs: dict[str, Any], ports: list[str], out_dir: Path
            ) -> tuple[dict[str, Any], list[str], list[np.ndarray]] | None:
    """(outputs with each files port as paths relative to `out_dir`, every file's relative
    path, the files' bytes); None when a file is outside `out_dir`, unreadable, or names
    the folder itself (its bytes would be wrong anywhere else)."""
    base = out_dir.resolve()
    here = str(base).encode()
    plain, rels, blobs = dict(outputs), [], []
    for port in ports:
        names = []
        for f in outputs.get(port) or []:
            p = Path(f).resolve()
            try:
                rel = p.relative_to(base).as_posix()
                data = p.read_bytes()
            except (ValueError, OSError):
                return None
            if here in data:
                return None
            names.append(rel)
            rels.append(rel)
            blobs.append(np.frombuffer(data, np.uint8))
        plain[port] = names
    return plain, rels, blobs


def place(node: str, plain: dict[str, Any], ports: list[str], rels: list[str],
          blobs: list[np.ndarray], out_dir: Path) -> dict[str, Any] | None:
    """Write the stored files under `out_dir` as node `node`'s; the outputs as the node
    would have returned them. None (nothing written) when the write path refuses."""
    base = out_dir.resolve()
    targets = [(base / rel).resolve() for rel in rels]
    if any(base not in t.parents for t in targets):
        return None  # a damaged entry naming a place outside the folder
    files = {t: np.ascontiguousarray(b, np.uint8).tobytes()
             for t, b in zip(targets, blobs, strict=True)}
    try:
        write_files(files, node)
    except NodeGraphError:  # someone else's file is there: the node decides (overwrite)
        return None
    outs = dict(plain)
    for port in ports:
        outs[port] = [str((base / rel).resolve()) for rel in plain.get(port) or []]
    return outs
