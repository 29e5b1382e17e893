"""BVH (Biovision Hierarchy) motion files: read any, write ours.

Written by hand because no well-kept library does both directions: the PyPI readers
(`bvhio`, `bvh`) only read, one hangs on truncated files and the other is very slow.

Reading (`read_bvh`, `read_bvh_data`):
- any rotation channel order per joint: `Joint.order` is the rotation channels' letters in
  file order, as scipy intrinsic (uppercase) Euler letters ("Zrotation Xrotation
  Yrotation" -> "ZXY" = Rotation.from_euler("ZXY")). A joint with fewer than three
  rotation channels gets the missing axes appended to its order, with zero angles.
- root position channels replace the root's OFFSET (as Blender and bvhio read them);
  a root without position channels stays at its OFFSET.
- translation channels on non-root joints: they also replace that joint's OFFSET. A
  `Clip` has no place for per-joint translations, so: when a joint's translation is the
  same on every frame it becomes the joint's offset in the skeleton (the figure then
  moves as the file says; "the same" = within 10 µm, the rounding of files such as
  Blender's, which writes position channels on every joint); when it varies the file's
  OFFSET is kept, a warning
  is given, and the per-frame values are kept in `BvhData.translations` (metres).
- `End Site` -> `Joint.end_site` (a zero-length end site reads as None; so does an
  `End Site { }` without an OFFSET, as some exporters write it, with a note). A link's tip is
  the child continuing the limb (`skeleton.limb_tips`: hand -> middle finger, chest ->
  neck, hips -> spine), else its end site; a joint whose children are all leaves off its
  line (a head with only eyes) gets an end site straight on (`straight_on_ends`).
- the hierarchy is read with an explicit stack: any depth, time linear in joints.
- frames: `up` names the file's up axis ("auto" reads it off the rest pose, see
  `skeleton_frame`); the figure is rotated to Y-up exactly (offsets, root, Euler channels).
- names may contain spaces (kept as written; `write_bvh` sanitises them).
- `#` and `//` comments, blank lines, tabs, braces on the same line as a keyword,
  frames wrapped over several lines.
- fewer frames than `Frames:` declares: the complete frames are kept, with a warning.
- a UTF-8 byte-order mark (Windows tools write one) is skipped.
- `need_motion=False` (a skeleton read for its hierarchy): a file with no MOTION section,
  `Frames: 0`, or a missing, zero or negative `Frame Time` reads as its rest pose (one
  frame of zero channels at `REST_FRAME_TIME` when there is no frame), with a note;
  rig tools write such hierarchy-only files.
- a broken file raises `BvhError` naming the line.
- units: metres inside. `scale` = metres per file unit (CMU walk_05_01: 0.056444;
  default 0.01, i.e. the file is in centimetres; "auto" reads it off the rest height).

Writing (`bvh_text`, `write_bvh`): root `CHANNELS 6 Xposition Yposition Zposition` + its
rotation order, every other joint `CHANNELS 3` in its own order, an End Site on every
leaf (zero offset when the joint has no end site), Y-up, OFFSETs = the rest pose, unit
"cm" (default), "m" or metres per unit. Joints are written depth first, so a skeleton
whose joints are not in depth-first order reads back reordered; an end site on a joint
that has children is not written (BVH has no place for it).
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import skeleton_frame
from .motion import Clip
from .skeleton import DEFAULT_ORDER, Joint, Skeleton, limb_tips, straight_on_ends
from .units import METRIC as UNITS

DEFAULT_SCALE = 0.01  # metres per file unit when the caller does not say: centimetres
CONSTANT_M = 1e-5  # translation channels varying less than this (metres) are constant
REST_FRAME_TIME = 1.0 / 30.0  # a hierarchy-only file's one rest frame (need_motion=False)

_AXES = "XYZ"
_COMMENT = re.compile(r"(#|//).*$")


class BvhError(ValueError):
    """A BVH file that cannot be read; `line` is the 1-based line number (0 if unknown)."""

    def __init__(self, message: str, line: int = 0, path: str | None = None):
        where = f"{path or '<bvh>'}:{line}: " if line else (f"{path}: " if path else "")
        super().__init__(where + message)
        self.line = line
        self.path = path


class BvhWarning(UserWarning):
    """Something in a BVH file that was read but not kept exactly."""


@dataclass
class BvhData:
    """Everything `read_bvh_data` found in a file."""

    skeleton: Skeleton
    clip: Clip
    frame_time: float  # seconds, as written in the file
    frames_declared: int
    scale: float  # metres per file unit used to read it
    translations: dict[str, np.ndarray] = field(default_factory=dict)  # non-root, (F, 3) m
    warnings: list[str] = field(default_factory=list)
    up: str = "Y"  # the file's up axis (the figure was rotated from it to Y-up)
    unit: str | None = None  # the unit read off the rest pose (scale "auto"), else None
    facing: str = "+Z"  # the figure's facing in the file (turned to +Z; "" = not known)


@dataclass
class _Node:
    name: str
    parent: int
    offset: np.ndarray
    line: int
    channels: list[str] = field(default_factory=list)  # e.g. ["Xposition", "Zrotation"]
    end_site: np.ndarray | None = None


# --- tokenising ------------------------------------------------------------------------

def _lines(text: str) -> list[tuple[int, list[str]]]:
    """(line number, tokens) of every non-empty line, comments stripped, braces split off."""
    out = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = _COMMENT.sub("", raw).replace("{", " { ").replace("}", " } ")
        toks = line.split()
        if toks:
            out.append((n, toks))
    return out


def _shown(token: str, most: int = 24) -> str:
    """A token of the file as an error may quote it: short, so an error never carries
    a line of whatever file was given."""
    return repr(token if len(token) <= most else token[:most] + "…")


class _Cursor:
    """Walks the tokens of the HIERARCHY section, keeping line numbers for errors."""

    def __init__(self, lines: list[tuple[int, list[str]]], path: str | None):
        self.toks = [(n, t) for n, ts in lines for t in ts]
        self.pos = 0
        self.path = path
        self.notes: list[str] = []  # what was read otherwise than written

    def error(self, message: str, line: int | None = None) -> BvhError:
        if line is None:
            line = self.toks[min(self.pos, len(self.toks) - 1)][0] if self.toks else 0
        return BvhError(message, line, self.path)

    def peek(self) -> str | None:
        return self.toks[self.pos][1] if self.pos < len(self.toks) else None

    @property
    def line(self) -> int:
        return self.toks[min(self.pos, len(self.toks) - 1)][0] if self.toks else 0

    def next(self, what: str) -> tuple[int, str]:
        if self.pos >= len(self.toks):
            raise self.error(f"unexpected end of file, expected {what}")
        tok = self.toks[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        n, t = self.next(repr(word))
        if t.upper() != word.upper():
            if self.pos == 1:  # not a BVH file at all: say so, never quote what it holds
                raise self.error(f"not a BVH file (it does not start with {word!r})", n)
            raise self.error(f"expected {word!r}, found {_shown(t)}", n)
        return n

    def number(self, what: str) -> float:
        n, t = self.next(what)
        try:
            v = float(t)
        except ValueError:
            raise self.error(f"expected a number ({what}), found {_shown(t)}", n) from None
        if not math.isfinite(v):
            raise self.error(f"{what} is not finite: {t!r}", n)
        return v

    def rest_of_line(self) -> tuple[int, str]:
        """The tokens left on the current token's line (a joint name may hold spaces)."""
        if self.pos >= len(self.toks):
            raise self.error("unexpected end of file, expected a joint name")
        n = self.toks[self.pos][0]
        words = []
        while self.pos < len(self.toks) and self.toks[self.pos][0] == n \
                and self.toks[self.pos][1] not in "{}":
            words.append(self.toks[self.pos][1])
            self.pos += 1
        if not words:
            raise self.error("missing joint name", n)
        return n, " ".join(words)


