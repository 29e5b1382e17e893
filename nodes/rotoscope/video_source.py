"""Footage sources: a video file, an image-sequence folder/pattern, or one still image.

`open_source(path)` returns a `FrameSource` with random access `frame(n)` through a bounded
LRU cache. Frames are BGR uint8 arrays handed out by reference (read-only); the source's
`content_key()` is the file identity (path, size, mtime), never a hash of pixels.
A video whose header gives no usable frame count (a raw MJPEG or H.264 stream says none,
or nonsense) is counted by grabbing its frames once, not taken as one frame. A video
whose header claims more frames than decode (a recording or a copy cut short: the AVI or
front-indexed MP4 says N, the data stops earlier) is cut to the frames that decode (see
`decodable_frames`, once per file version), and says so in `cut` so the node that reads it
warns naming the view and the frame, instead of failing mid-run at that frame. A video of
variable frame rate (a phone drops frames and keeps their times) is read at its usual
constant rate, each frame the decoded one nearest its time (`constant_rate`), so views stay
in step; an image sequence's frame n is the picture numbered first + n, a missing number
holding the picture before it. What a source reads otherwise than it says is in `notes()`,
which the node reading it warns (`warn_cut`).
"""

from __future__ import annotations

import glob
import os
import re
import threading
import weakref
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import NodeError, NodeType, Output, Param, file_identity
from nodegraph.params import utf8_fault

from .media_tracks import mp4_without_index, no_video_track

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_EXTS = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm", ".mts", ".m2ts", ".ts", ".mxf")
DEFAULT_CACHE = 64  # frames


def open_capture(path: str, api: int | None = None) -> Any:
    """`cv2.VideoCapture(path)` (through backend `api` when given). Where OpenCV runs on one
    thread (`cv2.setNumThreads(1)`, as a farm's workers do) FFmpeg decodes on the caller's
    thread too: its own decode threads, one per core, ran beside the other worker's task
    (on the two-view template's sync, ~0.03 CPU s a shot beside its thread's 0.13) and
    bought nothing where every core runs a task. The frames are the same either way."""
    import cv2

    if cv2.getNumThreads() == 1 and api in (None, cv2.CAP_FFMPEG) and os.path.isfile(path):
        try:
            cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
        except cv2.error:
            cap = None
        if cap is not None and cap.isOpened():
            return cap
        if cap is not None:  # not FFmpeg's to read (another backend, not a video): as asked
            cap.release()
    return cv2.VideoCapture(path) if api is None else cv2.VideoCapture(path, api)


class FootageError(NodeError):
    """Footage that cannot be opened or a frame that does not exist."""


def check_name(path: str) -> None:
    """Refuse a file name that is not UTF-8 (bytes of another encoding, which Python
    holds as lone surrogates): OpenCV crashes the whole process on such a name, and no
    view, cache or hash can carry it."""
    fault = utf8_fault(path)
    if fault is not None:
        raise FootageError(f"{path!r}: the file name is not UTF-8 (byte(s) {fault[0]} at "
                           f"position {fault[1]}: written in another encoding); rename "
                           "it to a UTF-8 name (e.g. `convmv -f latin1 -t utf8 --notest "
                           "FILE`)")


class FrameSource:
    """Random-access frames with an LRU cache; subclasses implement `_read(n)`."""

    kind = "?"

    def __init__(self, path: str, n_frames: int, fps: float, size: tuple[int, int],
                 cache_frames: int = DEFAULT_CACHE):
        if n_frames <= 0:
            raise FootageError(f"{path}: no frames could be read")
        self.path, self.n_frames, self.fps, self.size = path, n_frames, fps, size
        self.cache_frames = max(1, int(cache_frames))
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return self.n_frames

    def frame(self, n: int) -> np.ndarray:
        n = int(n)
        if not 0 <= n < self.n_frames:
            raise FootageError(f"{self.path}: frame {n} is out of range "
                               f"(the footage has frames 0..{self.n_frames - 1})")
        img = self._cache.get(n)
        if img is not None:
            self._cache.move_to_end(n)
            self.hits += 1
            return img
        self.misses += 1
        img = self._read(n)
        img.setflags(write=False)  # shared by reference downstream
        self._cache[n] = img
        while len(self._cache) > self.cache_frames:
            self._cache.popitem(last=False)
        return img

    def _read(self, n: int) -> np.ndarray:
        raise NotImplementedError

    def files(self) -> list[str]:
        return [self.path]

    def notes(self) -> list[str]:
        """What the node reading this footage should warn (read otherwise than it says)."""
        return []

    def content_key(self) -> bytes:
        ids = [file_identity(f) for f in self.files()]
        return repr((self.kind, ids)).encode()

    def info(self) -> dict:
        return {"kind": self.kind, "path": self.path, "frames": self.n_frames, "fps": self.fps,
                "size": list(self.size)}

    def close(self) -> None:
        self._cache.clear()


