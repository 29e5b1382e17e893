"""Stick traces: per keyframe, one 2D segment per link per view (the `rotograph.trace`
format; rules for every format: docs/design.md §5 "File formats").

A segment runs from the link's own joint to its tip, in image pixels (u right, v down).
`Trace` is the whole document; `TraceKey` is one keyframe of it and is what the
`rotoscope.stick_trace` node hands downstream, keyed by frame. Values are immutable:
the editing API (nodes.rotoscope.stick_trace) returns new objects.
"""

from __future__ import annotations

import hashlib
import json
import marshal
import math
import os
import re
import sys
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import chain
from typing import Any

import numpy as np

from nodegraph.fileio import UnreadableFile, atomic_write, file_identity, read_bounded_text

from .skeleton import Skeleton

FORMAT = "rotograph.trace"
VERSION = 1

TRACED, INTERPOLATED, TRACKED = "traced", "interpolated", "tracked"
DETECTED = "detected"  # a pose detector's suggestion (rotoscope.detect_pose)
PROVENANCES = (TRACED, INTERPOLATED, TRACKED, DETECTED)
ZERO_LENGTH_PX = 1e-6  # a segment shorter than this carries no direction


class TraceFormatError(ValueError):
    """A trace file or dict that cannot be read (wrong format, newer version, bad shape)."""


@dataclass(frozen=True)
class ViewInfo:
    name: str
    source: str  # footage path as written (relative paths are kept relative)
    size: tuple[int, int]  # (width, height) pixels


MAX_TRACE_BYTES = 256 * 2**20  # a long shot traced in many views is a few MiB
MAX_FRAME = 10**9  # a keyframe number beyond this is a typo, not a shot


def frame_number(value: Any, where: str = "keyframe") -> int:
    """A keyframe number: a whole number >= 0 (5.0 is 5; 5.7, -10, true, "3" are errors,
    never silently 5 or a longer clip)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TraceFormatError(f"{where}: a frame number is a whole number >= 0, got {value!r}")
    f = float(value)
    if not (np.isfinite(f) and f.is_integer() and 0 <= f <= MAX_FRAME):
        raise TraceFormatError(f"{where}: a frame number is a whole number in 0..{MAX_FRAME}, "
                               f"got {value!r}")
    return int(f)


def frame_numbers(values: Any, where: str = "keyframes") -> list[int]:
    if not isinstance(values, (list, tuple)):
        raise TraceFormatError(f"{where}: expected a list of frame numbers, got {values!r}")
    return [frame_number(v, f"{where}[{i}]") for i, v in enumerate(values)]


def _finite_angles(values: Mapping[str, Any], where: str) -> dict[str, float]:
    out = {}
    for k, t in values.items():
        try:
            x = float(t)
        except (TypeError, ValueError):
            raise TraceFormatError(f"{where} {k!r}: {t!r} is not a number") from None
        if not math.isfinite(x):  # a Python float: numpy's ufunc cost ~1 us an angle
            raise TraceFormatError(f"{where} {k!r}: {t!r} is not a finite angle")
        out[sys.intern(str(k))] = x
    return out


def _segment(value: Any, where: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TraceFormatError(f"{where}: segment is not numeric: {value!r}") from None
    if a.shape != (2, 2):
        raise TraceFormatError(f"{where}: a segment is [[u0, v0], [u1, v1]], got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise TraceFormatError(f"{where}: segment has a non-finite coordinate")
    a.setflags(write=False)
    return a


_PAIR = {2}  # a segment: two points; a point: two coordinates


def _segments(links: Mapping[str, Any], where: str,
              stacks: dict[str, tuple[tuple[str, ...], np.ndarray]] | None = None,
              view: str = "") -> dict[str, np.ndarray]:
    """All of a view's segments parsed as one (n, 2, 2) array (read-only rows of it); the
    one-by-one path only when something is wrong, to name the bad segment. `stacks`:
    given, the view's (names, array) is put there (`TraceKey.segment_array` reads it)."""
    vals = list(links.values())
    if not vals:
        return {}
    try:
        if all(type(s) is np.ndarray and s.shape == (2, 2) for s in vals):
            # (2, 2) arrays (a node's in-betweens, a decoded key): stacked in one copy;
            # iterating their rows from Python was most of making an in-between key
            a = np.array(vals, dtype=np.float64)
        else:  # [[u0, v0], [u1, v1]] each: flattened by itertools (np.array on nested
            # lists is slow)
            # every value a pair of pairs, checked in C (a generator over the values
            # was a third of parsing a view); anything without a length: TypeError
            if set(map(len, vals)) != _PAIR or \
                    set(map(len, chain.from_iterable(vals))) != _PAIR:
                raise ValueError
            a = np.fromiter(chain.from_iterable(chain.from_iterable(vals)), np.float64,
                            4 * len(vals)).reshape(-1, 2, 2)
    except (TypeError, ValueError):
        a = None
    if a is None or not np.isfinite(a).all():
        return {str(k): _segment(s, f"{where} link {k!r}") for k, s in links.items()}
    a.setflags(write=False)
    names = tuple(map(sys.intern, map(str, links)))  # one string a name (see _streamed)
    if stacks is not None:
        stacks[view] = (names, a)
    return dict(zip(names, a, strict=True))


