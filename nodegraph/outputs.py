"""The one write path for every file a node writes: where it may go, whose files may be
replaced, and how it lands (all of a node's files, atomically, recorded).

Where: a file name is taken under the output folder (`--out`); a name that climbs out of
it (`..`, a symlink) is refused, and so is an absolute or `~` path unless the person
running the graph allowed it (`rotograph run --allow-outside`): a graph file from
someone else must not be able to write anywhere the process can.

Whose: each folder we write into holds a manifest `.rotograph-outputs.json`
(`{"format": "rotograph.outputs", "version": 1, "files": {name: {"size", "blake2b",
"node", "written"[, "pending"]}}}`). An existing file may be replaced only when the
manifest says we wrote exactly these bytes, or the node recognises the file as its own
(a signature); anything else needs the node's `overwrite` param. A file we wrote and the
user then edited counts as theirs. The digest of a file is recorded as `pending` before
it is renamed into place, so a crash between the rename and the record does not make
the re-run refuse its own file.

How: every file is written to a temp file beside its target (mode from the umask), then
all of a node's files are renamed into place together; a failure before that leaves the
previous files untouched. One run at a time writes into a folder (`run_lock`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from .errors import NodeError, NodeGraphError
from .fileio import (
    NAME_MAX,
    atomic_write,
    clean_orphan_temps,
    fsync_dir,
    fsync_file,
    longest_file_name,
    posix_separators,
    temp_beside,
    windows_root,
)
from .params import short_repr

MANIFEST = ".rotograph-outputs.json"
MANIFEST_FORMAT, MANIFEST_VERSION = "rotograph.outputs", 1
LOCK = ".rotograph.lock"
MAX_MANIFEST_BYTES = 64 * 1024 * 1024

Recognise = Callable[[Path], bool]  # a node's test for "this file carries our signature"
Report = Callable[[int, int, str], None]


# --- where ---------------------------------------------------------------------------

_BAD_NAME = re.compile(r"[\x00-\x1f\x7f]")


def output_name(filename: str) -> str:
    """An output name as this system reads it: a graph saved on Windows writes
    `renders\\walk.bvh`, which here is `renders/walk.bvh`."""
    return posix_separators((filename or "").strip())


def is_output_name(param: Any) -> bool:
    """Whether a declared param is a file name the node writes under --out: a `str` param
    with the `file` widget (the files a node reads are `path` params)."""
    return getattr(param, "type", None) == "str" and getattr(param, "widget", None) == "file"


_DEVICES = re.compile(r"(CON|PRN|AUX|NUL|COM[0-9]|LPT[0-9]|CONIN\$|CONOUT\$)", re.I)


def windows_device(part: str) -> bool:
    """Whether a path component is a Windows device name (`NUL`, `con.bvh`, `Aux .glb`):
    Windows takes the name before the first dot, trailing spaces dropped, as the device."""
    return bool(_DEVICES.fullmatch(part.split(".", 1)[0].rstrip(" ")))


def output_name_problem(filename: str) -> tuple[bool, str] | None:
    """Why an output name is not a plain name under the output folder, as (outside, why):
    `outside` names one that `--allow-outside` allows; None when the name is plain. What
    `output_path` refuses, said by `rotograph check` before anything runs."""
    name = output_name(filename)
    if _BAD_NAME.search(name):
        return False, f"output file name {name!r} holds control characters"
    if windows_root(filename):
        return False, (f"output {filename!r} is a Windows path (a drive or a network "
                       "share): give a name under the output folder (--out)")
    parts = name.split("/")
    mine = not (name.startswith("~") or Path(name).is_absolute())  # not the user's place
    reserved = [c for c in parts if windows_device(c)] if mine else []
    if reserved:  # a file (or folder) a studio's Windows machines cannot open or delete
        return False, (f"output {filename!r}: {reserved[0]!r} is a name Windows reserves "
                       "for a device (CON, PRN, AUX, NUL, COM0-9, LPT0-9, whatever the "
                       "extension), which Windows machines sharing the output folder "
                       "cannot open: give another name")
    if name and parts[-1] in ("", ".", ".."):  # was "PosixPath('.') has an empty name"
        return False, (f"output {filename!r} names a folder, not a file: give a file name "
                       "(renders/walk.bvh), or leave it empty for the node's own")
    most = [NAME_MAX] * (len(parts) - 1) + [longest_file_name()]
    long = [(c, m) for c, m in zip(parts, most, strict=True) if len(os.fsencode(c)) > m]
    if long:  # said before the node runs, not as the OS's "File name too long" after it
        (part, m), = long[:1]
        return False, (f"output file name {short_repr(part, 40)} is "
                       f"{len(os.fsencode(part))} bytes long; at most {m} fit (a name is at "
                       f"most {NAME_MAX} bytes, and the temp file a write makes beside it "
                       "holds the name too)")
    if name.startswith("~") or Path(name).is_absolute():
        return True, f"output {filename!r} is outside the output folder"
    if os.path.normpath(name).split(os.sep)[0] == "..":
        return True, f"output {filename!r} leaves the output folder"
    return None


def output_name_problems(node: Any, allow_outside: bool = False
                         ) -> list[tuple[str, bool, str]]:
    """(param, outside, why) for each output name among a node's params (`is_output_name`) that
    its writer would refuse once it ran (`output_name_problem`); names outside the output
    folder only unless `allow_outside`. What `rotograph check` lists and what `run` and
    `batch` refuse before anything is evaluated, not after the solve."""
    out = []
    for p in node.type.params:
        value = node.params.get(p.name)
        bad = output_name_problem(value) if is_output_name(p) and isinstance(value, str) \
            else None
        if bad is None and is_output_name(p) and isinstance(value, str):
            bad = _suffix_problem(value, getattr(p, "suffixes", None))
        if bad is not None and not (allow_outside and bad[0]):
            out.append((p.name, *bad))
    return out


def _suffix_problem(filename: str, suffixes: tuple[str, ...] | None) -> tuple[bool, str] | None:
    """A name whose suffix the writer does not write (as `output_path` refuses it); a name
    without one gets the writer's own."""
    suffix = Path(output_name(filename)).suffix.lower()
    if not suffixes or not suffix or suffix in suffixes:
        return None
    return False, (f"output file name {Path(output_name(filename)).name!r}: this writes "
                   f"{' or '.join(suffixes)} files, so the name must end in "
                   f"{' or '.join(suffixes)} (or leave it empty for the node's own)")