class VideoFileSource(FrameSource):
    kind = "video"

    def __init__(self, path: str, cache_frames: int = DEFAULT_CACHE):
        import cv2

        self._cap = open_capture(path)
        if not self._cap.isOpened():
            if mp4_without_index(path):
                raise FootageError(
                    f"{path}: an MP4/MOV file without its index (no 'moov' box): a recording "
                    "or a copy cut short before the end, where the index is written; no frame "
                    "can be found without it. Copy the file again from the camera, or rebuild "
                    "the index with a repair tool (e.g. untrunc, given a good file from the "
                    "same camera)")
            raise FootageError(f"{path}: OpenCV cannot decode this file as video"
                               + no_video_track(path))
        ok, first = self._cap.read()
        if not ok or first is None:
            raise FootageError(f"{path}: the video has no decodable frames")
        count = float(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(self._cap.get(cv2.CAP_PROP_FPS)) or 24.0
        h, w = first.shape[:2]
        self.counted = not (np.isfinite(count) and 0 < count <= MAX_FRAMES)
        self.cut = ""  # what was cut off a file that decodes fewer frames than it claims
        self.retimed = ""  # what was done to a video of variable frame rate
        self._map: np.ndarray | None = None  # frame n -> decoded frame, when retimed
        if self.counted:  # a raw stream says no count (or nonsense): count by decoding
            n = claimed = _count_frames(path)
        else:
            n = claimed = int(count)
            end = decodable_frames(path, n)
            if end < n and _estimated_count(path) and end >= n - ESTIMATE_SLACK * n - 2:
                # Matroska/WebM and MPEG-TS store no frame count: OpenCV's is duration x
                # fps, which can be a few frames over (an encoder's delay); not damage
                self.counted = True
            elif end < n:
                self.cut = (f"{path} claims {n} frames but only frames 0..{end - 1} decode "
                            f"(frame {end} on is missing: the file was cut short or is "
                            f"damaged); using the {end} frames that decode")
            n = min(n, end)
        timing = constant_rate(packet_times(path, claimed)[:n], n)
        if timing is not None:  # a phone's variable rate: frames are not evenly spaced
            rate, self._map, self.retimed = timing
            self.retimed = (f"{path}: {self.retimed}; its {n} frames are read at a constant "
                            f"{rate:g} fps, {len(self._map)} frames, each the one nearest "
                            "its time (repeated where the file has none). To choose "
                            f"otherwise, re-encode at a constant rate first (ffmpeg -i IN "
                            f"-vf fps={rate:g} OUT.mp4)")
            fps, n = rate, len(self._map)
        super().__init__(path, max(n, 1), fps, (w, h), cache_frames)
        self._next = 1  # position of the decoder (-1: unknown, after a failed seek)
        # a transport stream seeks by byte, not frame: its frames are read in order
        self._seekable = not _transport_stream(path)
        self._last: tuple[int, np.ndarray] | None = None  # the decoded frame last read
        first.setflags(write=False)
        self._cache[0] = first

    def info(self) -> dict:
        out = super().info()
        if self.counted:
            out["frames_counted"] = "the file gives no frame count: counted by decoding"
        if self.cut:
            out["cut"] = self.cut
        if self.retimed:
            out["retimed"] = self.retimed
        return out

    def notes(self) -> list[str]:
        return [m for m in (self.cut, self.retimed) if m]

    def _read(self, n: int) -> np.ndarray:
        if self._map is None:
            return self._decode(n)
        j = int(self._map[n])  # a retimed frame repeats a decoded one: decode it once
        if self._last is None or self._last[0] != j:
            self._last = (j, self._decode(j))
        return self._last[1].copy()

    def _decode(self, n: int) -> np.ndarray:
        import cv2

        if n == self._next:  # reading on: sequential reads stay cheap
            ok, img = self._cap.read()
        elif self._seekable:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, n)
            ok, img = self._cap.read()
            if not ok or img is None:  # a container whose seeks fail: read on up to n
                self._next = -1  # where the failed seek left the decoder is not known
                ok, img = self._read_on_to(n)
                self._seekable = not ok  # reading on worked where the seek failed
        else:
            ok, img = self._read_on_to(n)
        if not ok or img is None:
            # the failed read used the frame up: the next one reads on (a seek past a
            # damaged frame can land one frame off)
            self._next = n + 1
            raise FootageError(f"{self.path}: frame {n} could not be decoded "
                               f"(the header claims {self.n_frames} frames): the file is "
                               "probably truncated or damaged; re-export it, or cut the "
                               "shot to the frames before this one")
        self._next = n + 1
        return img

    def _read_on_to(self, n: int) -> tuple[bool, Any]:
        """Frame n read by decoding the frames in order up to it (on from the decoder's
        place, or from the start when n is behind it or the place is not known), as
        `read()` gives it: for containers that cannot seek by frame (MPEG transport
        streams, as AVCHD camcorders write .mts) or a seek that failed. Not read when a
        frame before n does not grab (a damaged frame: frame n's number would be off)."""

        if not 0 <= self._next <= n:
            self._cap.release()
            self._cap = open_capture(self.path)
            self._next = 0
        for i in range(self._next, n):
            if not self._cap.grab():
                self._next = i + 1
                return False, None
        return self._cap.read()

    def close(self) -> None:
        super().close()
        self._cap.release()