def _point(value: Any, where: str) -> np.ndarray:
    if type(value) is list and len(value) == 2 and type(value[0]) is float and \
            type(value[1]) is float and math.isfinite(value[0]) and math.isfinite(value[1]):
        a = np.array(value)  # the usual [u, v] of finite floats: no numpy checks
        a.setflags(write=False)
        return a
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TraceFormatError(f"{where}: point is not numeric: {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise TraceFormatError(f"{where}: a point is [u, v] of finite numbers, got {value!r}")
    a.setflags(write=False)
    return a


def _confidence(value: Any, where: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in value)
    except (TypeError, ValueError):
        raise TraceFormatError(f"{where}: confidence is [joint, tip] numbers, got {value!r}"
                               ) from None
    if not (0.0 <= a <= 1.0 and 0.0 <= b <= 1.0):
        raise TraceFormatError(f"{where}: confidence must be in [0, 1], got {value!r}")
    return (a, b)


@dataclass(frozen=True, eq=False)
class TraceKey:
    """One keyframe: segments[view][link] is a read-only (2, 2) array [[u0, v0], [u1, v1]]."""

    frame: int
    segments: Mapping[str, Mapping[str, np.ndarray]]
    twist: Mapping[str, float] = field(default_factory=dict)  # link -> degrees about its axis
    root: Mapping[str, np.ndarray] = field(default_factory=dict)  # view -> (2,) root mark
    provenance: Mapping[str, Mapping[str, str]] = field(default_factory=dict)  # absent = traced
    # True when the figure was drawn as one connected stick figure (each link starts at its
    # parent's tip); False when segments were drawn independently.
    connected: bool = True
    # view -> link -> (joint end, tip end) confidence in [0, 1] of a suggested segment
    # (detections); absent for traced segments
    confidence: Mapping[str, Mapping[str, tuple[float, float]]] = field(default_factory=dict)
    # link -> world heading of the link's front about +Y, degrees (0 = facing +Z, the
    # front camera; +90 = facing +X); the solver turns it into the local twist exactly
    heading: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Normalise to plain dicts of read-only float arrays so equality/hashing are stable.
        f = frame_number(self.frame)
        stacks: dict[str, tuple[tuple[str, ...], np.ndarray]] = {}
        segs = {sys.intern(str(v)): _segments(links, f"frame {f} view {v!r}", stacks,
                                              sys.intern(str(v)))
                for v, links in self.segments.items()}
        self.__dict__["_stacks"] = stacks  # each view's segments as parsed, one array
        prov = {str(v): {str(k): str(p) for k, p in links.items() if p != TRACED}
                for v, links in self.provenance.items()}
        for v, links in prov.items():
            for k, p in links.items():
                if p not in PROVENANCES:
                    raise TraceFormatError(
                        f"frame {f} view {v!r} link {k!r}: provenance {p!r} is not one of "
                        f"{', '.join(PROVENANCES)}")
        object.__setattr__(self, "frame", f)
        object.__setattr__(self, "segments", segs)
        object.__setattr__(self, "twist", _finite_angles(self.twist, f"frame {f} twist"))
        object.__setattr__(self, "heading", _finite_angles(self.heading, f"frame {f} heading"))
        object.__setattr__(self, "root", {sys.intern(str(v)): _point(p, f"frame {f} root {v!r}")
                                          for v, p in self.root.items()})
        object.__setattr__(self, "provenance", {v: d for v, d in prov.items() if d})
        object.__setattr__(self, "connected", bool(self.connected))
        object.__setattr__(self, "confidence", {
            str(v): {str(k): _confidence(c, f"frame {f} view {v!r} link {k!r}")
                     for k, c in links.items()} for v, links in self.confidence.items()
            if links})

    @classmethod
    def computed(cls, frame: int, stacks: Mapping[str, tuple[tuple[str, ...], np.ndarray]],
                 twist: Mapping[str, float], root: Mapping[str, np.ndarray],
                 provenance: Mapping[str, Mapping[str, str]], connected: bool) -> TraceKey:
        """A key a node computed from checked keys (in-betweens: splines through traced
        segments), taken as it is: each view's segments as (link names, read-only
        (n, 2, 2) float array of finite values), twists as floats, root marks as finite
        (2,) arrays, provenance of known values. The same key, field for field and byte
        for byte, as `TraceKey(frame, segments, ...)` makes from them, without the parse
        and checks of each segment, point and angle (most of making an in-between key)."""
        key = object.__new__(cls)
        roots = {}
        for v, p in root.items():
            r = np.array(p, dtype=np.float64)  # its own copy, as the parse makes
            r.setflags(write=False)
            roots[str(v)] = r
        key.__dict__.update(
            frame=int(frame),
            segments={v: dict(zip(names, a, strict=True)) for v, (names, a) in stacks.items()},
            twist={str(k): float(t) for k, t in twist.items()}, root=roots,
            provenance={v: {k: p for k, p in d.items() if p != TRACED}
                        for v, d in provenance.items() if any(p != TRACED for p in d.values())},
            connected=bool(connected), confidence={}, heading={}, _stacks=dict(stacks))
        return key

    def provenance_of(self, view: str, link: str) -> str:
        return self.provenance.get(view, {}).get(link, TRACED)

    def with_points(self, segments: dict[str, dict[str, np.ndarray]],
                    root: dict[str, np.ndarray]) -> TraceKey:
        """A copy with these segments and root marks and everything else kept, taken as
        they are: read-only float (2, 2) and (2,) arrays a node computed from this key's
        own (a joint merge), so the parse and checks of a new key are skipped."""
        import copy

        new = copy.copy(self)  # no __init__: the fields are set as given
        new.__dict__.pop("_digest_cache", None)  # the content changed: hash it anew
        new.__dict__.pop("_json_cache", None)  # and write it anew
        new.__dict__.pop("_stacks", None)  # and gather it anew
        new.__dict__.pop("_arrays", None)
        object.__setattr__(new, "segments", segments)
        object.__setattr__(new, "root", root)
        return new

    def segment(self, view: str, link: str) -> np.ndarray | None:
        return self.segments.get(view, {}).get(link)

    def segment_array(self, views: tuple[str, ...], links: tuple[str, ...]) -> np.ndarray:
        """(V, L, 2, 2) read-only: the segment of each link in each view, NaN where not
        traced. Made once per key and (views, links) (keys are immutable): the
        triangulation, the fit and the link uncertainty each gathered every segment of
        every key again, ~0.5 ms a node at 18 keys."""
        arrays = self.__dict__.setdefault("_arrays", {})
        got = arrays.get((views, links))
        if got is None:
            got = np.full((len(views), len(links), 2, 2), np.nan)
            stacks = self.__dict__.get("_stacks") or {}
            for v, view in enumerate(views):
                segs = self.segments.get(view)
                if not segs:
                    continue
                names, a = stacks.get(view) or (tuple(segs), np.array(list(segs.values()),
                                                                      float).reshape(-1, 2, 2))
                at, rows = _columns(names, links)
                got[v, at] = a if rows is None else a[rows]
            got.setflags(write=False)
            arrays[(views, links)] = got
        return got

    def json_line(self) -> str:
        """The key as one line of JSON, made once per key (keys are immutable): saving a
        long trace after a one-key edit writes only that key anew."""
        text = self.__dict__.get("_json_cache")
        if text is None:
            text = json.dumps(self.to_dict())
            object.__setattr__(self, "_json_cache", text)
        return text

    def to_dict(self) -> dict:
        d: dict[str, Any] = {
            "frame": self.frame,
            "segments": {v: {k: s.tolist() for k, s in links.items()}
                         for v, links in self.segments.items()},
            "twist": dict(self.twist),
            "root": {v: p.tolist() for v, p in self.root.items()},
        }
        if self.provenance:
            d["provenance"] = {v: dict(links) for v, links in self.provenance.items()}
        if not self.connected:
            d["connected"] = False
        if self.confidence:
            d["confidence"] = {v: {k: list(c) for k, c in links.items()}
                               for v, links in self.confidence.items()}
        if self.heading:
            d["heading"] = dict(self.heading)
        return d

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> TraceKey:
        if "frame" not in d:
            raise TraceFormatError(f"a keyframe needs a 'frame': {sorted(d)}")
        where = f"keyframe {d['frame']!r}"
        for part in ("segments", "twist", "root", "provenance", "confidence", "heading"):
            if not isinstance(d.get(part, {}), Mapping):
                raise TraceFormatError(f"{where}: {part} must be an object")
        for part in ("segments", "provenance", "confidence"):
            for view, links in d.get(part, {}).items():
                if not isinstance(links, Mapping):
                    raise TraceFormatError(f"{where}: {part} of view {view!r} must be an "
                                           "object of link -> value")
        return TraceKey(frame=frame_number(d["frame"], "keyframe frame"),
                        segments=d.get("segments", {}),
                        twist=d.get("twist", {}), root=d.get("root", {}),
                        provenance=d.get("provenance", {}),
                        connected=bool(d.get("connected", True)),
                        confidence=d.get("confidence", {}),
                        heading=d.get("heading", {}))

    def content_key(self) -> bytes:
        """Stable bytes of every field: the engine keys this keyframe's recompute on it."""
        return self._digest

    @property
    def _digest(self) -> bytes:
        cached = self.__dict__.get("_digest_cache")
        if cached is None:
            # the arrays by their bytes (a walk over Python floats cost ~1 ms a key)
            h = hashlib.blake2b(digest_size=16)
            _put(h, f"{self.frame}|{int(self.connected)}")
            stacks = self.__dict__.get("_stacks") or {}
            for v in sorted(self.segments):
                links = self.segments[v]
                stack = stacks.get(v)
                if stack is not None and stack[0] == tuple(links):
                    # the view's segments as parsed, one array: its rows in name order
                    # are the same bytes as each segment's in turn (one copy, not ~30)
                    names, perm = _name_order(stack[0])
                    _put(h, "\0".join([v, *names]))
                    h.update((stack[1] if perm is None else stack[1].take(perm, axis=0)
                              ).tobytes())
                    continue
                names = sorted(links)
                _put(h, "\0".join([v, *names]))
                h.update(b"".join([links[n].tobytes() for n in names]))
            _put(h, repr(sorted(self.twist.items())))
            if self.heading:
                _put(h, "heading" + repr(sorted(self.heading.items())))
            for v in sorted(self.root):
                _put(h, v)
                h.update(np.ascontiguousarray(self.root[v]).tobytes())
            # (json.dumps makes an encoder per call, ~4 us: most keys have no provenance)
            _put(h, json.dumps(self.provenance, sort_keys=True) if self.provenance else "{}")
            cached = h.digest()
            object.__setattr__(self, "_digest_cache", cached)
        return cached

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TraceKey):
            return NotImplemented
        return self.content_key() == other.content_key()

    def __hash__(self) -> int:
        return hash(self.content_key())


