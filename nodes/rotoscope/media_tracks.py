"""What a media file's container says it holds, read from its structure without decoding:
the tracks of an MP4/MOV (ISO base media boxes) or a Matroska/WebM file (EBML elements),
and whether an MP4 lost its index. Footage that OpenCV cannot open is explained from it
(`no_video_track`): a file of sound alone is named for what it holds, not called damaged.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from typing import BinaryIO

# the top-level boxes of an ISO media file (anything else: not such a file, or garbage)
TOP_BOXES = {b"ftyp", b"moov", b"mdat", b"free", b"skip", b"wide", b"uuid", b"moof",
             b"mfra", b"meta", b"pdin", b"styp", b"sidx", b"prft"}

# what an MP4 handler type or a Matroska TrackType holds, as a user names it
MP4_TRACKS = {"vide": "video", "soun": "audio", "text": "text", "sbtl": "subtitles",
              "tmcd": "a time code", "meta": "metadata", "hint": "hint"}
MKV_TRACKS = {1: "video", 2: "audio", 3: "complex", 0x10: "logo", 0x11: "subtitles",
              0x12: "buttons", 0x20: "control", 0x21: "metadata"}

MAX_INDEX_BYTES = 64 * 2**20  # an MP4's moov (or a Matroska Tracks element) read whole
MAX_ELEMENTS = 10_000  # top-level boxes or segment children walked before giving up


def box_header(head: bytes, room: int) -> tuple[bytes, int, int] | None:
    """(kind, header length, size) of the ISO media box starting `head` (its first 16
    bytes, or fewer at the end of the data), `room` bytes from its start to the end of
    what holds it (a size of 0 means "to the end"); None when `head` is too short. The
    size may be less than the header: a broken box, the caller's to refuse."""
    if len(head) < 8:
        return None
    size, kind = struct.unpack(">I4s", head[:8])
    if size == 1:  # a 64-bit size follows
        if len(head) < 16:
            return None
        return kind, 16, struct.unpack(">Q", head[8:16])[0]
    return kind, 8, room if size == 0 else size


def top_boxes(path: str) -> list[tuple[bytes, int, int]] | None:
    """(kind, offset, size) of an ISO media file's top-level boxes (up to 10,000); None
    when one is of no top-level kind (not an MP4's structure: a damaged file of another
    kind) or the file cannot be read."""
    out: list[tuple[bytes, int, int]] = []
    try:
        with open(path, "rb") as f:
            size_all = os.fstat(f.fileno()).st_size
            pos = 0
            while len(out) < MAX_ELEMENTS:
                f.seek(pos)
                box = box_header(f.read(16), size_all - pos)
                if box is None:
                    break
                kind, _, size = box
                if kind not in TOP_BOXES:
                    return None
                out.append((kind, pos, size))
                if size < 8:
                    break
                pos += size
    except OSError:
        return None
    return out


def children(data: bytes, start: int, end: int) -> Iterator[tuple[bytes, int, int]]:
    """(kind, body start, body end) of the ISO media boxes laid one after another in
    `data[start:end]`."""
    pos = start
    while (box := box_header(data[pos:min(pos + 16, end)], end - pos)) is not None:
        kind, head, size = box
        if size < head:
            return
        yield kind, pos + head, min(pos + size, end)
        pos += size


def mp4_without_index(path: str) -> bool:
    """Whether the file is an ISO media file (MP4/MOV: an 'ftyp' box first, then boxes of
    the known top-level kinds) whose top-level boxes hold no 'moov' (the index, written last
    by most cameras and encoders)."""
    kinds = [k for k, _, _ in top_boxes(path) or []]
    return bool(kinds) and kinds[0] == b"ftyp" and b"moov" not in kinds


def mp4_tracks(path: str) -> list[str] | None:
    """The handler types of an MP4/MOV file's tracks ('vide', 'soun', 'text', ...), from
    its index (moov/trak/mdia/hdlr); None when the file is no ISO media file with an
    index of a readable size."""
    moov = next(((pos, size) for k, pos, size in top_boxes(path) or [] if k == b"moov"), None)
    if moov is None or moov[1] > MAX_INDEX_BYTES:
        return None
    try:
        with open(path, "rb") as f:
            f.seek(moov[0])
            data = f.read(moov[1])
    except OSError:
        return None
    head = box_header(data[:16], len(data))
    tracks = []
    for trak in (c for c in children(data, head[1] if head else 8, len(data))
                 if c[0] == b"trak"):
        for mdia in (c for c in children(data, trak[1], trak[2]) if c[0] == b"mdia"):
            for kind, a, b in children(data, mdia[1], mdia[2]):
                if kind == b"hdlr" and b - a >= 12:  # version/flags, pre_defined, handler
                    tracks.append(data[a + 8:a + 12].decode("latin-1"))
    return tracks


