"""Footage sources: a video file, an image-sequence folder/pattern, or one still image.

`open_source(path)` returns a `FrameSource` with random access `frame(n)` through a bounded
LRU cache. Frames are BGR uint8 arrays handed out by reference (read-only); the source's
`content_key()` is the file identity (path, size, mtime), never a hash of pixels.
A video whose header gives no usable frame count (a raw MJPEG or H.264 stream says none,
or nonsense) is counted by grabbing its frames once, not taken as one frame. A video
whose header claims more frames than decode (a recording or a copy cut short: the AVI or
front-indexed MP4 says N, the data stops earlier) is cut to the frames that decode (see
`decodable_frames`, once per file version), and says so in `cut` so the node that reads it
warns naming the view and the frame, instead of failing mid-run at that frame.
"""

from __future__ import annotations

import glob
import os
import re
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import NodeError, NodeType, Output, Param, file_identity

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
DEFAULT_CACHE = 64  # frames


class FootageError(NodeError):
    """Footage that cannot be opened or a frame that does not exist."""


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

        self._cap = cv2.VideoCapture(path)
        if not self._cap.isOpened():
            if mp4_without_index(path):
                raise FootageError(
                    f"{path}: an MP4/MOV file without its index (no 'moov' box): a recording "
                    "or a copy cut short before the end, where the index is written; no frame "
                    "can be found without it. Copy the file again from the camera, or rebuild "
                    "the index with a repair tool (e.g. untrunc, given a good file from the "
                    "same camera)")
            raise FootageError(f"{path}: OpenCV cannot decode this file as video")
        ok, first = self._cap.read()
        if not ok or first is None:
            raise FootageError(f"{path}: the video has no decodable frames")
        count = float(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(self._cap.get(cv2.CAP_PROP_FPS)) or 24.0
        h, w = first.shape[:2]
        self.counted = not (np.isfinite(count) and 0 < count <= MAX_FRAMES)
        self.cut = ""  # what was cut off a file that decodes fewer frames than it claims
        if self.counted:  # a raw stream says no count (or nonsense): count by decoding
            n = _count_frames(path)
        else:
            n = int(count)
            end = decodable_frames(path, n)
            if end < n:
                self.cut = (f"{path} claims {n} frames but only frames 0..{end - 1} decode "
                            f"(frame {end} on is missing: the file was cut short or is "
                            f"damaged); using the {end} frames that decode")
                n = end
        super().__init__(path, max(n, 1), fps, (w, h), cache_frames)
        self._next = 1  # position of the decoder
        first.setflags(write=False)
        self._cache[0] = first

    def info(self) -> dict:
        out = super().info()
        if self.counted:
            out["frames_counted"] = "the file gives no frame count: counted by decoding"
        if self.cut:
            out["cut"] = self.cut
        return out

    def _read(self, n: int) -> np.ndarray:
        import cv2

        if n != self._next:  # seek only when not reading on; sequential reads stay cheap
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, n)
        ok, img = self._cap.read()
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

    def close(self) -> None:
        super().close()
        self._cap.release()


MAX_FRAMES = 10_000_000  # a frame count above this (days at 60 fps) is not a count


# the top-level boxes of an ISO media file (anything else: not such a file, or garbage)
TOP_BOXES = {b"ftyp", b"moov", b"mdat", b"free", b"skip", b"wide", b"uuid", b"moof",
             b"mfra", b"meta", b"pdin", b"styp", b"sidx", b"prft"}


def mp4_without_index(path: str) -> bool:
    """Whether the file is an ISO media file (MP4/MOV: an 'ftyp' box first, then boxes of
    the known top-level kinds) whose top-level boxes hold no 'moov' (the index, written last
    by most cameras and encoders)."""
    import struct

    try:
        with open(path, "rb") as f:
            size_all = os.fstat(f.fileno()).st_size
            pos, kinds = 0, []
            while pos + 8 <= size_all and len(kinds) < 10_000:
                f.seek(pos)
                size, kind = struct.unpack(">I4s", f.read(8))
                if size == 1:  # a 64-bit size follows
                    size = struct.unpack(">Q", f.read(8))[0]
                elif size == 0:  # to the end of the file
                    size = size_all - pos
                if kind not in TOP_BOXES:
                    return False  # not an MP4's structure: a damaged file of another kind
                kinds.append(kind)
                if size < 8:
                    break
                pos += size
    except OSError:
        return False
    return bool(kinds) and kinds[0] == b"ftyp" and b"moov" not in kinds


_DECODABLE: dict[tuple, int] = {}  # file identity -> frames that decode (probed once)