def segment_stack(keys: Sequence[Any], views: Sequence[str], links: Sequence[str]
                  ) -> np.ndarray:
    """(K, V, L, 2, 2) the keys' traced segments, NaN where not traced: each TraceKey's
    `segment_array` (made once per key); keys of another kind (anything with `segments`
    by view and link) gathered in Python and placed with one indexed write (one per
    segment cost more), the segments joined in C."""
    vt, lt = tuple(views), tuple(links)
    K, V, L = len(keys), len(vt), len(lt)
    if K and all(hasattr(k, "segment_array") for k in keys):
        return np.stack([k.segment_array(vt, lt) for k in keys])
    px = np.full((K, V, L, 2, 2), np.nan)
    col = {name: c for c, name in enumerate(lt)}
    at: list[int] = []  # flat row (k * V + v) * L + link
    vals: list[Any] = []
    for k, key in enumerate(keys):
        for v, view in enumerate(vt):
            row = (k * V + v) * L
            for name, seg in key.segments.get(view, {}).items():
                c = col.get(name)
                if c is not None and seg is not None:
                    at.append(row + c)
                    vals.append(seg)
    if at:
        px.reshape(-1, 2, 2)[at] = np.concatenate(vals, axis=0).reshape(-1, 2, 2)
    return px


@lru_cache(maxsize=256)  # link orders are few; a stream of odd ones must not grow it
def _columns(names: tuple[str, ...], links: tuple[str, ...]
             ) -> tuple[np.ndarray, np.ndarray | None]:
    """Where a view's traced `names` go among `links` (columns), and which of its rows
    (None: all of them, in order) are among them (read only). Kept per pair: a trace's
    keys share a few link orders."""
    col = {n: c for c, n in enumerate(links)}
    pairs = [(col[n], i) for i, n in enumerate(names) if n in col]
    at = np.array([c for c, _ in pairs], dtype=np.int64)
    rows = None if len(pairs) == len(names) else np.array([i for _, i in pairs], np.int64)
    for a in (at, rows):
        if a is not None:
            a.flags.writeable = False
    return at, rows