MAX_FRAMES = 10_000_000  # a frame count above this (days at 60 fps) is not a count


ESTIMATE_SLACK = 0.05  # of an estimated count, what may be missing without damage


def _estimated_count(path: str) -> bool:
    """Whether the container stores no frame count, so OpenCV's is an estimate from the
    duration: Matroska/WebM (EBML header) or an MPEG transport stream (sync bytes 0x47)."""
    return _container(path) in ("matroska", "transport-stream")


def _transport_stream(path: str) -> bool:
    """Whether the file is an MPEG transport stream (.ts, .mts, .m2ts)."""
    return _container(path) == "transport-stream"


def _container(path: str) -> str:
    """"matroska", "transport-stream" or "" (another, or unreadable), from the file's
    first bytes, read once per file version (every open of the footage asks): an EBML
    header, or a transport stream's sync byte 0x47 every 188 bytes (every 192, after
    Blu-ray/AVCHD's 4-byte time codes)."""
    key = file_identity(path)
    if key not in _CONTAINERS:
        try:
            with open(path, "rb") as f:
                head = f.read(3 * 192)
        except OSError:
            return ""
        kind = ""
        if head[:4] == b"\x1a\x45\xdf\xa3":
            kind = "matroska"
        elif any(len(head) >= 2 * step + 1 + skip and head[skip] == head[skip + step]
                 == head[skip + 2 * step] == 0x47 for step, skip in ((188, 0), (192, 4))):
            kind = "transport-stream"
        _CONTAINERS[key] = kind
    return _CONTAINERS[key]


_CONTAINERS: dict[object, str] = {}


def packet_times(path: str, most: int) -> np.ndarray:
    """The presentation times (ms, sorted) of the video's packets, up to `most`, read
    without decoding (FFmpeg's raw mode gives them in decode order); empty when this
    OpenCV cannot read raw packets. Probed once per file version."""
    import cv2

    key = (file_identity(path), most)
    if key not in _TIMES:
        times: list[float] = []
        cap = open_capture(path, cv2.CAP_FFMPEG)
        try:
            if cap.isOpened() and cap.set(cv2.CAP_PROP_FORMAT, -1):
                while len(times) < most and cap.grab():
                    times.append(float(cap.get(cv2.CAP_PROP_POS_MSEC)))
        finally:
            cap.release()
        _TIMES[key] = np.sort(np.asarray(times, float))
    return _TIMES[key]


_TIMES: dict[tuple, np.ndarray] = {}
GAP = 1.5  # an interval this many times the usual one: frames are missing there


