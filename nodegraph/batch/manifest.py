"""The batch manifest: what each shot wrote, under which graph+overrides digest.

`OUT/batch-manifest.json` = {"format": "rotograph.batch-manifest", "version": 1,
"template": path, "shots": {name: {"status", "digest", "files", "seconds", "errors",
"finished"}}}. A shot whose entry is done, has the same digest and whose files all still
exist is skipped on the next run unless --force."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from ..errors import NodeGraphError
from ..fileio import atomic_write, file_identity, read_bounded
from ..graph import Graph

FORMAT, VERSION = "rotograph.batch-manifest", 1
NAME = "batch-manifest.json"
MAX_BYTES = 256 * 2**20  # a manifest of 100,000 shots is ~100 MB


def load_manifest(out_dir: Path) -> dict[str, Any]:
    """The folder's manifest; a fresh one when there is none or it is unreadable (its
    shots then run again). One a newer rotograph wrote is refused, not written over with
    what this version knows of it."""
    try:  # bounded: a pipe or device put there is never read forever
        doc = json.loads(read_bounded(out_dir / NAME, MAX_BYTES, "batch manifest"))
    except (OSError, ValueError, RecursionError):
        return {"format": FORMAT, "version": VERSION, "shots": {}}
    version = doc.get("version") if isinstance(doc, dict) else None
    if isinstance(doc, dict) and doc.get("format") == FORMAT and isinstance(version, int) \
            and not isinstance(version, bool) and version > VERSION:
        raise NodeGraphError(f"{out_dir / NAME}: a batch manifest of version {version}, "
                             f"newer than this rotograph writes ({VERSION}): run the batch "
                             "with that rotograph, or give another --out")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or version != VERSION:
        return {"format": FORMAT, "version": VERSION, "shots": {}}
    if not isinstance(doc.get("shots"), dict):  # a hand-edited one: its shots run again
        doc["shots"] = {}
    return doc


def save_manifest(out_dir: Path, manifest: dict[str, Any]) -> None:
    atomic_write(out_dir / NAME, json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def shot_digest(g: Graph, packs: list[str]) -> str:
    """Digest of the graph with the shot's overrides applied, plus the identity (path,
    size, mtime) of every input file a `path` param names: an edited input file re-runs."""
    doc = g.to_document()
    for spec in doc["nodes"].values():
        spec.pop("pos", None)  # moving a node changes nothing evaluated
    inputs = []
    for nid in sorted(g.nodes):
        nt = g.nodes[nid].type
        for p in nt.params if nt is not None else ():
            value = g.nodes[nid].params.get(p.name)
            if p.type == "path" and value:
                path = Path(value) if Path(value).is_absolute() else g.base_dir / value
                inputs.append([nid, p.name, list(file_identity(path) or ())])
    text = json.dumps({"graph": doc, "inputs": inputs, "packs": packs}, sort_keys=True,
                      default=str)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def is_finished(entry: dict[str, Any] | None, digest: str, out_dir: Path) -> bool:
    if not isinstance(entry, dict) or entry.get("status") != "done" \
            or entry.get("digest") != digest:
        return False
    files = entry.get("files", [])
    return isinstance(files, list) and all(isinstance(f, str) and (out_dir / f).exists()
                                           for f in files)


def relative_files(files: list[str], out_dir: Path) -> list[str]:
    """Paths under the output folder as relative ones, so the folder can move."""
    out = []
    for f in files:
        p = Path(f)
        try:
            out.append(str(p.resolve().relative_to(out_dir.resolve())))
        except ValueError:
            out.append(str(p))
    return out