@lru_cache(maxsize=256)  # a stream of odd orders must not grow it
def _name_order(names: tuple[str, ...]) -> tuple[tuple[str, ...], np.ndarray | None]:
    """`names` sorted, and the rows that put them in that order (None: already are; read
    only). Kept per tuple: a trace's keys share a few link orders."""
    perm = sorted(range(len(names)), key=names.__getitem__)
    if perm == list(range(len(names))):
        return names, None
    rows = np.array(perm, np.int64)
    rows.flags.writeable = False
    return tuple(names[i] for i in perm), rows


def _put(h: Any, text: str) -> None:
    b = text.encode()
    h.update(len(b).to_bytes(4, "little") + b)


@dataclass(frozen=True, eq=False)
class Trace:
    skeleton: str
    views: Mapping[str, ViewInfo]
    keyframes: Mapping[int, TraceKey]

    def __post_init__(self) -> None:
        for k, key in self.keyframes.items():
            if int(k) != key.frame:
                raise TraceFormatError(f"keyframe stored under {k} says frame {key.frame}")
        object.__setattr__(self, "views", dict(self.views))
        object.__setattr__(self, "keyframes",
                           {int(k): self.keyframes[k] for k in sorted(self.keyframes)})

    @property
    def frames(self) -> list[int]:
        return list(self.keyframes)

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        h.update(json.dumps(_header(self), sort_keys=True).encode())
        for key in self.keyframes.values():
            h.update(key.content_key())
        return h.digest()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trace):
            return NotImplemented
        return self.content_key() == other.content_key()

    def __hash__(self) -> int:
        return hash(self.content_key())


