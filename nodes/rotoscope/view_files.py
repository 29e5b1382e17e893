"""Named views' footage from one param: a glob, a folder of videos or one file, each view
named by its file stem (cam01.mp4 -> cam01), as detect_pose, sync and inbetween take it."""

from __future__ import annotations

import glob
from pathlib import Path

from nodegraph import NodeError

VIDEO_EXTS = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm")


def video_paths(spec: str) -> dict[str, Path]:
    """View name (file stem) -> path, from a glob, a folder of videos or one file."""
    if not spec:
        raise NodeError("no videos: give `videos` as a glob (videos/*.mp4) or a folder")
    p = Path(spec)
    if p.is_dir():
        paths = sorted(q for q in p.iterdir() if q.suffix.lower() in VIDEO_EXTS)
        if not paths:
            raise NodeError(f"videos: no video files ({', '.join(VIDEO_EXTS)}) in {p}")
    elif any(c in spec for c in "*?["):
        paths = sorted(Path(h) for h in glob.glob(spec))
        if not paths:
            raise NodeError(f"videos: no file matches {spec}")
    elif not p.exists():
        raise NodeError(f"videos: file not found: {spec}")
    else:
        paths = [p]
    names: dict[str, Path] = {}
    for q in paths:
        if q.stem in names:
            raise NodeError(f"videos: two views named {q.stem!r} ({names[q.stem]}, {q}); "
                            "view names are file stems and must differ")
        names[q.stem] = q
    return names