EBML = 0x1A45DFA3
SEGMENT = 0x18538067
TRACKS = 0x1654AE6B
TRACK_ENTRY = 0xAE
TRACK_TYPE = 0x83
UNKNOWN = -1  # an element's size written as "unknown" (a live stream's segment or cluster)


def _vint(data: bytes, pos: int, keep_marker: bool) -> tuple[int, int] | None:
    """(value, length) of the EBML variable-length integer at data[pos]: an element ID
    (`keep_marker`: the length bits are part of it) or a size (UNKNOWN when all its value
    bits are set); None when the bytes end first or the first byte is 0."""
    if pos >= len(data) or data[pos] == 0:
        return None
    length = 9 - data[pos].bit_length()
    if pos + length > len(data):
        return None
    value = int.from_bytes(data[pos:pos + length], "big")
    if keep_marker:
        return value, length
    value &= (1 << (7 * length)) - 1
    return (UNKNOWN if value == (1 << (7 * length)) - 1 else value), length


def _element(f: BinaryIO, pos: int) -> tuple[int, int, int] | None:
    """(ID, body start, body size or UNKNOWN) of the EBML element at file offset pos."""
    f.seek(pos)
    head = f.read(12)  # an ID of up to 4 bytes, a size of up to 8
    ident = _vint(head, 0, True)
    size = ident and _vint(head, ident[1], False)
    if not ident or not size:
        return None
    return ident[0], pos + ident[1] + size[1], size[0]


def _elements(data: bytes, start: int, end: int) -> Iterator[tuple[int, int, int]]:
    """(ID, body start, body end) of the EBML elements laid one after another in
    `data[start:end]` (an unknown size runs to `end`)."""
    pos = start
    while pos < end:
        ident = _vint(data, pos, True)
        size = ident and _vint(data, pos + ident[1], False)
        if not ident or not size:
            return
        body = pos + ident[1] + size[1]
        stop = end if size[0] == UNKNOWN else min(body + size[0], end)
        yield ident[0], body, stop
        pos = stop


def mkv_tracks(path: str) -> list[int] | None:
    """The TrackType of each of a Matroska/WebM file's tracks (1 video, 2 audio, 0x11
    subtitles, ...), from its Tracks element; None when the file is no EBML file or holds
    no Tracks element before its first cluster of unknown size (a live stream's) or its
    end."""
    try:
        with open(path, "rb") as f:
            size_all = os.fstat(f.fileno()).st_size
            head = _element(f, 0)
            if head is None or head[0] != EBML or head[2] == UNKNOWN:
                return None
            seg = _element(f, head[1] + head[2])
            if seg is None or seg[0] != SEGMENT:
                return None
            pos, end = seg[1], size_all if seg[2] == UNKNOWN else min(seg[1] + seg[2], size_all)
            for _ in range(MAX_ELEMENTS):
                el = _element(f, pos) if pos < end else None
                if el is None or el[2] == UNKNOWN:
                    return None
                ident, body, size = el
                if ident == TRACKS:
                    if size > MAX_INDEX_BYTES:
                        return None
                    f.seek(body)
                    data = f.read(size)
                    break
                pos = body + size
            else:
                return None
    except OSError:
        return None
    tracks = []
    for ident, a, b in _elements(data, 0, len(data)):
        if ident == TRACK_ENTRY:
            kinds = [int.from_bytes(data[c:d], "big") for i, c, d in _elements(data, a, b)
                     if i == TRACK_TYPE and 0 < d - c <= 8]
            tracks.append(kinds[0] if kinds else 0)
    return tracks


def held_tracks(path: str) -> list[str] | None:
    """What each track of an MP4/MOV or Matroska/WebM file holds ("video", "audio",
    "subtitles", ...), from its container; None when the file is neither, or its track
    list cannot be read."""
    mp4 = mp4_tracks(path)
    if mp4 is not None:
        return [MP4_TRACKS.get(t, repr(t)) for t in mp4]
    mkv = mkv_tracks(path)
    if mkv is not None:
        return [MKV_TRACKS.get(t, f"track type {t}") for t in mkv]
    return None


def no_video_track(path: str) -> str:
    """What to add to "cannot decode" for an MP4/MOV or Matroska/WebM file whose track list
    holds no video track (a phone's audio recording, an audio export named .mp4 or .webm),
    else ""."""
    held = held_tracks(path)
    if held is None or "video" in held:
        return ""
    return (f": it holds no video track (its tracks: {', '.join(held) or 'nothing'}); give "
            "the camera's video file")