def _header(trace: Trace) -> dict:
    return {"skeleton": trace.skeleton,
            "views": {n: {"source": v.source, "size": list(v.size)}
                      for n, v in trace.views.items()}}


def trace_to_dict(trace: Trace) -> dict:
    return {"format": FORMAT, "version": VERSION, **_header(trace),
            "keyframes": [k.to_dict() for k in trace.keyframes.values()]}


def _migrate(d: Mapping[str, Any]) -> Mapping[str, Any]:
    """Check the header; older versions would be upgraded here (there are none yet)."""
    if not isinstance(d, Mapping):
        raise TraceFormatError(f"a trace is a JSON object, got {type(d).__name__}")
    fmt = d.get("format")
    if fmt != FORMAT:
        raise TraceFormatError(f"not a stick trace: format is {fmt!r}, expected {FORMAT!r}")
    version = d.get("version")
    if not isinstance(version, int) or version < 1:
        raise TraceFormatError(f"trace version must be a positive integer, got {version!r}")
    if version > VERSION:
        raise TraceFormatError(
            f"trace version {version} is newer than this rotograph reads (up to {VERSION}); "
            "upgrade rotograph to open it")
    return d


def trace_from_dict(d: Mapping[str, Any], kept: Mapping[bytes, TraceKey] | None = None,
                    made: dict[bytes, TraceKey] | None = None) -> Trace:
    """The trace of a document. With `made`, each keyframe's parsed key is recorded under
    a digest of its object as given; with `kept` (last time's `made`), a keyframe whose
    digest is there is that key again (the same object, its hash already known), not parsed anew:
    a one-key edit of a long trace then parses one key."""
    return _trace_of(d, None, kept, made)


def _trace_of(d: Mapping[str, Any], keyframes: Iterable[Any] | None,
              kept: Mapping[bytes, TraceKey] | None, made: dict[bytes, TraceKey] | None
              ) -> Trace:
    """`trace_from_dict` of the header `d` and `keyframes` (None: d's own list), checked
    in the same order."""
    d = _migrate(d)
    views = {}
    if not isinstance(d.get("views", {}), Mapping):
        raise TraceFormatError("views: expected an object of view name -> {source, size}")
    if keyframes is None:
        if not isinstance(d.get("keyframes", []), list):
            raise TraceFormatError("keyframes: expected a list of keyframe objects")
        keyframes = d.get("keyframes", [])
    for name, v in d.get("views", {}).items():
        size = v.get("size") if isinstance(v, Mapping) else None
        if not (isinstance(size, list | tuple) and len(size) == 2 and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                and 0 < x <= 1e6 and float(x).is_integer() for x in size)):
            raise TraceFormatError(f"view {name!r}: size must be [width, height] in whole "
                                   f"pixels, got {size!r}")
        views[str(name)] = ViewInfo(str(name), str(v.get("source", "")),
                                    (int(size[0]), int(size[1])))
    keys: dict[int, TraceKey] = {}
    for i, kd in enumerate(keyframes):
        if not isinstance(kd, Mapping):
            raise TraceFormatError(f"keyframes[{i}]: expected an object, got {type(kd).__name__}")
        text = _key_text(kd) if made is not None else None
        key = kept.get(text) if kept is not None and text is not None else None
        if key is None:
            key = TraceKey.from_dict(kd)
            _check_not_degenerate(key)
        if key.frame in keys:
            raise TraceFormatError(f"keyframe {key.frame} appears twice")
        if made is not None and text is not None:
            made[text] = key
        keys[key.frame] = key
    return Trace(skeleton=str(d.get("skeleton", "")), views=views, keyframes=keys)