def decodable_frames(path: str, claimed: int) -> int:
    """How many of the `claimed` frames decode. The file's packets are counted first
    without decoding (FFmpeg's raw mode: a few ms where decoding the last frame of a phone
    video with one key frame costs a second); only when fewer are there than claimed are the
    frames decoded in order, once, to find the last that decodes (seeking is no help there:
    past a damaged frame it can land one frame off). A damaged frame inside the file does
    not end it: reading goes on to the end or to `GIVE_UP` failures in a row."""
    import cv2

    key = (file_identity(path), claimed)
    if key in _DECODABLE:
        return _DECODABLE[key]
    end = claimed
    if claimed > 1 and _packets(path, claimed) < claimed:
        cap = cv2.VideoCapture(path)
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
    import cv2

    cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
    if not cap.isOpened() or not cap.set(cv2.CAP_PROP_FORMAT, -1):
        cap.release()
        return most
    return _grabbed(cap, most)


def _count_frames(path: str) -> int:
    """Frames of a video whose header gives no usable count, by grabbing (no decode to
    pixels) every one."""
    import cv2

    return _grabbed(cv2.VideoCapture(path), MAX_FRAMES)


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
    kind = "sequence"

    def __init__(self, label: str, paths: list[str], fps: float, cache_frames: int = DEFAULT_CACHE):
        if not paths:
            raise FootageError(f"{label}: no image files match")
        self._paths = paths
        first = _imread(paths[0])
        h, w = first.shape[:2]
        super().__init__(label, len(paths), fps, (w, h), cache_frames)

    def _read(self, n: int) -> np.ndarray:
        img = _imread(self._paths[n])
        if (img.shape[1], img.shape[0]) != self.size:
            raise FootageError(f"{self._paths[n]}: size {img.shape[1]}x{img.shape[0]} differs "
                               f"from the sequence's {self.size[0]}x{self.size[1]}")
        return img

    def files(self) -> list[str]:
        return list(self._paths)


class StillImageSource(ImageSequenceSource):
    """One picture (a page of keyframe drawings): a one-frame source."""

    kind = "still"

    def __init__(self, path: str, fps: float = 24.0):
        super().__init__(path, [path], fps, 1)


def _natural_key(s: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def sequence_paths(pattern: str) -> list[str]:
    """Files of an image sequence: a folder, a printf pattern (frame_%04d.png) or a glob."""
    if os.path.isdir(pattern):
        return sorted((str(p) for p in Path(pattern).iterdir()
                       if p.suffix.lower() in IMAGE_EXTS), key=_natural_key)
    if re.search(r"%0?\d*d", pattern):
        out, i, misses = [], 0, 0
        while misses < 2:  # allow the sequence to start at 0 or 1
            p = pattern % i
            if os.path.exists(p):
                out.append(p)
                misses = 0 if out else misses
            elif out:
                break
            else:
                misses += 1
            i += 1
        return out
    return sorted(glob.glob(pattern), key=_natural_key)


def open_source(path: str, fps: float = 24.0, cache_frames: int = DEFAULT_CACHE) -> FrameSource:
    """Pick the source kind from the path; raise FootageError with a clear reason."""
    if not path:
        raise FootageError("no footage file given")
    is_pattern = any(c in path for c in "*?[") or re.search(r"%0?\d*d", path)
    if os.path.isdir(path) or is_pattern:
        return ImageSequenceSource(path, sequence_paths(path), fps, cache_frames)
    if not os.path.exists(path):
        raise FootageError(f"{path}: file not found")
    if os.path.getsize(path) == 0:
        raise FootageError(f"{path}: the file is empty (zero frames)")
    if Path(path).suffix.lower() in IMAGE_EXTS:
        return StillImageSource(path, fps)
    return VideoFileSource(path, cache_frames)


def warn_cut(ctx: Any, source: Any, view: str | None = None) -> None:
    """The node's warning for footage cut to the frames that decode (`VideoFileSource.cut`),
    naming the view when the footage is one."""
    cut = getattr(source, "cut", "")
    if cut:
        ctx.warn(f"view {view!r}: {cut}" if view else cut)


# --- node ---------------------------------------------------------------------

def _compute(ctx, inputs: dict, params: dict) -> dict:
    src = open_source(params["file"], float(params["fps"]), int(params["cache_frames"]))
    warn_cut(ctx, src)
    return {"video": src, "info": src.info()}


def _fingerprint(params: dict):
    path = params.get("file", "")
    if path and (os.path.isdir(path) or any(c in path for c in "*?[%")):
        return repr([file_identity(p) for p in sequence_paths(path)])
    return file_identity(path)


VIDEO_SOURCE = NodeType(
    name="rotoscope.video_source",
    category="rotoscope",
    doc="Footage: a video file, an image-sequence folder/pattern (frame_%04d.png or a glob), "
        "or one still image (a page of drawings). Random access to any frame, LRU cached.",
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
