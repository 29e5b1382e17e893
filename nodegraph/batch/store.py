"""The shared on-disk result store: node outputs keyed exactly like the engine's memory cache.

Layout: `ROOT/objects/<key[:2]>/<key>-v<VERSION>/` holding `entry.json` and `a<i>.npy`
files, where `key` is the hex of the engine's cache key (node type, params, input value
hashes), so equal work in any process or on any machine finds the same entry. An entry is
built in `ROOT/tmp/` and renamed into place in one step: readers see whole entries or
none, and of two workers storing the same key the first rename wins (the content is the
same). `ROOT/chunks/` holds per-key results of chunked keyed nodes the same way.

The format version is in the folder's name, so an entry of another version (an older
rotograph's, a newer one's during a farm's upgrade) is never read, nor in the way of this
version's entry for the same key: it is a miss, never used for a use (so its last use
stays old) and the size cap's eviction deletes it first. Version 1 wrote keyed values a
JSON node per key; version 2 writes them by column (value_codec); version 3 keeps each
entry's warnings."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import shutil
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..keyed import Keyed
from . import eviction, written
from . import value_codec as codec

FORMAT, VERSION = "rotograph.batch-result", 3  # 3: entries keep their warnings
ENTRY_SUFFIX = f"-v{VERSION}"  # an entry folder's name: its key's hex, then this
UMASK = os.umask(0)
os.umask(UMASK)


def write_entry(final: Path, tmp_root: Path, body: dict[str, Any], value: Any,
                encoded: tuple[Any, list[np.ndarray]] | None = None,
                durable: bool = False) -> bool:
    """Encode `value` (unless `encoded` is given) and publish `body` + it at `final` atomically.
    Not fsynced unless `durable`: every entry is checked when it is read (its values
    against the engine's hashes, a written file's bytes against its digest), so one a crash
    left torn or empty is a miss, recomputed, never a wrong value; and an fsync per file
    (~17 a walk-cycle shot, 1.5-4.5 ms each here) was wall time every shot waited for.

    False (nothing written) when another writer got there first; codec.Uncodable when the
    value is not codable (raised before touching the disk)."""
    tree, arrays = encoded if encoded is not None else codec.encode(value)
    if final.exists():
        return False
    tmp_root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="entry-", dir=tmp_root))
    tmp.chmod(0o777 & ~UMASK)  # mkdtemp makes it private; other farm users read it too
    try:
        for i, a in enumerate(arrays):
            with open(tmp / f"a{i}.npy", "wb") as fh:
                np.save(fh, a, allow_pickle=False)
                if durable:
                    fh.flush()
                    os.fsync(fh.fileno())
        doc = {"format": FORMAT, "version": VERSION, **body, "arrays": len(arrays),
               "value": tree}
        text = json.dumps(doc, allow_nan=False)  # dumps: the C encoder (dump streams in Python)
        with open(tmp / "entry.json", "w", encoding="utf-8") as fh:
            fh.write(text)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        final.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(tmp, final)  # atomic for directories; fails if `final` appeared meanwhile
        except OSError:
            return False
        return True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _warned(body: dict[str, Any]) -> bool:
    """Whether an entry keeps its node's warnings as a list of texts (version 3's entries
    all do; one that does not is damaged, a miss like any other)."""
    w = body.get("warnings")
    return isinstance(w, list) and all(isinstance(x, str) for x in w)


def read_entry(folder: Path) -> tuple[dict[str, Any], Any] | None:
    """(entry body, decoded value), or None when missing or unreadable."""
    try:
        raw = _read_raw_entry(folder)
        return None if raw is None else (raw[0], codec.decode(raw[0]["value"], raw[1]))
    except Exception:  # a damaged or foreign entry is a miss, never a failed evaluation
        return None


def _read_raw_entry(folder: Path) -> tuple[dict[str, Any], list[np.ndarray]] | None:
    """An entry's body and arrays, undecoded; None when it is not this store's format.
    Raises on a damaged entry (callers treat that as a miss)."""
    doc = json.loads((folder / "entry.json").read_text(encoding="utf-8"))
    if doc.get("format") != FORMAT or doc.get("version") != VERSION:
        return None
    arrays = [np.load(folder / f"a{i}.npy", allow_pickle=False)
              for i in range(int(doc["arrays"]))]
    return doc, arrays


def _faithful(encoded: tuple[Any, list[np.ndarray]], hashes: dict[str, bytes],
              outputs: Any = None) -> bool:
    """Whether the decoded outputs hash exactly as the engine hashed the computed ones."""
    try:
        back = codec.decode(*encoded)
    except (ValueError, KeyError, TypeError):
        return False
    return _hashes_match(outputs(back) if outputs is not None else back, hashes)


def _hashes_match(outputs: Any, hashes: dict[str, bytes]) -> bool:
    """Whether decoded outputs hash as the engine hashed the values it stored."""
    from ..hashing import Unhashable, value_hash

    try:
        return all(value_hash(outputs[n]) == h for n, h in hashes.items())
    except (Unhashable, ValueError, KeyError, TypeError):
        return False


def _part_faithful(value: Any, stored: bytes, whole: bool) -> bool:
    """A chunk's input read back: every key of a keyed value hashes as the engine hashed
    it (the chunk's key signatures are built from those hashes), and the whole value as
    stored unless only some keys were read."""
    from ..hashing import Unhashable, value_hash

    try:
        if isinstance(value, Keyed) and not all(
                value_hash(value[k]) == value.key_hash(k) for k in value):
            return False
        return not whole or value_hash(value) == stored
    except (Unhashable, ValueError, KeyError, TypeError):
        return False


def _digest(blob: np.ndarray) -> str:
    return hashlib.blake2b(np.ascontiguousarray(blob, np.uint8).data, digest_size=16).hexdigest()


def _files_match(blobs: Any, digests: Any) -> bool:
    """Whether a writer entry's stored files are the bytes it was given (entries are not
    fsynced: a crash may leave one short). An entry without digests was written, fsynced,
    by an earlier rotograph of this format version: it stands."""
    if digests is None:
        return True
    try:
        return len(blobs) == len(digests) and all(
            _digest(b) == d for b, d in zip(blobs, digests, strict=True))
    except (TypeError, ValueError):
        return False


UNFAITHFUL = "unfaithful"  # marker file: this entry's value does not come back as stored


def _timed(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Adds the call's CPU time to the store's `cpu[method name]` (the farm's store cost)."""
    @functools.wraps(fn)
    def run(self: ResultStore, *args: Any, **kw: Any) -> Any:
        t0 = time.process_time()
        try:
            return fn(self, *args, **kw)
        finally:
            dt = time.process_time() - t0
            with self._lock:
                self.cpu[fn.__name__] += dt
    return run


