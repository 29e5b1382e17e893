"""Named views' footage from one param: a glob, a folder of videos or one file, each view
named by its file stem (cam01.mp4 -> cam01), as detect_pose, sync and inbetween take it.
A view may be an image sequence instead: a folder of numbered pictures, named by the
folder (shoot/cam01/frame.1001.png ... -> cam01)."""

from __future__ import annotations

import glob
from pathlib import Path

from nodegraph import NodeError

from .video_source import IMAGE_EXTS, VIDEO_EXTS, FootageError, check_name, folder_problem


def _is_sequence_folder(p: Path) -> bool:
    try:
        return p.is_dir() and any(q.suffix.lower() in IMAGE_EXTS for q in p.iterdir())
    except OSError:
        return False


def _view_name(q: Path) -> str:
    """A view's name: a file's stem, a folder of pictures' name (`cam01.mp4/` of
    pictures, named like the video it was made from, is view cam01)."""
    return q.stem if not q.is_dir() or q.suffix.lower() in VIDEO_EXTS else q.name


def _video_named_folders(paths: list[Path]) -> None:
    """Refuse a folder named like a video that holds no pictures (`cam04.mp4/` holding
    the video unpacked from an archive): it was taken as a view, then failed to open."""
    for q in paths:
        bad = folder_problem(str(q)) if q.is_dir() else None
        if bad is not None:
            raise NodeError(f"videos: {bad}")


def _other_case(spec: str) -> str:
    """What a glob matching nothing would match in another letter case (a phone's or a
    GoPro's `.MP4` under `*.mp4`: globs are case-sensitive here), as advice; else ""."""
    import fnmatch

    p = Path(spec)
    if any(c in str(p.parent) for c in "*?[") or not p.parent.is_dir():
        return ""
    try:
        near = sorted(q.name for q in p.parent.iterdir()
                      if fnmatch.fnmatchcase(q.name.lower(), p.name.lower())
                      and (q.suffix.lower() in VIDEO_EXTS or _is_sequence_folder(q)))
    except OSError:
        return ""
    if not near:
        return ""
    shown = ", ".join(near[:4]) + (" …" if len(near) > 4 else "")
    return (f" (the pattern is case-sensitive; {p.parent} has {shown}: match their case, "
            "or give the folder itself)")


def _list_advice(spec: str) -> str:
    """Advice for a list of files given where one glob is read ("cam01.mp4,cam02.mp4"):
    the views to take are picked by a glob; else ""."""
    pieces = [q.strip() for q in spec.replace(";", ",").split(",") if q.strip()]
    if len(pieces) < 2 or not all(Path(q).suffix.lower() in VIDEO_EXTS for q in pieces):
        return ""
    return (" (`videos` is one glob, folder or file, not a list: to take some of a "
            "folder's views, give a glob that matches just them, e.g. cam0[12].mp4 for "
            "cam01 and cam02)")


def video_paths(spec: str) -> dict[str, Path]:
    """View name -> path, from a glob, a folder of videos (or of image-sequence folders)
    or one file. A file named like a glob ("take [2].mp4") is that file."""
    if not spec:
        raise NodeError("no videos: give `videos` as a glob (videos/*.mp4) or a folder")
    p = Path(spec)
    if p.is_dir():  # its videos and folders of pictures (as the glob folder/* takes
        # them: one view filmed as an image sequence beside the others' videos), else its
        # own pictures
        paths = sorted(q for q in p.iterdir()
                       if q.suffix.lower() in VIDEO_EXTS or _is_sequence_folder(q)) \
            or ([p] if _is_sequence_folder(p) else [])
        if not paths:
            raise NodeError(f"videos: no video files ({', '.join(VIDEO_EXTS)}) and no "
                            f"folders of pictures in {p}")
    elif p.exists():
        paths = [p]
    elif any(c in spec for c in "*?["):
        hits = sorted(Path(h) for h in glob.glob(spec))
        # a glob over a shoot folder also meets its notes, thumbnails and calibration
        paths = [q for q in hits if q.suffix.lower() in VIDEO_EXTS or _is_sequence_folder(q)]
        if not paths:
            others = f" ({len(hits)} files match, none a video)" if hits else \
                _other_case(spec)
            raise NodeError(f"videos: no video matches {spec}{others}")
    else:
        raise NodeError(f"videos: file not found: {spec}{_list_advice(spec)}")
    _video_named_folders(paths)
    names: dict[str, Path] = {}
    for q in paths:
        try:
            check_name(str(q))
        except FootageError as exc:
            raise NodeError(f"videos: {exc}") from None
        name = _view_name(q)
        if name in names:
            raise NodeError(f"videos: two views named {name!r} ({names[name]}, {q}); "
                            "view names are file stems and must differ")
        names[name] = q
    return names
