"""One batch per output folder: `OUT/.rotograph-batch.lock`, held for the whole batch.

Two batches writing one `--out` would race on its manifest and on the shots' folders, so
the second is refused at once with who holds the folder (host, pid, start time). The lock
is an OS file lock (`flock`): it goes away with the process that held it, so a killed
batch never leaves a stale lock behind. The file itself stays (it is tiny) and names the
last holder. Kept separate so the run-wide output lock of `rotograph run` can replace it."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from ..errors import NodeGraphError

LOCK_NAME = ".rotograph-batch.lock"


class OutputLocked(NodeGraphError):
    """Another batch is writing into this output folder."""


def _holder(fh: object) -> str:
    try:
        fh.seek(0)  # type: ignore[attr-defined]
        info = json.loads(fh.read() or "{}")  # type: ignore[attr-defined]
        return (f"host {info.get('host', '?')}, pid {info.get('pid', '?')}, "
                f"since {info.get('started', '?')}")
    except (OSError, ValueError):
        return "an unknown process"


@contextlib.contextmanager
def batch_lock(out: Path) -> Iterator[Path]:
    """Hold `out`'s batch lock, or raise OutputLocked naming the batch that holds it."""
    try:
        import fcntl
    except ImportError:  # no flock (Windows): one batch per folder is then the user's job
        yield out / LOCK_NAME
        return
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    with open(path, "a+", encoding="utf-8") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputLocked(f"{out}: another batch is writing here ({_holder(fh)}); "
                               "wait for it to finish or choose another --out") from None
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                 "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}))
            fh.flush()
            yield path
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