class ResultStore:
    """The engine's `Graph.result_store` over a shared folder.

    `skip_types`: node types never stored (nodes that write files have side effects a
    cached value would skip; batch's own helper nodes). `skip_nodes`: node ids never stored
    (chunk evaluations see only part of their keys). `verify`: a value read back is served
    only if it hashes as the engine hashed the original, so a codec that loses anything
    (or a value whose hash is per-object) never serves a wrong result. The check is made
    on reading, where the value is decoded anyway: checking every put by decoding it
    again was a third of a fresh shot's store cost, for entries mostly never read. An
    entry that fails it is marked and is a miss from then on, without decoding."""

    def __init__(self, root: str | Path, skip_types: set[str] | None = None,
                 skip_nodes: set[str] | None = None, verify: bool = True,
                 max_bytes: int | None = None, files_ports: dict[str, list[str]] | None = None):
        self.root = Path(root)
        self.files_ports = dict(files_ports or {})  # writer type -> its `files` outputs
        self.verify = verify
        self.max_bytes = max_bytes  # the size cap (None: none); see eviction.py
        self._written = 0  # bytes this object put since it last checked the cap
        self.skip_types = set(skip_types or ())
        self.skip_nodes = set(skip_nodes or ())
        self.counts: dict[str, Counter[str]] = {}  # node -> hits/misses/puts/uncodable/unfaithful
        self.cpu: Counter[str] = Counter()  # method -> CPU seconds spent in it
        self._lock = threading.Lock()
        self._last_raw: tuple[Path | None, Any] = (None, None)  # get_output's last entry

    def _entry_dir(self, key: bytes) -> Path:
        h = key.hex()
        return self.root / "objects" / h[:2] / f"{h}{ENTRY_SUFFIX}"

    def _count(self, node: str, what: str) -> None:
        with self._lock:
            self.counts.setdefault(node, Counter())[what] += 1

    def _skipped(self, node: str, type_name: str) -> bool:
        return node in self.skip_nodes or type_name in self.skip_types

    @_timed
    def get(self, node: str, type_name: str, key: bytes
            ) -> tuple[dict[str, Any], dict[str, bytes], list[str]] | None:
        if self._skipped(node, type_name):
            return None
        folder = self._entry_dir(key)
        got = None if (folder / UNFAITHFUL).exists() else self._read(folder)
        if got is None or got[0].get("type") != type_name or not _warned(got[0]):
            self._count(node, "misses")
            return None
        doc, outputs = got
        hashes = {n: bytes.fromhex(h) for n, h in doc["hashes"].items()}
        if self.verify and not _hashes_match(outputs, hashes):
            self._unfaithful(node, folder)
            return None
        eviction.touch(folder)
        self._count(node, "hits")
        return outputs, hashes, list(doc["warnings"])

    def _read(self, folder: Path) -> tuple[dict[str, Any], Any] | None:
        """An entry, or None; an entry that is there but cannot be read (what a crash can
        leave of one that was not fsynced) is removed, so the next put writes it again."""
        got = read_entry(folder)
        if got is None and (folder / "entry.json").is_file():
            self._drop(folder)
        return got

    def _drop(self, folder: Path) -> None:
        """Take a damaged entry out in one rename (a reader sees it whole or not at all)."""
        with contextlib.suppress(OSError):
            (self.root / "tmp").mkdir(parents=True, exist_ok=True)
            dead = Path(tempfile.mkdtemp(prefix="damaged-", dir=self.root / "tmp"))
            os.rename(folder, dead / "entry")
            shutil.rmtree(dead, ignore_errors=True)

    def _unfaithful(self, node: str, folder: Path) -> None:
        self._count(node, "unfaithful")
        self._count(node, "misses")
        with contextlib.suppress(OSError):
            (folder / UNFAITHFUL).touch()

    @_timed
    def put(self, node: str, type_name: str, key: bytes, outputs: dict[str, Any],
            hashes: dict[str, bytes], warnings: Sequence[str] = ()) -> None:
        if self._skipped(node, type_name) or self.has(key):
            return
        body = {"type": type_name, "node": node, "key": key.hex(),
                "hashes": {n: h.hex() for n, h in hashes.items()},
                "warnings": [str(w) for w in warnings]}
        try:
            encoded = codec.encode(dict(outputs))
        except codec.Uncodable:
            self._count(node, "uncodable")
            return
        if write_entry(self._entry_dir(key), self.root / "tmp", body, None, encoded):
            self._count(node, "puts")
            self._grew(sum(a.nbytes for a in encoded[1]) + 1024)

    def _grew(self, n_bytes: int) -> None:
        """Check the cap once this process has added a tenth of it since the last check
        (a scan per put would cost more than the puts on a large store)."""
        with self._lock:
            self._written += n_bytes
            due = self.max_bytes is not None and \
                self._written > self.max_bytes * (1 - eviction.LOW_WATER)
            if due:
                self._written = 0
        if due:
            self.evict()

    def evict(self) -> dict[str, int]:
        """Least-recently-used entries out until the store is under its cap."""
        return eviction.evict(self.root, self.max_bytes)

    # --- writers: their files kept with their outputs, written again into a new folder ---
    @_timed
    def put_written(self, node: str, type_name: str, key: bytes, outputs: dict[str, Any],
                    hashes: dict[str, bytes], out_dir: str | Path,
                    warnings: Sequence[str] = ()) -> None:
        ports = self.files_ports.get(type_name)
        if not ports or node in self.skip_nodes or self.has(key):
            return
        got = written.collect(dict(outputs), ports, Path(out_dir))
        if got is None:
            self._count(node, "unplaceable")
            return
        plain, rels, blobs = got
        kept = {n: h for n, h in hashes.items() if n not in ports}  # paths differ per folder
        try:
            encoded = codec.encode({"outputs": plain, "files": blobs})
        except codec.Uncodable:
            self._count(node, "uncodable")
            return
        body = {"type": type_name, "node": node, "key": key.hex(), "written": rels,
                "hashes": {n: h.hex() for n, h in kept.items()},
                "warnings": [str(w) for w in warnings],
                "file_digests": [_digest(b) for b in blobs]}
        if write_entry(self._entry_dir(key), self.root / "tmp", body, None, encoded):
            self._count(node, "puts")
            self._grew(sum(b.nbytes for b in blobs) + 1024)

    @_timed
    def get_written(self, node: str, type_name: str, key: bytes, out_dir: str | Path
                    ) -> tuple[dict[str, Any], dict[str, bytes]] | None:
        from ..hashing import safe_hash

        ports = self.files_ports.get(type_name)
        if not ports or node in self.skip_nodes:
            return None
        folder = self._entry_dir(key)
        got = None if (folder / UNFAITHFUL).exists() else self._read(folder)
        if got is None or got[0].get("type") != type_name or "written" not in got[0] \
                or not _warned(got[0]):
            self._count(node, "misses")
            return None
        doc, value = got
        hashes = {n: bytes.fromhex(h) for n, h in doc["hashes"].items()}
        if self.verify and not _files_match(value["files"], doc.get("file_digests")):
            # raw bytes that are not what was stored: damage, not a codec's loss
            self._count(node, "damaged")
            self._count(node, "misses")
            self._drop(folder)
            return None
        if self.verify and not _hashes_match(value["outputs"], hashes):
            self._unfaithful(node, folder)
            return None
        outs = written.place(node, value["outputs"], ports, doc["written"], value["files"],
                             Path(out_dir))
        if outs is None:
            self._count(node, "misses")
            return None
        eviction.touch(folder)
        self._count(node, "hits")
        return outs, {**hashes, **{p: safe_hash(outs[p]) for p in ports}}, list(doc["warnings"])

    def has(self, key: bytes) -> bool:
        return (self._entry_dir(key) / "entry.json").is_file()

    @_timed
    def get_output(self, key: bytes, port: str, keys: list[int] | None = None
                   ) -> tuple[Any] | None:
        """One output of a stored node entry (a chunk's input; of a keyed one, `keys`
        only), without counting a hit."""
        folder = self._entry_dir(key)
        try:
            # a chunk task reads one entry once for its keys, then again for each piece of
            # its split's pool it takes: entries never change once written
            raw = self._last_raw[1] if self._last_raw[0] == folder else None
            if raw is None:
                raw = _read_raw_entry(folder)
                if raw is None:
                    return None
                self._last_raw = (folder, raw)
            value = codec.decode_part(raw[0]["value"], raw[1], port, keys)
            if self.verify and not _part_faithful(value, bytes.fromhex(raw[0]["hashes"][port]),
                                                  whole=keys is None):
                return None
            eviction.touch(folder)
            return (value,)
        except Exception:  # damaged or not there: the chunk fails, the shot recomputes
            return None

    def keys(self) -> list[str]:
        """Hex keys of every stored entry of this format version (for tests and
        `du`-style reports; eviction counts every version's)."""
        objects = self.root / "objects"
        if not objects.is_dir():
            return []
        n = len(ENTRY_SUFFIX)
        return sorted(p.name[:-n] for sub in objects.iterdir() for p in sub.iterdir()
                      if p.name.endswith(ENTRY_SUFFIX))

    # --- chunk results (per-key values of chunked keyed nodes) --------------------------
    @_timed
    def put_chunk(self, name: str, body: dict[str, Any], value: Any,
                  encoded: tuple[Any, list[np.ndarray]] | None = None) -> bool:
        with contextlib.suppress(FileExistsError):
            return write_entry(self.root / "chunks" / name, self.root / "tmp", body, value,
                               encoded)
        return False

    @_timed
    def get_chunk(self, name: str) -> tuple[dict[str, Any], Any] | None:
        return read_entry(self.root / "chunks" / name)

    def drop_chunks(self, prefix: str) -> None:
        """Delete the chunk inputs, results and claims named `prefix...` (one shot's split)."""
        folder = self.root / "chunks"
        for p in folder.glob(f"{prefix}.*") if folder.is_dir() else ():
            eviction.discard(p)

    def claim(self, name: str, who: str) -> bool:
        """Take the piece of work `name` for `who`: True when it is `who`'s, newly taken or
        taken by `who` before (a task run again after its worker was lost). The file is
        made with O_EXCL, which a shared file system makes atomic across machines too."""
        path = self.root / "chunks" / f"{name}.claim"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            try:
                return path.read_text(encoding="utf-8") == who
            except OSError:
                return False
        except OSError:  # a folder it cannot write: nobody takes it, the shot computes it
            return False
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(who)
        return True

    def claim_of(self, name: str) -> tuple[str, float] | None:
        """(who took the piece of work `name`, when: the claim file's time, epoch seconds);
        None while nobody has (or when the claim cannot be read)."""
        path = self.root / "chunks" / f"{name}.claim"
        try:
            return path.read_text(encoding="utf-8"), path.stat().st_mtime
        except OSError:
            return None

    # --- a chunk's inputs (what the region needs from outside it, one entry per source) -----
    def _input_dir(self, entry: str, source: str) -> Path:
        h = hashlib.blake2b(source.encode(), digest_size=8).hexdigest()
        return self.root / "chunks" / f"{entry}.in" / h

    @_timed
    def put_inputs(self, entry: str, values: dict[str, Any]) -> bool:
        """Store every value faithfully (decoded, it hashes as the original), or nothing
        usable: False when one cannot be (the shot is then not split)."""
        from ..hashing import Unhashable, value_hash

        for source, value in values.items():
            try:
                encoded = codec.encode(value)
                faithful = _faithful(encoded, {"v": value_hash(value)}, lambda v: {"v": v})
            except (codec.Uncodable, Unhashable):
                return False
            if not faithful:
                return False
            folder = self._input_dir(entry, source)
            if not folder.exists():
                write_entry(folder, self.root / "tmp", {"source": source}, None, encoded)
        return True

    @_timed
    def get_input(self, entry: str, source: str) -> tuple[Any] | None:
        got = read_entry(self._input_dir(entry, source))
        return None if got is None else (got[1],)