_CHANNEL = re.compile(r"^([XYZ])(position|rotation)$", re.IGNORECASE)


MAX_DEPTH = 100_000  # nesting deeper than any real rig (read without recursion anyway)


def _parse_hierarchy(cur: _Cursor) -> list[_Node]:
    """The joints in file order, read with an explicit stack (no recursion limit) and a
    name set, so the time is linear in the number of joints."""
    cur.expect("HIERARCHY")
    cur.expect("ROOT")
    nodes: list[_Node] = []
    names: set[str] = set()
    stack: list[tuple[int, bool]] = []  # (node index, seen OFFSET) of the open joints

    def open_joint(parent: int) -> None:
        line, name = cur.rest_of_line()
        if name in names:
            raise cur.error(f"duplicate joint name {name!r}", line)
        if len(stack) >= MAX_DEPTH:
            raise cur.error(f"joints nested more than {MAX_DEPTH} deep: not a rig", line)
        names.add(name)
        nodes.append(_Node(name, parent, np.zeros(3), line))
        stack.append((len(nodes) - 1, False))
        cur.expect("{")

    open_joint(-1)
    while stack:
        index, seen_offset = stack[-1]
        node = nodes[index]
        name = node.name
        n, tok = cur.next("'}'")
        word = tok.upper()
        if word == "}":
            if not seen_offset:
                raise cur.error(f"joint {name!r} has no OFFSET", node.line)
            stack.pop()
        elif word == "OFFSET":
            node.offset = np.array([cur.number("OFFSET x"), cur.number("OFFSET y"),
                                    cur.number("OFFSET z")])
            stack[-1] = (index, True)
        elif word == "CHANNELS":
            count = cur.number("channel count")
            if count != int(count) or not 0 <= count <= 6:
                raise cur.error(f"bad channel count {count:g}", n)
            for _ in range(int(count)):
                cn, ch = cur.next("a channel name")
                m = _CHANNEL.match(ch)
                if not m:
                    raise cur.error(f"unknown channel {ch!r} in joint {name!r}", cn)
                canon = m.group(1).upper() + m.group(2).lower()
                if canon in node.channels:
                    raise cur.error(f"channel {ch!r} repeated in joint {name!r}", cn)
                node.channels.append(canon)
        elif word == "JOINT":
            open_joint(index)
        elif word == "END":
            en, site = cur.next("'Site'")
            if site.upper() != "SITE":
                raise cur.error(f"expected 'End Site', found 'End {site}'", en)
            # some exporters name the end site on its line ("End Site HeadTop_End")
            while cur.peek() not in (None, "{") and cur.toks[cur.pos][0] == en:
                cur.pos += 1
            cur.expect("{")
            if cur.peek() == "}":  # "End Site { }" (some exporters): no tip to place
                end = np.zeros(3)
                cur.notes.append(f"line {en}: joint {name!r}'s End Site has no OFFSET: read "
                                 "as a zero offset (its tip is placed as for a joint "
                                 "without an end site)")
            else:
                cur.expect("OFFSET")
                end = np.array([cur.number("End Site x"), cur.number("End Site y"),
                                cur.number("End Site z")])
            cur.expect("}")
            if node.end_site is not None:
                raise cur.error(f"joint {name!r} has two End Sites", en)
            node.end_site = end
        else:
            raise cur.error(f"unexpected {_shown(tok)} in joint {name!r}", n)
    if cur.peek() is not None and cur.peek().upper() == "ROOT":
        raise cur.error("a second ROOT: the file holds more than one skeleton (a prop or "
                        "another figure beside the first); rotograph reads one: export the "
                        "figure alone")
    return nodes