def constant_rate(times: np.ndarray, n: int) -> tuple[float, np.ndarray, str] | None:
    """For frames shown at `times` (ms) with gaps between them (a phone's variable frame
    rate drops frames in low light or under load), the usual rate (the mean of the usual
    intervals), the decoded frame nearest each tick of that rate, and what was irregular;
    None when the frames are evenly spaced (or their times are unknown or unusable)."""
    if len(times) != n or n < 3 or not np.all(np.isfinite(times)):
        return None
    steps = np.diff(times)
    usual = float(np.median(steps))
    if usual <= 0 or steps.max() <= GAP * usual:
        return None
    step = float(steps[steps <= GAP * usual].mean())  # times kept in whole ms: 16, 17, 17
    ticks = times[0] + step * np.arange(int(round((times[-1] - times[0]) / step)) + 1)
    right = np.clip(np.searchsorted(times, ticks), 1, n - 1)
    nearest = np.where(ticks - times[right - 1] <= times[right] - ticks, right - 1, right)
    gaps = np.flatnonzero(steps > GAP * step)
    where = ", ".join(f"after frame {g} ({steps[g]:.0f} ms)" for g in gaps[:4])
    more = f" and {len(gaps) - 4} more" if len(gaps) > 4 else ""
    said = (f"variable frame rate: frames {step:.1f} ms apart but gaps {where}{more}")
    return round(1000.0 / step, 3), nearest, said


_DECODABLE: dict[tuple, int] = {}  # file identity -> frames that decode (probed once)


def decodable_frames(path: str, claimed: int) -> int:
    """How many of the `claimed` frames decode. The file's packets are counted first
    without decoding (FFmpeg's raw mode: a few ms where decoding the last frame of a phone
    video with one key frame costs a second); only when fewer are there than claimed are the
    frames decoded in order, once, to find the last that decodes (seeking is no help there:
    past a damaged frame it can land one frame off). A damaged frame inside the file does
    not end it: reading goes on to the end or to `GIVE_UP` failures in a row."""

    key = (file_identity(path), claimed)
    if key in _DECODABLE:
        return _DECODABLE[key]
    end = claimed
    if claimed > 1 and _packets(path, claimed) < claimed:
        cap = open_capture(path)
        try:
            last, misses, n = 0, 0, 0
            while n < claimed and misses < GIVE_UP:
                if cap.grab():
                    last, misses = n, 0
                else:
                    misses += 1
                n += 1
            end = last + 1
        finally:
            cap.release()
    _DECODABLE[key] = end
    return end


GIVE_UP = 8  # frames in a row that do not decode: the file ends there


def _packets(path: str, most: int) -> int:
    """The video packets in the file, up to `most`, read without decoding (`most` itself
    when this OpenCV cannot read raw packets: nothing is then assumed missing)."""
    return len(packet_times(path, most)) or most


def _count_frames(path: str) -> int:
    """Frames of a video whose header gives no usable count, by grabbing (no decode to
    pixels) every one."""

    return _grabbed(open_capture(path), MAX_FRAMES)


def _grabbed(cap: Any, most: int) -> int:
    """How many frames (or raw packets) `cap` grabs, up to `most`; `cap` released."""
    n = 0
    try:
        while n < most and cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def _imread(path: str) -> np.ndarray:
    import cv2

    from nodegraph.fileio import UnreadableFile, check_regular

    try:
        check_regular(path, "picture")  # a device or pipe would be read forever
    except (UnreadableFile, OSError) as exc:
        raise FootageError(str(exc)) from None
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise FootageError(f"{path}: OpenCV cannot decode this image")
    return img


class ImageSequenceSource(FrameSource):
    """Numbered pictures: frame n is the picture numbered first + n, whatever the first
    number (0, 1, 1001); a number missing from the run shows the picture before it (so the
    frames keep their times beside other views) and is said in `notes`."""

    kind = "sequence"

    def __init__(self, label: str, paths: list[str], fps: float, cache_frames: int = DEFAULT_CACHE):
        if not paths:
            raise FootageError(f"{label}: no image files match")
        self._paths = paths
        self._order, self.gaps = _held_order(paths)
        self.rate_guessed = False  # fps not given: pictures carry no rate
        first = _imread(paths[0])
        h, w = first.shape[:2]
        super().__init__(label, len(self._order), fps, (w, h), cache_frames)

    def _read(self, n: int) -> np.ndarray:
        path = self._paths[self._order[n]]
        img = _imread(path)
        if (img.shape[1], img.shape[0]) != self.size:
            raise FootageError(f"{path}: size {img.shape[1]}x{img.shape[0]} differs "
                               f"from the sequence's {self.size[0]}x{self.size[1]}")
        return img

    def files(self) -> list[str]:
        return list(self._paths)

    def rate_note(self) -> str:
        """The note that the pictures' rate was taken, not read ('' when it was given)."""
        return (f"{self.path}: pictures carry no frame rate: read at {self.fps:g} fps; if the "
                "shoot ran at another, set it as the interpolate node's source_fps"
                if self.rate_guessed else "")

    def notes(self) -> list[str]:
        out = [self.rate_note()] if self.rate_guessed else []
        if not self.gaps:
            return out
        runs = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in self.gaps[:6])
        more = f" and {len(self.gaps) - 6} more runs" if len(self.gaps) > 6 else ""
        missing = sum(b - a + 1 for a, b in self.gaps)
        return out + [f"{self.path}: {missing} numbered picture(s) missing ({runs}{more}): "
                      "each shows the picture before it, so the later frames keep their "
                      "numbers; render or copy the missing pictures to trace them"]


