"""Atomic file writes, orphan temp files and file identity: the engine's contact with disk.

Every temp file is named `.<target name>.rg<pid>-<host>-<random><suffix>` beside its
target, so a later run can tell a temp file left by a killed process (same host, process
gone) from one another process is still writing, and remove only the first kind."""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

HOST = hashlib.blake2b(socket.gethostname().encode(), digest_size=4).hexdigest()
_TEMP = re.compile(r"^\..+\.rg(\d+)-([0-9a-f]{8})-[A-Za-z0-9_]+(\.[A-Za-z0-9]+)?$")
STALE_SECONDS = 24 * 3600  # another host's temp file this old is an orphan too


# --- paths a graph saved on Windows holds ---------------------------------------------

_WINDOWS_ROOT = re.compile(r"^(?:[A-Za-z]:|\\\\[^\\])")  # C:, C:\x, \\server\share


def windows_root(text: str) -> bool:
    """Whether a path names a Windows drive or share, which means nothing on POSIX."""
    return os.name != "nt" and bool(_WINDOWS_ROOT.match((text or "").strip()))


def posix_separators(text: str) -> str:
    """A path as this system reads it: `data\\cam01.mp4` from a graph saved on Windows
    is `data/cam01.mp4` here (a backslash in a file name is no one's intent on POSIX)."""
    return text.replace("\\", "/") if os.sep == "/" else text


def _temp_prefix(path: Path) -> str:
    return f".{path.name}.rg{os.getpid()}-{HOST}-"


NAME_MAX = 255  # bytes of one file or folder name (ext4, XFS, APFS; NTFS 255 UTF-16 units)


def longest_file_name() -> int:
    """Bytes of the longest file name an atomic write can place here: the temp file
    beside it holds the name inside its own prefix (pid, host) and mkstemp's 8 random
    characters and a suffix (up to 16 bytes allowed for)."""
    return NAME_MAX - len(os.fsencode(_temp_prefix(Path("")))) - 8 - 16


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _usual_mode(fd_or_path: int | str) -> None:
    """mkstemp makes 0600; a written file gets the mode the umask gives (render farms)."""
    mode = 0o666 & ~_umask()
    if isinstance(fd_or_path, int):
        os.fchmod(fd_or_path, mode)
    else:
        os.chmod(fd_or_path, mode)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w",
                encoding: str | None = "utf-8") -> Iterator[IO]:
    """Write to a temp file beside `path`, fsync, then rename over it.

    If the body raises, the temp file is removed and the previous file is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    binary = "b" in mode
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else encoding,
                       newline=None if binary else "\n") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
            _usual_mode(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write all of `data` atomically; returns the path."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)
    return Path(path)


def replace_best_effort(path: Path, text: str) -> None:
    """Write `text` beside `path`, then rename over it, without fsync; any OSError is
    ignored. For files a crash may lose but a reader must never see half-written (the
    batch's measured rates: relearnt by the next shot)."""
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}-{time.monotonic_ns()}")
        try:
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def temp_beside(path: Path) -> Path:
    """An empty temp file beside `path` with the same suffix (OpenCV and matplotlib pick
    the format from it), mode from the umask. The caller renames or removes it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=path.suffix or ".tmp",
                               dir=path.parent)
    try:
        _usual_mode(fd)
    finally:
        os.close(fd)
    return Path(tmp)


def fsync_file(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def fsync_dir(folder: Path) -> None:
    """Make a rename into `folder` durable (a crash after `os.replace` could otherwise
    lose it: the file then reads as the previous one). Best effort: a file system or OS
    that cannot open or sync a folder (Windows) keeps the rename without it."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike) -> Iterator[Path]:
    """A temp path beside `path` for writers that want a file name; renamed over `path`
    when the body succeeds, removed when it fails."""
    path = Path(path)
    tmp = temp_beside(path)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_orphan_temp(path: Path, now: float | None = None) -> bool:
    """A temp file of ours whose writer is gone (this host) or that is stale (any host)."""
    m = _TEMP.match(path.name)
    if m is None:
        return False
    pid, host = int(m.group(1)), m.group(2)
    if host == HOST and pid != os.getpid():
        return not _alive(pid)
    try:
        age = (now or time.time()) - path.stat().st_mtime
    except OSError:
        return False
    return host != HOST and age > STALE_SECONDS


def clean_orphan_temps(folder: str | os.PathLike, recursive: bool = True) -> list[Path]:
    """Remove the temp files killed writers left in `folder`; returns what was removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    walk = os.walk(folder) if recursive else [(str(folder), [], os.listdir(folder))]
    now = time.time()
    for root, _dirs, names in walk:
        for name in names:
            p = Path(root) / name
            if name.startswith(".") and is_orphan_temp(p, now):
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed


class UnreadableFile(ValueError):
    """A file that must not be read whole: a device or pipe, or larger than its kind
    can be. The message names the file."""


MiB = 2**20


def check_regular(path: str | os.PathLike, what: str = "file") -> os.stat_result:
    """stat of `path`, refusing devices, pipes and folders (`/dev/zero` never ends)."""
    import stat as stat_mod

    st = os.stat(path)
    if not stat_mod.S_ISREG(st.st_mode):
        kind = "a folder" if stat_mod.S_ISDIR(st.st_mode) else "not a regular file"
        raise UnreadableFile(f"{path}: {kind}; a {what} must be a file")
    return st


def read_bounded(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """All bytes of a regular file of at most `limit` bytes (UnreadableFile otherwise);
    OSError (not found, no permission) passes through for the caller to word."""
    st = check_regular(path, what)
    if st.st_size > limit:
        raise UnreadableFile(f"{path}: {st.st_size / MiB:.1f} MiB is larger than a {what} "
                             f"may be ({limit / MiB:.0f} MiB)")
    with open(path, "rb") as fh:
        # read(n) allocates n bytes up front: size the read by the stat, not the limit
        data = fh.read(min(limit, st.st_size) + 1)
        if len(data) > st.st_size:  # it grew since the stat
            data += fh.read(limit + 1 - len(data))
    if len(data) > limit:
        raise UnreadableFile(f"{path}: larger than a {what} may be ({limit / MiB:.0f} MiB)")
    return data


def read_bounded_text(path: str | os.PathLike, limit: int, what: str = "file",
                      errors: str = "strict") -> str:
    try:
        return read_bounded(path, limit, what).decode("utf-8", errors)
    except UnicodeDecodeError as exc:
        raise UnreadableFile(f"{path}: not UTF-8 text (byte {exc.start}); is it a "
                             f"{what}?") from None


def file_identity(path: str | os.PathLike) -> tuple[str, int, int] | None:
    """(absolute path, size, mtime_ns) — how big files are keyed, never by content."""
    if not path:
        return None
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return (str(p.absolute()), -1, -1)
    return (str(p.resolve()), st.st_size, st.st_mtime_ns)