def _writing(nodes: Mapping[str, Any]) -> Iterator[tuple[str, Any]]:
    """The nodes that will run: muted and bypassed nodes write nothing, placeholders run
    not at all."""
    return ((nid, node) for nid, node in nodes.items()
            if node.type is not None and not (node.mute or node.bypass))


def output_name_clashes(nodes: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """(node, param, why) for each output name that another node of the graph gives too,
    or one differing from it only in letter case (one file on SMB, macOS, Windows): the
    second writer's refusal (`Outputs._claim`) said before anything runs. Names without
    a suffix get their writer's own and are left to it."""
    first: dict[str, tuple[str, str, str]] = {}
    out = []
    for nid, node in _writing(nodes):
        for p in node.type.params:
            value = node.params.get(p.name)
            name = output_name(value) if is_output_name(p) and isinstance(value, str) else ""
            if not Path(name).suffix or output_name_problem(value) is not None:
                continue
            key = os.path.normpath(name).casefold()
            other = first.setdefault(key, (nid, p.name, name))
            if other[0] != nid:
                case = "" if other[2] == name else (
                    f" as {other[2]!r}, which differs only in letter case (one file on a "
                    "case-insensitive file system: SMB, macOS, Windows)")
                out.append((nid, p.name, f"output {name!r} is also written by "
                            f"{other[0]}.{other[1]}{case}: give each writer its own file "
                            "name (one would silently replace the other)"))
    return out


def refused_output_names(nodes: Mapping[str, Any], allow_outside: bool = False
                         ) -> list[tuple[str, str, bool, str]]:
    """(node, param, outside, why) of `output_name_problems` for every node of a graph
    that will run, and the names two writers give (`output_name_clashes`). What
    `rotograph run` and `batch` stop on before evaluating."""
    return [(nid, *bad) for nid, node in _writing(nodes)
            for bad in output_name_problems(node, allow_outside)] + \
        [(nid, name, False, why) for nid, name, why in output_name_clashes(nodes)]


def check_out_dir(out_dir: str | os.PathLike) -> Path:
    """The output folder, resolved; a clear error when it names a file."""
    root = Path(out_dir).expanduser().resolve()
    if root.exists() and not root.is_dir():
        raise NodeGraphError(f"output folder {root} is a file, not a folder: give --out a "
                             "folder (it is created when missing)")
    return root


def output_path(out_dir: str | os.PathLike, node_id: str, filename: str, ext: str,
                suffixes: tuple[str, ...] | None = None, allow_outside: bool = False) -> Path:
    """The file a node writes: `filename` under `out_dir` (default `<node id><ext>`).

    A name without a suffix gets `ext`; `suffixes` (lower case, with the dot) are the ones
    this writer produces, anything else is refused rather than written under a misleading
    name (PNG bytes in a `.mp4`)."""
    raw = (filename or "").strip()
    name = output_name(raw) or f"{node_id}{ext}"
    bad = output_name_problem(raw)
    if bad is not None and not bad[0]:  # no meaning here, --allow-outside or not
        raise NodeError(bad[1])
    p = Path(name)
    if not p.suffix:
        p = p.with_name(p.name + ext)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise NodeError(f"output file name {p.name!r}: this writes "
                        f"{' or '.join(suffixes)} files, so the name must end in "
                        f"{' or '.join(suffixes)} (or leave it empty for <node id>{ext})")
    base = check_out_dir(out_dir)
    if name.startswith("~") or p.is_absolute():
        if not allow_outside:
            raise NodeError(f"output {name!r} is outside the output folder {base}: give a "
                            "name under it, or run with --allow-outside to allow this")
        return p.expanduser().resolve()
    full = (base / p).resolve()
    if base != full and base not in full.parents:
        if not allow_outside:
            raise NodeError(f"output {name!r} leaves the output folder {base} "
                            "(run with --allow-outside to allow this)")
    return full


# --- whose ---------------------------------------------------------------------------

def digest_file(path: Path) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(folder: Path) -> dict[str, dict[str, Any]]:
    try:
        p = folder / MANIFEST
        if p.stat().st_size > MAX_MANIFEST_BYTES:
            return {}
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT \
            or not isinstance(doc.get("version"), int) or doc["version"] > MANIFEST_VERSION:
        return {}  # unknown or newer: trust nothing in it
    files = doc.get("files")
    return files if isinstance(files, dict) else {}


def _matches(entry: Any, size: int, digest: Callable[[], str]) -> bool:
    return isinstance(entry, dict) and entry.get("size") == size \
        and entry.get("blake2b") == digest()


def written_by_us(path: str | os.PathLike, recognise: Recognise | None = None) -> bool:
    """True when `path` does not exist or holds bytes rotograph wrote."""
    path = Path(path)
    if not path.exists():
        return True
    if not path.is_file():
        return False  # a folder or device where a file should go: never ours to replace
    entry = read_manifest(path.parent).get(path.name)
    if isinstance(entry, dict):
        try:
            size = path.stat().st_size
            cached: list[str] = []

            def digest() -> str:
                if not cached:
                    cached.append(digest_file(path))
                return cached[0]

            return _matches(entry, size, digest) or _matches(entry.get("pending"), size, digest)
        except OSError:
            return False
        # we wrote it once, the user changed it since: theirs now
    return bool(recognise and recognise(path))


def guard_overwrite(paths: list[Path], overwrite: bool, recognise: Recognise | None = None
                    ) -> None:
    """Refuse (NodeError) before anything is written if any path is someone else's."""
    foreign = [p for p in paths if p.exists() and not p.is_file()]
    if foreign:
        raise NodeError("cannot write over folder(s) or special file(s): "
                        + ", ".join(map(str, foreign)))
    if overwrite:
        return
    foreign = [p for p in paths if not written_by_us(p, recognise)]
    if foreign:
        raise NodeError("refusing to overwrite file(s) rotograph did not write: "
                        + ", ".join(map(str, foreign)) + " (set overwrite to replace them)")


@contextlib.contextmanager
def _flocked(path: Path, blocking: bool = True) -> Iterator[Any]:
    try:
        import fcntl
    except ImportError:  # no flock (Windows): writers in one folder are rare there
        yield None
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        try:
            yield fh
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _update_manifest(folder: Path, update: Callable[[dict[str, Any]], None]) -> None:
    with _flocked(folder / (MANIFEST + ".lock")):
        files = read_manifest(folder)
        update(files)
        doc = {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "files": files}
        atomic_write(folder / MANIFEST, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def _by_folder(paths: list[Path]) -> dict[Path, list[Path]]:
    out: dict[Path, list[Path]] = {}
    for p in paths:
        out.setdefault(p.parent, []).append(p)
    return out


def record_written(paths: list[Path], node_id: str) -> None:
    """Add the files (already in place) to their folders' manifests."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    for folder, ps in _by_folder(paths).items():
        def update(files: dict[str, Any], ps: list[Path] = ps) -> None:
            for p in ps:
                files[p.name] = {"size": p.stat().st_size, "blake2b": digest_file(p),
                                 "node": node_id, "written": stamp}
        _update_manifest(folder, update)


# --- how -----------------------------------------------------------------------------

class Outputs:
    """One node's files for one evaluation: written to temp files, then moved into place
    together when the `with` body succeeds (removed when it fails).

        with ctx.outputs(params["overwrite"]) as out:
            out.put(out.path(params["filename"], ".bvh", (".bvh",)), text)
        return {"files": out.files}
    """

    def __init__(self, out_dir: str | os.PathLike, node_id: str, overwrite: bool = False,
                 allow_outside: bool = False, recognise: Recognise | None = None,
                 report: Report | None = None):
        self.out_dir, self.node_id = out_dir, node_id
        self.overwrite, self.allow_outside = overwrite, allow_outside
        self.recognise, self.report = recognise, report
        self._temps: dict[Path, Path] = {}  # target -> temp
        self.files: list[str] = []

    def path(self, filename: str, ext: str, suffixes: tuple[str, ...] | None = None) -> Path:
        return output_path(self.out_dir, self.node_id, filename, ext, suffixes,
                           self.allow_outside)

    def _claim(self, path: Path) -> Path:
        path = Path(path)
        if path in self._temps:
            raise NodeError(f"{self.node_id} writes {path} twice")
        other = _claim_in_run(path, self.node_id)
        if other is not None:
            owner, theirs = other
            same = "" if theirs == path else (
                f" as {theirs.name!r}, which differs only in letter case: one file on a "
                "case-insensitive file system (SMB, macOS, Windows)")
            raise NodeError(f"{path.name} is also written by node {owner!r} in this run{same}: "
                            "give each writer its own file name (one would silently replace "
                            "the other)")
        guard_overwrite([path], self.overwrite, self.recognise)
        tmp = temp_beside(path)
        self._temps[path] = tmp
        return tmp

    def put(self, path: Path, data: bytes | str) -> Path:
        """Write `data` (text is UTF-8) for `path`; it lands when the block ends."""
        tmp = self._claim(path)
        raw = data.encode("utf-8") if isinstance(data, str) else data
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        return path

    def temp(self, path: Path) -> Path:
        """A temp file name (same suffix) for writers that want a name (OpenCV, matplotlib)."""
        return self._claim(path)

    def put_many(self, files: Mapping[Path, bytes | str]) -> None:
        """Check every target first, so one foreign file stops the node before any writing."""
        guard_overwrite([Path(p) for p in files], self.overwrite, self.recognise)
        for k, (p, data) in enumerate(files.items()):
            if self.report:
                self.report(k, len(files), f"writing {Path(p).name}")
            self.put(Path(p), data)

    def commit(self) -> list[str]:
        targets = list(self._temps)
        for tmp in self._temps.values():
            if tmp.stat().st_size:
                fsync_file(tmp)
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        entries = {t: {"size": tmp.stat().st_size, "blake2b": digest_file(tmp),
                       "node": self.node_id, "written": stamp}
                   for t, tmp in self._temps.items()}
        for folder, ts in _by_folder(targets).items():
            def pending(files: dict[str, Any], ts: list[Path] = ts) -> None:
                for t in ts:
                    old = files.get(t.name)
                    files[t.name] = {**(old if isinstance(old, dict) else {}),
                                     "pending": entries[t]}
            _update_manifest(folder, pending)
        for t, tmp in self._temps.items():
            os.replace(tmp, t)
        for folder in _by_folder(targets):
            fsync_dir(folder)
        self._temps.clear()
        for folder, ts in _by_folder(targets).items():
            def final(files: dict[str, Any], ts: list[Path] = ts) -> None:
                for t in ts:
                    files[t.name] = entries[t]
            _update_manifest(folder, final)
        self.files = [str(t) for t in targets]
        if self.report:
            self.report(len(targets), len(targets), "written")
        return self.files

    def discard(self) -> None:
        for tmp in self._temps.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        self._temps.clear()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.discard()
                raise
        else:
            self.discard()


def write_files(files: Mapping[Path, bytes | str], node_id: str, overwrite: bool = False,
                report: Report | None = None, recognise: Recognise | None = None) -> list[str]:
    """Write files that are already at their final paths (no folder rules): check
    ownership of every target, then write all atomically and record them."""
    with Outputs("/", node_id, overwrite, allow_outside=True, recognise=recognise,
                 report=report) as out:
        out.put_many(files)
    return out.files


# --- one run per folder --------------------------------------------------------------

_held: dict[Path, int] = {}
_held_guard = threading.Lock()
_cleaned: set[Path] = set()
# per held folder: the file's name case-folded -> (the node writing it, the file)
_claims: dict[Path, dict[str, tuple[str, Path]]] = {}


def _claim_in_run(path: Path, node_id: str) -> tuple[str, Path] | None:
    """(the other node, the file it claimed) when another node already wrote `path`
    during this run, or a name differing from it only in letter case (None: free, or no
    run holds a folder above it)."""
    with _held_guard:
        for root, claims in _claims.items():
            if root == path.parent or root in path.parents:
                owner = claims.setdefault(str(path).casefold(), (node_id, path))
                return None if owner[0] == node_id else owner
    return None


def _try_lock(path: Path) -> Any:
    """The open lock file, held; None without flock; BlockingIOError when taken."""
    try:
        import fcntl
    except ImportError:
        return None
    fh = open(path, "a+")  # noqa: SIM115 - held for the whole run
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BaseException:
        fh.close()
        raise
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
    fh.flush()
    return fh


@contextlib.contextmanager
def run_lock(out_dir: str | os.PathLike) -> Iterator[Path]:
    """Hold the output folder for one evaluation: a second process writing into the same
    folder is refused with a clear error (not a mixed set of files); re-entrant within a
    process. Temp files left in the folder by killed runs are removed once."""
    root = check_out_dir(out_dir)
    with _held_guard:
        nested = root in _held
        _held[root] = _held.get(root, 0) + 1
    if nested:
        try:
            yield root
        finally:
            with _held_guard:
                _held[root] -= 1
        return
    with _held_guard:
        _claims[root] = {}
    try:
        root.mkdir(parents=True, exist_ok=True)
        fh = _try_lock(root / LOCK)
    except BlockingIOError:
        with _held_guard:
            del _held[root]
            _claims.pop(root, None)
        holder = ""
        with contextlib.suppress(OSError):
            holder = (root / LOCK).read_text(encoding="utf-8", errors="replace")[:200].strip()
        raise NodeGraphError(f"another rotograph run ({holder or 'unknown process'}) is "
                             f"writing into {root}: wait for it to finish or use another "
                             "--out") from None
    except OSError as exc:
        with _held_guard:
            del _held[root]
            _claims.pop(root, None)
        raise NodeGraphError(f"cannot read or write the output folder {root}: "
                             f"{exc.strerror or exc}") from None
    except BaseException:
        with _held_guard:
            del _held[root]
            _claims.pop(root, None)
        raise
    try:
        if root not in _cleaned:
            clean_orphan_temps(root)
            _cleaned.add(root)
        yield root
    finally:
        with _held_guard:
            del _held[root]
            _claims.pop(root, None)
        if fh is not None:
            with contextlib.suppress(OSError):
                fh.truncate(0)  # the holder line is for a refused run to quote; empty at rest
            fh.close()  # closing releases the flock