def _key_text(kd: Mapping[str, Any]) -> bytes | None:
    """A digest of a keyframe object exactly as given (types, order and float bits: the
    C `marshal` encoder, ~50x cheaper than JSON text; only ever written, never read
    back), or None when it holds something else than plain data."""
    try:
        # version 2: binary floats and no back-references, so equal objects give equal
        # bytes whatever objects they share (version 3+ encodes shared objects as refs)
        return hashlib.blake2b(marshal.dumps(kd, 2), digest_size=16).digest()
    except (TypeError, ValueError):
        return None


def _check_not_degenerate(key: TraceKey) -> None:
    """A keyframe whose every segment has zero length in every view holds no direction
    at all (clicks without a drag): solving it gives arbitrary rotations."""
    segs = [s for links in key.segments.values() for s in links.values()]
    if segs and all(float(np.abs(s[1] - s[0]).max()) < 1e-9 for s in segs):
        raise TraceFormatError(f"frame {key.frame}: every segment has zero length (start = "
                               "end in every view): nothing to solve; trace the links or "
                               "delete the keyframe")


# The traces of the files last read or written in this process, by file identity (size,
# mtime): an editor stroke on a long file-backed trace would otherwise re-parse the whole
# file twice (the edit, then the node), about a second at 2,000 keys.
_KNOWN: OrderedDict[str, tuple[tuple, Trace]] = OrderedDict()
_KNOWN_FILES = 8


def _remember(path: str | os.PathLike, identity: tuple | None, trace: Trace) -> None:
    if identity is None or identity[1] < 0 or file_identity(path) != identity:
        return  # unreadable, or changed while it was read
    _KNOWN[identity[0]] = (identity, trace)
    _KNOWN.move_to_end(identity[0])
    while len(_KNOWN) > _KNOWN_FILES:
        _KNOWN.popitem(last=False)


def known_trace(path: str | os.PathLike) -> Trace | None:
    """The trace this process last read from or wrote to `path`, if the file is still
    exactly that one (same size and modification time); else None."""
    identity = file_identity(path)
    hit = _KNOWN.get(identity[0]) if identity else None
    return hit[1] if hit is not None and hit[0] == identity else None


def read_trace(path: str | os.PathLike, kept: Mapping[bytes, TraceKey] | None = None,
               made: dict[bytes, TraceKey] | None = None) -> Trace:
    identity = file_identity(path)
    trace = _parse_trace_file(path, kept, made)
    _remember(path, identity, trace)
    return trace


def _parse_trace_file(path: str | os.PathLike, kept: Mapping[bytes, TraceKey] | None,
                      made: dict[bytes, TraceKey] | None) -> Trace:
    try:
        text = read_bounded_text(path, MAX_TRACE_BYTES, "stick trace")
    except UnreadableFile as e:
        raise TraceFormatError(str(e)) from None
    try:
        return _streamed(text, kept, made)
    except Exception:  # noqa: BLE001 - the whole document's parse below decides
        if made is not None:
            made.clear()
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise TraceFormatError(f"{path}: not valid JSON ({e})") from None
    except RecursionError:
        raise TraceFormatError(f"{path}: nested too deeply") from None
    try:
        return trace_from_dict(d, kept, made)
    except TraceFormatError as e:
        raise TraceFormatError(f"{path}: {e}") from None


_WS = re.compile(r"[ \t\n\r]*").match  # json's whitespace
_DECODE = json.JSONDecoder().raw_decode  # json.loads' own decoder, one value at a time


class _NotStreamed(Exception):
    """The text is not a header, then "keyframes": [...] last: parse it whole."""


def _streamed(text: str, kept: Mapping[bytes, TraceKey] | None,
              made: dict[bytes, TraceKey] | None) -> Trace:
    """The trace of a file whose keyframes come last (as `trace_text` writes them), each
    keyframe decoded and parsed in turn, so only one keyframe's JSON objects are alive at
    once: the whole document's (~1.5x the parsed keys; 1.3 GB at 100,000 keys) never is.
    Raises on anything else (other layouts, bad JSON, a bad key): the caller then parses
    the whole document, whose result or error is the one given (the same trace)."""
    i = _WS(text, 0).end()
    if text[i:i + 1] != "{":
        raise _NotStreamed
    i = _WS(text, i + 1).end()
    head: dict[str, Any] = {}
    while True:  # the header's members, up to "keyframes"
        if text[i:i + 1] != '"':
            raise _NotStreamed
        name, i = _DECODE(text, i)
        i = _WS(text, i).end()
        if text[i:i + 1] != ":":
            raise _NotStreamed
        i = _WS(text, i + 1).end()
        if name == "keyframes":
            break
        head[name], i = _DECODE(text, i)
        i = _WS(text, i).end()
        if text[i:i + 1] != ",":
            raise _NotStreamed
        i = _WS(text, i + 1).end()
    if text[i:i + 1] != "[" or "keyframes" in head:
        raise _NotStreamed
    return _trace_of(head, _elements(text, i + 1), kept, made)