def _parse_motion(lines: list[tuple[int, list[str]]], start: int, n_channels: int,
                  path: str | None, need_motion: bool = True
                  ) -> tuple[np.ndarray, int, float, list[str]]:
    """(F, C) values, declared frame count, frame time, warnings. `need_motion` False: no
    MOTION, no frame or no usable frame time are notes, not errors (see the module doc)."""
    if start >= len(lines) or lines[start][1][0].upper() != "MOTION":
        n = lines[start][0] if start < len(lines) else (lines[-1][0] if lines else 0)
        if need_motion or start < len(lines):  # (something else after the hierarchy)
            raise BvhError("expected MOTION after the hierarchy", n, path)
        return (np.zeros((0, n_channels)), 0, REST_FRAME_TIME,
                ["no MOTION section: read as the rest pose"])
    notes: list[str] = []
    i = start + 1

    def header(label: str) -> tuple[int, str]:
        nonlocal i
        if i >= len(lines):
            raise BvhError(f"missing '{label}' line", lines[-1][0], path)
        n, toks = lines[i]
        text = _header_text(toks)
        if not text.upper().startswith(label.upper()):
            raise BvhError(f"expected '{label}', found {_shown(text)}", n, path)
        i += 1
        return n, text[len(label):].strip()

    n, v = header("Frames:")
    try:
        declared = int(v)
    except ValueError:
        raise BvhError(f"bad frame count {v!r}", n, path) from None
    if declared < 0:
        raise BvhError(f"negative frame count {declared}", n, path)
    if not need_motion and (i >= len(lines) or not _header_text(lines[i][1]).upper()
                            .startswith("FRAME TIME:")):
        frame_time, v = 0.0, None  # no Frame Time line: the frames follow at once
        notes.append("no 'Frame Time:' line; the rate is not known (skeleton only)")
    else:
        n, v = header("Frame Time:")
        try:
            frame_time = float(v)
        except ValueError:
            if need_motion:
                raise BvhError(f"bad frame time {v!r}", n, path) from None
            frame_time = 0.0
    if not (math.isfinite(frame_time) and frame_time > 0):
        if need_motion:
            raise BvhError(f"frame time must be positive, got {v!r}", n, path)
        if v is not None:
            notes.append(f"line {n}: frame time {_shown(v)} is not a positive number; the "
                         "rate is not known (skeleton only)")
        frame_time = REST_FRAME_TIME

    frames: list[np.ndarray] = []
    buf: list[float] = []
    buf_line = 0
    for n, toks in lines[i:]:
        if len(frames) >= declared:
            notes.append(f"line {n}: more frame lines than 'Frames: {declared}'; extra ignored")
            break
        if not buf:
            buf_line = n
        try:
            buf.extend(float(t) for t in toks)
        except ValueError:
            bad = next(t for t in toks if not _is_float(t))
            raise BvhError(f"expected a number in frame {len(frames)}, found {_shown(bad)}",
                           n, path) from None
        if len(buf) > n_channels:
            raise BvhError(
                f"frame {len(frames)} (from line {buf_line}) has {len(buf)} values, the "
                f"hierarchy declares {n_channels} channels", n, path)
        if len(buf) == n_channels:
            frames.append(np.array(buf))
            buf = []
    if buf:
        notes.append(f"line {buf_line}: last frame incomplete ({len(buf)} of {n_channels} "
                     "values), dropped")
    if len(frames) < declared:
        notes.append(f"'Frames: {declared}' but only {len(frames)} complete frames; "
                     "kept those")
    values = np.array(frames).reshape(len(frames), n_channels)
    if not np.all(np.isfinite(values)):
        raise BvhError("motion data holds non-finite values", 0, path)
    return values, declared, frame_time, notes