def frame_number(path: str) -> tuple[str, int] | None:
    """A numbered picture's name with its (last) number taken out, and that number."""
    name = os.path.basename(path)
    digits = list(re.finditer(r"\d+", name))
    if not digits:
        return None
    d = digits[-1]
    return name[:d.start()] + "#" + name[d.end():], int(d.group())


def _held_order(paths: list[str]) -> tuple[list[int], list[tuple[int, int]]]:
    """For pictures in number order, which picture each frame shows and the runs of
    numbers missing. Pictures not numbered alike (other names mixed in, a number twice)
    are taken in their order, one frame each."""
    keys = [frame_number(p) for p in paths]
    plain = list(range(len(paths)))
    if any(k is None for k in keys) or len({k[0] for k in keys}) != 1:  # type: ignore[index]
        return plain, []
    numbers = [k[1] for k in keys]  # type: ignore[index]
    if len(set(numbers)) != len(numbers) or numbers != sorted(numbers) \
            or numbers[-1] - numbers[0] >= MAX_FRAMES:
        return plain, []
    order, gaps = [], []
    for i, (a, b) in enumerate(zip(numbers, numbers[1:] + [numbers[-1] + 1], strict=True)):
        order.extend([i] * (b - a))
        if b - a > 1:
            gaps.append((a + 1, b - 1))
    return order, gaps


class StillImageSource(ImageSequenceSource):
    """One picture (a page of keyframe drawings): a one-frame source."""

    kind = "still"

    def __init__(self, path: str, fps: float = 24.0):
        super().__init__(path, [path], fps, 1)