def _elements(text: str, i: int) -> Iterator[Any]:
    """The values of the array opening before `i`, decoded one by one; then checks that
    the array closes the document (else json.loads would read another "keyframes")."""
    i = _WS(text, i).end()
    if text[i:i + 1] != "]":
        while True:
            value, i = _DECODE(text, i)
            yield value
            del value  # not held while the next keyframe is parsed
            i = _WS(text, i).end()
            if text[i:i + 1] == "]":
                break
            if text[i:i + 1] != ",":
                raise _NotStreamed
            i = _WS(text, i + 1).end()
    i = _WS(text, i + 1).end()
    if text[i:i + 1] != "}" or _WS(text, i + 1).end() != len(text):
        raise _NotStreamed


def trace_text(trace: Trace) -> str:
    """The trace file's text: the header indented, then one keyframe per line (diffs show
    the keys that changed; json's C encoder, which `indent` would switch off, writes them)."""
    head = json.dumps({"format": FORMAT, "version": VERSION, **_header(trace)}, indent=1)
    body = ",\n".join("  " + k.json_line() for k in trace.keyframes.values())
    return head[:-2] + ',\n "keyframes": [' + (f"\n{body}\n " if body else "") + "]\n}\n"


def write_trace(trace: Trace, path: str | os.PathLike) -> None:
    atomic_write(path, trace_text(trace))
    _remember(path, file_identity(path), trace)


def _outside(p: np.ndarray, size: tuple[int, int]) -> bool:
    w, h = size
    return not (0.0 <= p[0] <= w and 0.0 <= p[1] <= h)


def _link_problems(problems: list[str], view: str, segs: Mapping[str, np.ndarray],
                   links: set[str], skeleton: Skeleton, info: ViewInfo | None,
                   short: list[bool], outside: list[list[bool]] | None) -> None:
    """A view's problems link by link (unknown, zero-length, outside the image)."""
    for li, (link, s) in enumerate(segs.items()):
        if link not in links:
            problems.append(f"view {view!r}: unknown link {link!r} "
                            f"(skeleton {skeleton.name!r} has no such traceable link)")
            continue
        if short[li]:
            problems.append(f"view {view!r}: link {link!r} has a zero-length segment")
        if info is not None and outside is not None and (outside[li][0] or outside[li][1]):
            for end, p, off in zip(("joint", "tip"), s, outside[li], strict=True):
                if off:
                    problems.append(f"view {view!r}: link {link!r} {end} ({p[0]:.1f}, "
                                    f"{p[1]:.1f}) is outside the {info.size[0]}x"
                                    f"{info.size[1]} image")


def _view_problems(problems: list[str], key: TraceKey, view: str,
                   segs: Mapping[str, np.ndarray], links: set[str], skeleton: Skeleton,
                   info: ViewInfo | None) -> None:
    """A view's segment problems (unknown link, zero length, outside the image)."""
    # lengths and image bounds of every segment of the view at once: the view's
    # segments as parsed are one array already (its rows are the dict's values)
    stack = (key.__dict__.get("_stacks") or {}).get(view)
    arr = stack[1] if stack is not None and stack[0] == tuple(segs) else \
        np.array(list(segs.values()), float).reshape(-1, 2, 2)
    short = np.linalg.norm(arr[:, 1] - arr[:, 0], axis=1) < ZERO_LENGTH_PX
    out = None
    if info is not None:
        w, h = info.size
        out = ~((arr[..., 0] >= 0) & (arr[..., 0] <= w) & (arr[..., 1] >= 0)
                & (arr[..., 1] <= h))
    if links.issuperset(segs) and not short.any() and (out is None or not out.any()):
        return  # the usual view: no link of it to report
    _link_problems(problems, view, segs, links, skeleton, info, short.tolist(),
                   None if out is None else out.tolist())