def _header_text(toks: list[str]) -> str:
    """A MOTION header line with its colon spaced one way: "Frames : 10", "Frames:10" and
    "FRAME TIME:\t0.03" are written by exporters as well as "Frames: 10"."""
    return re.sub(r"\s*:\s*", ": ", " ".join(toks), count=1)


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


# --- building the skeleton and clip ------------------------------------------------------

def _rotation_order(channels: list[str]) -> str:
    letters = "".join(c[0] for c in channels if c.endswith("rotation"))
    return letters + "".join(a for a in _AXES if a not in letters) if letters else DEFAULT_ORDER


MAX_BVH_BYTES = 1024 * 2**20  # hours of dense mocap; /dev/zero and the like are refused


def read_bvh_data(path: str | Path, scale: float | str | None = None,
                  up: str = "Y", need_motion: bool = True) -> BvhData:
    """Read a BVH file with everything it holds; see the module doc for the rules."""
    from nodegraph.fileio import UnreadableFile, read_bounded

    path = Path(path)
    try:
        raw = read_bounded(path, MAX_BVH_BYTES, "BVH file")
    except UnreadableFile as e:
        raise BvhError(str(e).removeprefix(f"{path}: "), 0, str(path)) from None
    except OSError as e:
        raise BvhError(f"cannot read: {e.strerror or e}", 0, str(path)) from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 (PowerShell's `>`, .NET tools)
        text, legacy = raw.decode("utf-16", errors="replace"), ""
    else:
        try:
            text, legacy = raw.decode("utf-8"), ""
        except UnicodeDecodeError as exc:  # Windows tools write names in their code page
            text = raw.decode("cp1252", errors="replace")
            legacy = (f"not UTF-8 (byte {exc.start}): read as Windows-1252/Latin-1 text, "
                      "so accented joint names keep their letters")
    data = parse_bvh(text, scale=scale, name=path.stem, path=str(path), up=up,
                     need_motion=need_motion)
    if legacy:
        data.warnings.insert(0, legacy)
    return data


def _position_channels(nodes: list[_Node], values: np.ndarray) -> dict[int, np.ndarray]:
    """Per joint with position channels: its (F, 3) translation in file units (an axis
    without a channel keeps the OFFSET's value)."""
    out: dict[int, np.ndarray] = {}
    col = 0
    for j, nd in enumerate(nodes):
        for ch in nd.channels:
            if ch.endswith("position"):
                if j not in out:
                    out[j] = np.tile(nd.offset, (len(values), 1)).astype(float)
                out[j][:, _AXES.index(ch[0])] = values[:, col]
            col += 1
    return out


def _rest_points(nodes: list[_Node], offsets: np.ndarray) -> np.ndarray:
    """Rest joint positions and end sites (file units), for reading the frame off."""
    pos = np.zeros((len(nodes), 3))
    ends = []
    for j, nd in enumerate(nodes):
        pos[j] = offsets[j] if nd.parent < 0 else pos[nd.parent] + offsets[j]
        if nd.end_site is not None:
            ends.append(pos[j] + nd.end_site)
    return np.vstack([pos, np.array(ends).reshape(-1, 3)])


_COMMA_NUMBER = re.compile(r"(?<=\d),(?=\d)")
_POINT_NUMBER = re.compile(r"\d\.\d")


def _decimal_points(text: str) -> tuple[str, str]:
    """The text with decimal commas as points, and a note, for a file written under a
    locale that writes them (0,0333333): BVH separates numbers by white space, so a comma
    between digits in a file with no decimal point anywhere is one."""
    if _POINT_NUMBER.search(text) or not _COMMA_NUMBER.search(text):
        return text, ""
    return (_COMMA_NUMBER.sub(".", text),
            "numbers written with decimal commas (0,5: a locale that writes them): read as "
            "decimal points")


def parse_bvh(text: str, scale: float | str | None = None, name: str = "bvh",
              path: str | None = None, up: str = "Y", need_motion: bool = True) -> BvhData:
    """Read BVH text into Y-up metres.

    `scale` = metres per file unit (None: centimetres; "auto": read off the rest pose's
    height, see `skeleton_frame`); `up` = the file's up axis ("Y", "Z", "-Y", "-Z", "X", "-X",
    or "auto": Z when the rest pose stands along Z). The figure is rotated to Y-up."""
    auto_scale = isinstance(scale, str) and scale.lower() == "auto"
    if not auto_scale:
        scale = DEFAULT_SCALE if scale is None else float(scale)
        if not scale > 0:
            raise ValueError(f"scale must be positive, got {scale}")
    text, commas = _decimal_points(text.removeprefix("\ufeff"))  # a UTF-8 byte-order mark
    lines = _lines(text)
    motion_at = next((k for k, (_, ts) in enumerate(lines) if ts[0].upper() == "MOTION"),
                     len(lines))
    cur = _Cursor(lines[:motion_at], path)
    nodes = _parse_hierarchy(cur)
    if cur.peek() is not None:
        raise cur.error(f"unexpected {_shown(cur.peek() or '')} after the hierarchy")
    n_channels = sum(len(nd.channels) for nd in nodes)
    values, declared, frame_time, notes = _parse_motion(lines, motion_at, n_channels, path,
                                                        need_motion)
    notes[:0] = ([commas] if commas else []) + cur.notes
    if values.shape[0] == 0:
        if need_motion:
            raise BvhError("the file has no complete frame of motion", 0, path)
        if declared or motion_at < len(lines):
            notes.append("no frame of motion: read as the rest pose")
        values = np.zeros((1, n_channels))  # the rest pose: every channel zero
        c = 0
        for nd in nodes:
            for ch in nd.channels:  # position channels hold the joint's offset
                if ch.endswith("position"):
                    values[0, c] = nd.offset[_AXES.index(ch[0])]
                c += 1
    F = values.shape[0]

    file_offsets = np.array([nd.offset for nd in nodes])
    positions = _position_channels(nodes, values)
    # the rest pose the frame and unit are read off: a joint keyed with position channels
    # stands where they put it (some exporters write OFFSET 0 0 0 under six channels)
    rest = file_offsets.copy()
    for j, trans in positions.items():
        if j:
            rest[j] = np.median(trans, axis=0)
    points = _rest_points(nodes, rest)
    up_name = skeleton_frame.detect_up(points) if up.lower() == "auto" else up.upper()
    M = skeleton_frame.up_matrix(up_name)
    facing = "+Z" if up_name == "Y" else {"Z": "-Y"}.get(up_name, "")
    if up.lower() == "auto" and skeleton_frame.faces_back(points[:len(nodes)] @ M.T,
                                                           [nd.name for nd in nodes]):
        M = skeleton_frame.HALF_TURN @ M  # still a proper rotation onto signed axes
        facing = {"Y": "-Z", "Z": "+Y"}[up_name]
        notes.append(f"the figure faces {facing} in the file (read off its left and right "
                     "joints): turned a half turn more, to face +Z")
    unit_name = None
    if auto_scale:
        height = float(np.ptp(points @ M.T, axis=0)[1]) if len(points) else 0.0
        unit_name, scale = skeleton_frame.detect_unit(height)
    offsets = file_offsets * scale
    channels = np.zeros((F, len(nodes), 3))
    root = np.tile(offsets[0], (F, 1))
    translations: dict[str, np.ndarray] = {}
    col = 0
    for j, nd in enumerate(nodes):
        order = _rotation_order(nd.channels)
        for ch in nd.channels:
            if ch.endswith("rotation"):
                channels[:, j, order.index(ch[0])] = values[:, col]
            col += 1
        if j not in positions:
            continue
        trans = positions[j] * scale
        if j == 0:
            root = trans
        elif np.allclose(trans, trans[0], atol=CONSTANT_M, rtol=0):
            # a constant translation channel is the joint's offset (Blender writes one on
            # every joint, varying in the last printed digit: the OFFSET it agrees with is
            # kept exact, so a zero-length bone stays zero)
            if not np.allclose(trans, offsets[j], atol=CONSTANT_M, rtol=0):
                offsets[j] = trans.mean(axis=0)
        else:
            translations[nd.name] = trans @ M.T
            notes.append(f"joint {nd.name!r}: translation channels vary over the clip; the "
                         "Clip keeps its rotations only (values in BvhData.translations)")

    orders = [_rotation_order(nd.channels) for nd in nodes]
    if not np.array_equal(M, np.eye(3)):  # rotate the figure: exact on offsets, Euler
        offsets, root = offsets @ M.T, root @ M.T
        for j in range(len(nodes)):
            orders[j], signs = skeleton_frame.convert_order(orders[j], M)
            channels[:, j] *= signs
    ends = [None if nd.end_site is None or not np.linalg.norm(nd.end_site) > 0
            else tuple(float(v) for v in M @ nd.end_site * scale) for nd in nodes]
    parents = np.array([nd.parent for nd in nodes])
    tips = limb_tips(parents, offsets)
    for j, end in straight_on_ends(parents, offsets, tips, ends).items():
        tips[j], ends[j] = None, end  # e.g. a head whose children are only the eyes
    joints = tuple(Joint(name=nd.name, parent=nd.parent,
                         offset=tuple(float(v) for v in offsets[j]), order=orders[j],
                         tip=tips[j], end_site=ends[j]) for j, nd in enumerate(nodes))
    skeleton = Skeleton(name=name, joints=joints, unit_scale=scale)
    clip = Clip(skeleton, 1.0 / frame_time, root, channels)
    return BvhData(skeleton, clip, frame_time, declared, scale, translations, notes,
                   up=up_name, unit=unit_name, facing=facing)


def read_bvh(path: str | Path, scale: float | str | None = None, up: str = "Y"
             ) -> tuple[Skeleton, Clip]:
    """Read any BVH file into (Skeleton, Clip) in metres; issues BvhWarning for oddities."""
    data = read_bvh_data(path, scale, up)
    for note in data.warnings:
        warnings.warn(f"{path}: {note}", BvhWarning, stacklevel=2)
    return data.skeleton, data.clip


# --- writing ---------------------------------------------------------------------------

def unit_scale(unit: str | float) -> float:
    """Metres per file unit for "cm", "m", "mm" or a positive number."""
    if isinstance(unit, str):
        try:
            return UNITS[unit.lower()]
        except KeyError:
            raise ValueError(f"unknown unit {unit!r}; use one of {sorted(UNITS)} "
                             "or metres per unit") from None
    s = float(unit)
    if not s > 0:
        raise ValueError(f"unit scale must be positive, got {unit}")
    return s


def sanitise_name(name: str) -> str:
    """A BVH-safe joint name: whitespace and odd characters become '_'."""
    out = re.sub(r"[^A-Za-z0-9_.:\-]+", "_", name.strip())
    return out or "joint"


def bvh_names(skeleton: Skeleton) -> list[str]:
    """Sanitised, unique joint names in skeleton order (what `bvh_text` writes)."""
    names: list[str] = []
    for n in skeleton.names:
        base = s = sanitise_name(n)
        k = 2
        while s in names:
            s, k = f"{base}_{k}", k + 1
        names.append(s)
    return names


def bvh_numbers(values: np.ndarray) -> str:
    """Numbers as a BVH line writes them: 7 decimals, space-separated."""
    # 7 decimals: angles kept to 5e-8 degrees, centimetres to 5e-10 m. One %-format of
    # the row's Python floats: the same text as a format per value, a third of the time
    # (a long clip's motion table was most of the BVH writer's)
    row = np.asarray(values, float).ravel().tolist()
    return ("%.7f " * len(row))[:-1] % tuple(row)


def _hierarchy(skeleton: Skeleton, units: float) -> list[str]:
    names = bvh_names(skeleton)
    children = {i: skeleton.children(i) for i in range(len(skeleton))}
    out = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        j = skeleton.joints[i]
        pad = "\t" * depth
        if not re.fullmatch(r"[XYZ]{3}", j.order):
            raise ValueError(f"joint {j.name!r}: order {j.order!r} is not three of X, Y, Z")
        rot = " ".join(f"{a}rotation" for a in j.order)
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {names[i]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {bvh_numbers(np.asarray(j.offset) / units)}")
        if j.parent < 0:
            out.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}")
        else:
            out.append(f"{pad}\tCHANNELS 3 {rot}")
        for k in children[i]:
            emit(k, depth + 1)
        if not children[i]:  # BVH allows an End Site only in a leaf
            end = np.zeros(3) if j.end_site is None else np.asarray(j.end_site) / units
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {bvh_numbers(end)}",
                    f"{pad}\t}}"])
        out.append(f"{pad}}}")

    emit(0, 0)
    return out


