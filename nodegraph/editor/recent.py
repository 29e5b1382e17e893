"""Recent files, kept in the user's config folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..fileio import atomic_write

FORMAT = "rotograph.recent"
VERSION = 1
LIMIT = 10


def config_dir() -> Path:
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "rotograph"


def cache_dir() -> Path:
    """The user's cache folder for rotograph (scratch files of interactive evaluation)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rotograph"


def recent_file() -> Path:
    return config_dir() / "recent.json"


def load_recent() -> list[Path]:
    try:
        data = json.loads(recent_file().read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        return []
    return [Path(p) for p in data.get("files", []) if isinstance(p, str)]


def add_recent(path: Path) -> list[Path]:
    path = path.resolve()
    files = [path] + [p for p in load_recent() if p != path]
    files = files[:LIMIT]
    try:
        recent_file().parent.mkdir(parents=True, exist_ok=True)
        atomic_write(recent_file(), json.dumps(
            {"format": FORMAT, "version": VERSION, "files": [str(p) for p in files]}, indent=1))
    except OSError:
        pass  # a read-only home must not stop the editor
    return files