def validate_key(key: TraceKey, views: Mapping[str, ViewInfo], skeleton: Skeleton,
                 clean: frozenset[str] | set[str] = frozenset()) -> list[str]:
    """Human-readable problems of one keyframe (empty when it is complete and sane).
    `clean`: views whose segments `clean_views` found all long enough and inside the
    image (their arrays are not looked at again)."""
    # a view the trace lacks first: a summary that keeps only the first few problems must
    # not hide it behind the views with no segments (a renamed camera)
    problems = [f"view {view!r} is not one of the trace's views" for view in key.segments
                if view not in views]
    links = set(skeleton.links)
    for view in views:
        if view not in key.segments:
            problems.append(f"view {view!r} has no segments")
    for view, segs in key.segments.items():
        info = views.get(view)
        if not (view in clean and links.issuperset(segs)):
            _view_problems(problems, key, view, segs, links, skeleton, info)
        if info is not None and not links.issubset(segs):
            missing = [n for n in skeleton.links if n not in segs]
            if missing and segs:
                problems.append(f"view {view!r}: missing links {', '.join(missing)}")
    for link, t in key.twist.items():
        if link not in skeleton:
            problems.append(f"twist for unknown link {link!r}")
        elif not math.isfinite(t):
            problems.append(f"twist of {link!r} is not finite")
    for link, t in key.heading.items():
        if link not in skeleton:
            problems.append(f"heading for unknown link {link!r}")
        elif not math.isfinite(t):
            problems.append(f"heading of {link!r} is not finite")
        elif link in key.twist:
            problems.append(f"{link!r} has both a twist and a heading; the heading wins")
    for view, p in key.root.items():
        info = views.get(view)
        if info is None:
            problems.append(f"root mark in unknown view {view!r}")
        elif _outside(p, info.size):
            problems.append(f"view {view!r}: root mark ({p[0]:.1f}, {p[1]:.1f}) is outside "
                            "the image")
    return problems


CLEAN_BLOCK = 4096  # keys whose arrays are stacked at once by clean_views


def clean_views(keys: Sequence[TraceKey], views: Mapping[str, ViewInfo]
                ) -> dict[int, set[str]]:
    """{frame: views whose every segment is long enough and inside the image}, for many
    keys at once: each view's parsed (n, 2, 2) arrays stacked by block (a few numpy
    passes per block, not ~8 per key and view); `validate_key` then skips those views'
    arrays. The same tests, element for element, as `_view_problems`."""
    groups: dict[tuple[str, int], list[tuple[int, np.ndarray]]] = {}
    for key in keys:
        stacks = key.__dict__.get("_stacks") or {}
        for view, (names, arr) in stacks.items():
            segs = key.segments.get(view)
            if view in views and segs is not None and names == tuple(segs):
                groups.setdefault((view, len(names)), []).append((key.frame, arr))
    out: dict[int, set[str]] = {}
    for (view, _), items in groups.items():
        w, h = views[view].size
        for i in range(0, len(items), CLEAN_BLOCK):
            part = items[i:i + CLEAN_BLOCK]
            a = np.stack([arr for _, arr in part])  # (n keys, links, 2, 2)
            short = np.linalg.norm(a[:, :, 1] - a[:, :, 0], axis=-1) < ZERO_LENGTH_PX
            off = ~((a[..., 0] >= 0) & (a[..., 0] <= w) & (a[..., 1] >= 0) & (a[..., 1] <= h))
            bad = short.any(axis=1) | off.any(axis=(1, 2))
            for (frame, _), b in zip(part, bad.tolist(), strict=True):
                if not b:
                    out.setdefault(frame, set()).add(view)
    return out


def validate_trace(trace: Trace, skeleton: Skeleton, memo: dict | None = None
                   ) -> dict[int, list[str]]:
    """Problems per keyframe (only keyframes that have any); never raises on bad content.

    memo: kept between calls (a node's ctx.memo part): a key object checked last time
    against the same views and skeleton is not checked again."""
    out = {}
    header = (skeleton.name, tuple(skeleton.links),
              tuple((v.name, tuple(v.size)) for v in trace.views.values()))
    old = memo.get("keys", {}) if memo is not None and memo.get("header") == header else {}
    checked: dict[int, tuple[TraceKey, list[str]]] = {}
    todo = [key for frame, key in trace.keyframes.items()
            if (e := old.get(frame)) is None or e[0] is not key]
    clean = clean_views(todo, trace.views)
    for frame, key in trace.keyframes.items():
        e = old.get(frame)
        if e is None or e[0] is not key:
            e = (key, validate_key(key, trace.views, skeleton, clean.get(frame, frozenset())))
        checked[frame] = e
        problems = list(e[1])
        if trace.skeleton and trace.skeleton != skeleton.name:
            problems.insert(0, f"trace is for skeleton {trace.skeleton!r}, "
                               f"checked against {skeleton.name!r}")
        if problems:
            out[frame] = problems
    if memo is not None:
        memo["header"], memo["keys"] = header, checked
    return out