def _file_order(skeleton: Skeleton) -> list[int]:
    """Joints in the depth-first order the hierarchy is written (= motion column order)."""
    order: list[int] = []

    def walk(i: int) -> None:
        order.append(i)
        for k in skeleton.children(i):
            walk(k)

    walk(0)
    return order


def bvh_text(clip: Clip, unit: str | float = "cm") -> str:
    """The BVH file for `clip`: rest pose = skeleton offsets, Y-up, in `unit`."""
    skel = clip.skeleton
    if sum(1 for j in skel.joints if j.parent < 0) != 1 or skel.joints[0].parent >= 0:
        raise ValueError("BVH needs exactly one root, the first joint")
    units = unit_scale(unit)
    lines = _hierarchy(skel, units)
    order = _file_order(skel)
    table = np.concatenate([clip.root / units,
                            clip.channels[:, order, :].reshape(clip.n_frames, -1)], axis=1)
    lines += ["MOTION", f"Frames: {clip.n_frames}", f"Frame Time: {1.0 / clip.fps!r}"]
    lines += [bvh_numbers(row) for row in table]
    return "\n".join(lines) + "\n"


def write_bvh(clip: Clip, path: str | Path, unit: str | float = "cm") -> Path:
    """Write `clip` as BVH atomically (a failed write leaves the old file)."""
    from nodegraph.fileio import atomic_write

    return atomic_write(path, bvh_text(clip, unit))
