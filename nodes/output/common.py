"""What every export node shares: where files go, whose files may be overwritten, atomic
writes with a record of what was written.

Ownership: each folder we write into holds a manifest `.rotograph-outputs.json`
(`{"format": "rotograph.outputs", "version": 1, "files": {name: {"size", "blake2b",
"node", "written"}}}`). An existing file may be replaced only when the manifest says we
wrote exactly these bytes (or the file carries our signature: a glTF whose
asset.generator is "rotograph", a POV-Ray file whose first line is our header comment);
anything else needs the node's `overwrite` param. A file we wrote and the user then
edited counts as theirs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from nodegraph import NodeError, Param, file_identity
from nodegraph.fileio import atomic_write

MANIFEST = ".rotograph-outputs.json"
MANIFEST_FORMAT, MANIFEST_VERSION = "rotograph.outputs", 1
SIGNATURE = "rotograph"  # appears in the first line / generator field of our own files

OVERWRITE_PARAM = Param("overwrite", "bool", False,
                        doc="replace files that rotograph did not write (or that were edited)")


def filename_param(default: str = "", doc: str = "") -> Param:
    return Param("filename", "str", default, widget="file",
                 doc=doc or "file name under the output folder (--out); empty = <node id>; "
                            "an absolute path is used as it is")


# --- where ---------------------------------------------------------------------------

def output_path(out_dir: str | Path, node_id: str, filename: str, ext: str) -> Path:
    """The file a node writes: `filename` under `out_dir` (default `<node id><ext>`).

    A relative name may not climb out of `out_dir`; an absolute one is the user's choice.
    A name without a suffix gets `ext`."""
    name = (filename or "").strip() or f"{node_id}{ext}"
    p = Path(name).expanduser()
    if not p.suffix:
        p = p.with_name(p.name + ext)
    if p.is_absolute():
        return p
    base = Path(out_dir).resolve()
    full = (base / p).resolve()
    if base != full and base not in full.parents:
        raise NodeError(f"output {name!r} leaves the output folder {base}")
    return full


def ctx_output_path(ctx: Any, filename: str, ext: str) -> Path:
    return output_path(ctx.out_dir, ctx.node_id, filename, ext)


# --- whose ---------------------------------------------------------------------------

def _digest(path: Path) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(folder: Path) -> dict[str, dict[str, Any]]:
    try:
        doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT \
            or not isinstance(doc.get("version"), int) or doc["version"] > MANIFEST_VERSION:
        return {}  # unknown or newer: trust nothing in it
    files = doc.get("files")
    return files if isinstance(files, dict) else {}


def _gltf_generator(path: Path) -> str | None:
    """asset.generator of a .gltf or .glb file, None when it cannot be read."""
    import struct

    try:
        raw = path.read_bytes()
        if path.suffix.lower() == ".glb":
            if raw[:4] != b"glTF" or len(raw) < 20:
                return None
            (length,) = struct.unpack_from("<I", raw, 12)
            raw = raw[20:20 + length]
        doc = json.loads(raw.decode("utf-8"))
        return str(doc.get("asset", {}).get("generator"))
    except (OSError, ValueError, UnicodeDecodeError, AttributeError, struct.error):
        return None


def _has_signature(path: Path) -> bool:
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        return _gltf_generator(path) == SIGNATURE
    if suffix in (".pov", ".inc", ".ini"):
        try:
            with open(path, "rb") as fh:
                first = fh.readline(4096)
        except OSError:
            return False
        return first.startswith(b"; " + SIGNATURE.encode()) \
            or first.startswith(b"// " + SIGNATURE.encode())
    return False


def written_by_us(path: str | Path) -> bool:
    """True when `path` does not exist or holds bytes rotograph wrote."""
    path = Path(path)
    if not path.exists():
        return True
    entry = read_manifest(path.parent).get(path.name)
    if isinstance(entry, dict):
        try:
            if entry.get("size") == path.stat().st_size and entry.get("blake2b") == _digest(path):
                return True
        except OSError:
            return False
        return False  # we wrote it once, the user changed it since: theirs now
    return _has_signature(path)


def guard_overwrite(paths: list[Path], overwrite: bool) -> None:
    """Refuse (NodeError) before anything is written if any path is someone else's."""
    if overwrite:
        return
    foreign = [str(p) for p in paths if not written_by_us(p)]
    if foreign:
        raise NodeError("refusing to overwrite file(s) rotograph did not write: "
                        + ", ".join(foreign) + " (set overwrite to replace them)")


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    try:
        import fcntl
    except ImportError:  # no flock (Windows): writers in one folder are rare there
        yield
        return
    with open(folder / (MANIFEST + ".lock"), "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def record_written(paths: list[Path], node_id: str) -> None:
    """Add the files to their folders' manifests (after they were written)."""
    by_folder: dict[Path, list[Path]] = {}
    for p in paths:
        by_folder.setdefault(p.parent, []).append(p)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    for folder, ps in by_folder.items():
        with _locked(folder):
            files = read_manifest(folder)
            for p in ps:
                files[p.name] = {"size": p.stat().st_size, "blake2b": _digest(p),
                                 "node": node_id, "written": stamp}
            doc = {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "files": files}
            atomic_write(folder / MANIFEST, json.dumps(doc, indent=1, sort_keys=True) + "\n")


# --- writing -------------------------------------------------------------------------

def write_files(files: Mapping[Path, bytes | str], node_id: str, overwrite: bool = False,
                report: Callable[[int, int, str], None] | None = None) -> list[str]:
    """Check ownership of every target, then write each atomically and record it.

    Returns the written paths as strings (a node's `files` output)."""
    paths = [Path(p) for p in files]
    guard_overwrite(paths, overwrite)
    for k, p in enumerate(paths):
        if report:
            report(k, len(paths), f"writing {p.name}")
        atomic_write(p, files[p])
    record_written(paths, node_id)
    if report:
        report(len(paths), len(paths), "written")
    return [str(p) for p in paths]


@contextlib.contextmanager
def atomic_target(path: Path) -> Iterator[Path]:
    """A temp path beside `path` (same suffix, so tools like OpenCV pick the format) for
    writers that want a file name; renamed over `path` when the body succeeds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


# --- caching -------------------------------------------------------------------------

# The engine re-checks a node's fingerprint on every evaluation, but the fingerprint sees
# only params, not ctx.out_dir. So each export remembers the identities of the files it
# last wrote for a param set; its fingerprint is a generation number that goes up when
# those files were deleted or changed since, so the node writes them again (once).
_LAST_WRITTEN: dict[str, tuple[int, tuple]] = {}


def _params_key(type_name: str, params: Mapping[str, Any]) -> str:
    return type_name + json.dumps(dict(params), sort_keys=True, default=str)


def remember_written(type_name: str, params: Mapping[str, Any], paths: list[str]) -> None:
    key = _params_key(type_name, params)
    gen = _LAST_WRITTEN.get(key, (0, ()))[0]
    _LAST_WRITTEN[key] = (gen, tuple(file_identity(p) for p in paths))


def written_fingerprint(type_name: str) -> Callable[[Mapping[str, Any]], Any]:
    def fingerprint(params: Mapping[str, Any]) -> Any:
        key = _params_key(type_name, params)
        gen, idents = _LAST_WRITTEN.get(key, (0, ()))
        now = tuple(file_identity(i[0]) for i in idents if i)
        if now != idents:
            gen += 1
            _LAST_WRITTEN[key] = (gen, now)
        return gen

    return fingerprint