def _natural_key(s: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


PRINTF = re.compile(r"%0?(\d*)d")  # frame_%04d.png
HASHES = re.compile(r"#+")  # Nuke/Houdini/Blender padding: frame.####.png


def sequence_paths(pattern: str) -> list[str]:
    """Files of an image sequence: a folder, a numbered pattern (frame_%04d.png, or
    frame.####.png as Nuke, Houdini and Blender write it; any first number) or a glob."""
    if os.path.isdir(pattern):
        return sorted((str(p) for p in Path(pattern).iterdir()
                       if p.suffix.lower() in IMAGE_EXTS), key=_natural_key)
    folder, name = os.path.split(pattern)
    numbered = PRINTF.search(name) or HASHES.search(name)
    if numbered and not any(c in name for c in "*?["):
        width = int(numbered.group(1) or 1) if numbered.re is PRINTF else len(numbered.group())
        rx = re.compile(re.escape(name[:numbered.start()]) + rf"(\d{{{width},}})"
                        + re.escape(name[numbered.end():]) + "$")
        try:
            names = os.listdir(folder or ".")
        except OSError:
            return []
        hits = sorted((int(m.group(1)), n) for n in names if (m := rx.match(n)))
        return [os.path.join(folder, n) for _, n in hits]
    return sorted(glob.glob(pattern), key=_natural_key)


def is_sequence(path: str) -> bool:
    """Whether `path` names an image sequence (a folder or a pattern), not one file: a
    file of that name is the file, even with [, # or % in its name."""
    if os.path.isdir(path):
        return True
    if os.path.exists(path):
        return False
    name = os.path.basename(path)
    return any(c in path for c in "*?[") or bool(PRINTF.search(name) or HASHES.search(name))


def footage_files(path: str | os.PathLike) -> list[str]:
    """The files that make up the footage at `path`: the pictures of an image sequence (a
    folder or a pattern) in frame order, else the one file. What the footage is keyed by
    (a picture re-rendered in place changes its folder's own identity not at all) and
    what its detections' content hash reads."""
    path = os.fspath(path)
    return sequence_paths(path) if is_sequence(path) else [path]


def footage_identity(path: str | os.PathLike) -> object:
    """The engine's identity of the footage at `path`: its file's, or every picture's."""
    path = os.fspath(path)
    if is_sequence(path):
        return [file_identity(p) for p in footage_files(path)]
    return file_identity(path)


PICTURE_FPS = 24.0  # the rate of pictures when none is given: they carry none


# --- footage as a reference (what the batch result store keeps: nodes/store_types.py) ---

class StaleFootage(ValueError):
    """A stored reference to footage that is not there as it was: the store's miss."""


def footage_reference(src: FrameSource) -> dict[str, Any]:
    """What reopens `src` (`reopen_footage`): its path, the params that define how it is
    read and the footage's identity (files' size and mtime), never its pixels. Footage
    read otherwise than it says (`notes`: cut, retimed, pictures missing or without a
    rate) has none, so the node reading it runs, and warns, in every run."""
    if src.notes():
        raise ValueError("footage with notes is read afresh each run, so its node warns")
    fps = None if getattr(src, "rate_guessed", False) else float(src.fps)
    return {"kind": src.kind, "path": src.path, "fps": fps,
            "cache_frames": int(src.cache_frames), "identity": repr(footage_identity(src.path))}


def reopen_footage(ref: dict[str, Any]) -> FrameSource:
    """The footage `footage_reference` describes, opened again; StaleFootage when its
    files changed or went since (a reference never serves other frames than it named).
    A thread that reads the same reference twice while the first is in use (a source's
    entry and the sync's views of it) gets the one source, as the graph that computed
    them had: one decoder and one frame cache, not two."""
    key = (ref["kind"], ref["path"], ref["fps"], int(ref["cache_frames"]), ref["identity"])
    memo = getattr(_REOPENED, "sources", None)
    if memo is None:
        memo = _REOPENED.sources = weakref.WeakValueDictionary()
    src = memo.get(key)
    if src is not None and repr(footage_identity(src.path)) == ref["identity"]:
        return src
    try:
        src = open_source(str(ref["path"]), ref["fps"], int(ref["cache_frames"]))
    except FootageError as exc:
        raise StaleFootage(str(exc)) from None
    if src.kind != ref["kind"] or repr(footage_identity(src.path)) != ref["identity"]:
        src.close()
        raise StaleFootage(f"{ref['path']}: the footage changed since it was stored")
    memo[key] = src
    return src


# per thread (a decoder is not shared across threads): reference -> the source reopened
_REOPENED = threading.local()


def folder_problem(path: str) -> str | None:
    """Why a folder cannot be read as an image sequence, or None when it holds pictures.
    A folder named like a video (`cam04.mp4/`: an archive of the video unpacked, a
    browser's download folder) is no video; what it holds is said, so the user can give
    the video inside it."""
    try:
        inside = sorted(Path(path).iterdir(), key=lambda q: _natural_key(q.name))
    except OSError as exc:
        return f"{path}: cannot list the folder ({exc.strerror or exc})"
    if any(q.suffix.lower() in IMAGE_EXTS for q in inside):
        return None
    videos = [q.name for q in inside if q.suffix.lower() in VIDEO_EXTS and q.is_file()]
    if Path(path).suffix.lower() in VIDEO_EXTS:
        what = f"{path}: a folder named like a video, not a video file"
    else:
        what = f"{path}: a folder with no pictures ({', '.join(IMAGE_EXTS)}) in it"
    if videos:
        shown = ", ".join(videos[:3]) + (" …" if len(videos) > 3 else "")
        return f"{what}; it holds {shown}: give that file instead"
    return (f"{what} (it holds {len(inside)} other file(s) and no pictures to read as an "
            "image sequence): give the video file or a folder of numbered pictures")


def open_source(path: str, fps: float | None = None,
                cache_frames: int = DEFAULT_CACHE) -> FrameSource:
    """Pick the source kind from the path; raise FootageError with a clear reason. `fps`
    is the rate of an image sequence or a still (a video has its own); None: 24, and a
    sequence then says so in its notes (a view of a shoot given as pictures)."""
    if not path:
        raise FootageError("no footage file given")
    check_name(path)
    if os.path.isdir(path) and (bad := folder_problem(path)):
        raise FootageError(bad)
    if is_sequence(path):
        files = sequence_paths(path)
        for f in files:
            check_name(f)
        seq = ImageSequenceSource(path, files, fps or PICTURE_FPS, cache_frames)
        seq.rate_guessed = fps is None
        return seq
    if not os.path.exists(path):
        raise FootageError(f"{path}: file not found")
    if not os.path.isfile(path):  # /dev/zero or a pipe: "empty", or read forever
        raise FootageError(f"{path}: not a regular file (a device, a pipe or a folder)")
    if os.path.getsize(path) == 0:
        raise FootageError(f"{path}: the file is empty (zero frames)")
    if Path(path).suffix.lower() in IMAGE_EXTS:
        return StillImageSource(path, fps or PICTURE_FPS)
    return VideoFileSource(path, cache_frames)


def warn_cut(ctx: Any, source: Any, view: str | None = None) -> None:
    """The node's warnings for footage read otherwise than it says (`FrameSource.notes`: a
    video cut to the frames that decode, a variable rate read at a constant one, an image
    sequence with numbers missing), naming the view when the footage is one."""
    warn_views(ctx, {view: source})


def warn_views(ctx: Any, sources: Mapping[str | None, Any]) -> None:
    """`warn_cut` for every view of a node at once: what several views share (picture
    folders, which carry no frame rate) is said once, naming the views; the rest per view.
    Pictures beside videos are paired with the videos frame by frame (detect_pose), so
    their guessed rate is not what to set: the videos' rate is the clip's."""
    guessed = {v: s for v, s in sources.items()
               if v and getattr(s, "rate_guessed", False) and hasattr(s, "rate_note")}
    filmed = sorted({f"{s.fps:g}" for v, s in sources.items() if v and v not in guessed})
    names = ", ".join(map(repr, guessed))
    are = f"views {names} are pictures, which carry" if len(guessed) > 1 \
        else f"view {names} is a picture sequence, which carries"
    if guessed and filmed:
        ctx.warn(f"{are} no frame rate: paired frame by frame with the "
                 f"videos ({' / '.join(filmed)} fps), picture n taken as their frame n; if "
                 "the pictures were not filmed at that rate, convert them to it first")
    elif len(guessed) > 1:
        rates = sorted({f"{s.fps:g}" for s in guessed.values()})
        ctx.warn(f"{are} no frame rate: read at {' / '.join(rates)} "
                 "fps; if the shoot ran at another, set it as the interpolate node's "
                 "source_fps")
    said = {v: s.rate_note() for v, s in guessed.items()} if filmed or len(guessed) > 1 \
        else {}
    for view, source in sources.items():
        for note in source.notes() if hasattr(source, "notes") else []:
            if note != said.get(view):
                ctx.warn(f"view {view!r}: {note}" if view else note)


# --- node ---------------------------------------------------------------------

def _compute(ctx, inputs: dict, params: dict) -> dict:
    src = open_source(params["file"], float(params["fps"]), int(params["cache_frames"]))
    warn_cut(ctx, src)
    return {"video": src, "info": src.info()}


def _fingerprint(params: dict):
    path = params.get("file", "")
    ident = footage_identity(path) if path else file_identity(path)
    return repr(ident) if isinstance(ident, list) else ident


VIDEO_SOURCE = NodeType(
    name="rotoscope.video_source",
    category="rotoscope",
    doc="Footage: a video file, an image-sequence folder/pattern (frame_%04d.png, "
        "frame.####.png or a glob; any first number, a missing number holds the picture "
        "before it), or one still image (a page of drawings). A variable-rate video is read "
        "at its usual constant rate. Random access to any frame, LRU cached.",
    inputs=(),
    outputs=(Output("video", "video", doc="frame source: frame(n), n_frames, fps, size"),
             Output("info", "report", doc="kind, frames, fps, size")),
    params=(Param("file", "path", "", widget="file", doc="video, folder, pattern or image"),
            Param("fps", "float", 24.0, min=0.1, max=1000.0,
                  doc="frame rate for image sequences and stills"),
            Param("cache_frames", "int", DEFAULT_CACHE, min=1, max=4096,
                  doc="decoded frames kept in memory")),
    compute=_compute,
    fingerprint=_fingerprint,
)

NODE_TYPES = [VIDEO_SOURCE]
