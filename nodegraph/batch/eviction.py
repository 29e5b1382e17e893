"""The result store's size cap: least-recently-used entries go first.

A hit touches its entry (`entry.json`'s mtime), so mtime order is use order. Eviction
scans `ROOT/objects`, and when the entries add up to more than the cap deletes the
least recently used until they are under 90% of it (the headroom keeps every later put
from triggering another scan). An entry leaves by one rename into `ROOT/tmp` before it is
deleted, so readers still see whole entries or none; a reader that loses the race sees a
miss and recomputes. One process evicts at a time (`ROOT/evict.lock`, not waited for).
Leftovers of killed writers in `ROOT/tmp` and unclaimed chunk files are removed too once
they are old enough that no live task can still own them."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..errors import NodeGraphError

DEFAULT_LIMIT = 20 * 1024**3  # 20 GiB: a season of walk shots, a fraction of a farm disk
LOW_WATER = 0.9
STALE_SECONDS = 6 * 3600  # tmp/ and chunks/ leftovers older than this belong to no task
_UNITS = {"": 1, "b": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}


def parse_size(text: str) -> int | None:
    """'500M', '20G', '1.5T', '123456' (bytes) -> bytes; 'none' / 'off' -> None (no cap)."""
    t = str(text).strip().lower()
    if t in ("none", "off", "unlimited"):
        return None
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([kmgt]?)(?:i?b)?", t)
    if not m:
        raise NodeGraphError(f"cache size {text!r}: expected a size like 500M, 20G or 'none'")
    return int(float(m.group(1)) * _UNITS[m.group(2)])


@dataclass(frozen=True)
class Entry:
    path: Path
    size: int
    used: float  # last use (mtime of entry.json)


def _folder_size(folder: Path) -> int:
    total = 0
    with contextlib.suppress(OSError), os.scandir(folder) as it:
        for f in it:
            with contextlib.suppress(OSError):
                total += f.stat().st_size
    return total


def entries(root: Path) -> list[Entry]:
    """Every stored node entry with its size and last use."""
    out = []
    objects = root / "objects"
    for sub in objects.iterdir() if objects.is_dir() else ():
        for folder in sub.iterdir() if sub.is_dir() else ():
            try:
                used = (folder / "entry.json").stat().st_mtime
            except OSError:
                continue  # being written or removed right now
            out.append(Entry(folder, _folder_size(folder), used))
    return out


def touch(folder: Path) -> None:
    """Mark an entry used now (a hit)."""
    with contextlib.suppress(OSError):
        os.utime(folder / "entry.json")


@contextlib.contextmanager
def _evicting(root: Path) -> Iterator[bool]:
    """True when this process may evict now (no other one is)."""
    try:
        import fcntl
    except ImportError:
        yield True
        return
    root.mkdir(parents=True, exist_ok=True)
    with open(root / "evict.lock", "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _remove(path: Path, tmp: Path) -> None:
    tmp.mkdir(parents=True, exist_ok=True)
    gone = tmp / f"evicted-{uuid.uuid4().hex}"
    try:
        os.rename(path, gone)
    except OSError:
        return  # someone else removed it first
    shutil.rmtree(gone, ignore_errors=True)


def discard(path: Path) -> None:
    """Remove a folder with what it holds, or a file or link (a split's claim on a piece
    of its pool, a temp file): `shutil.rmtree` alone leaves files. Errors are ignored."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def _remove_stale(root: Path, now: float) -> None:
    for parent in (root / "tmp", root / "chunks"):
        for p in parent.iterdir() if parent.is_dir() else ():
            with contextlib.suppress(OSError):
                if now - p.lstat().st_mtime > STALE_SECONDS:
                    discard(p)


def evict(root: Path, max_bytes: int | None) -> dict[str, int]:
    """Bring the store under its cap; what was done ({} when another process is at it)."""
    root = Path(root)
    with _evicting(root) as mine:
        if not mine:
            return {}
        now = time.time()
        _remove_stale(root, now)
        found = entries(root)
        total = sum(e.size for e in found)
        removed = freed = 0
        if max_bytes is not None and total > max_bytes:
            goal = int(max_bytes * LOW_WATER)
            for e in sorted(found, key=lambda e: e.used):
                if total - freed <= goal:
                    break
                _remove(e.path, root / "tmp")
                removed += 1
                freed += e.size
        return {"entries": len(found) - removed, "bytes": total - freed,
                "evicted": removed, "freed_bytes": freed}
