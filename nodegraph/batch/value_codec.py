"""A pickle-free codec for node output values: a JSON tree plus numpy arrays saved as .npy.

Hand-written because the values are arbitrary node outputs and the store must never
unpickle: decoding only ever builds JSON types, numpy arrays (`allow_pickle=False`),
`Keyed` and the classes node packs registered explicitly with `register_codec`.
A registered object met twice in one value (e.g. one every key of a keyed value shares)
is written once and referred to after, so it is also decoded as one object."""

from __future__ import annotations

import base64
import dataclasses
import math
import operator
from collections.abc import Callable, Iterator
from itertools import chain
from typing import Any

import numpy as np

from ..keyed import Keyed

Encode = Callable[[Any], Any]  # value -> a codable value (JSON types, arrays, registered types)
Decode = Callable[[Any], Any]  # the decoded codable value -> value

INLINE_BYTES = 4096
# A registered subclass of these is encoded as the base type (their isinstance checks
# come before the registered types'; list, dict, ... are matched by exact type only).
_BUILTIN_ROUTES = (np.ndarray, np.generic, bytes, Keyed)
_SHADOWED: set[type] = set()
_BY_CLASS: dict[type, tuple[str, Encode]] = {}
_BY_TAG: dict[str, Decode] = {}
_FIELDS: dict[type, tuple[str, ...]] = {}  # register_dataclass's: its codec's dict keys


class Uncodable(TypeError):
    """A value the store cannot write safely: its node is simply not stored."""


def register_codec(cls: type, encode: Encode, decode: Decode, tag: str | None = None) -> None:
    """Teach the store a type. `encode(value)` returns something codable (numbers, text,
    lists, dicts, arrays, other registered types); `decode(that)` rebuilds the value.
    The tag names the type in files; it is looked up in this table, never imported."""
    tag = tag or f"{cls.__module__}.{cls.__qualname__}"
    old = _BY_TAG.get(tag)
    if old is not None and _BY_CLASS.get(cls, (None,))[0] != tag:
        raise ValueError(f"codec tag {tag!r} is already registered for another type")
    _BY_CLASS[cls] = (tag, encode)
    _BY_TAG[tag] = decode
    _FIELDS.pop(cls, None)
    if issubclass(cls, _BUILTIN_ROUTES):  # encoded as that base type, as it always was
        _SHADOWED.add(cls)


def register_dataclass(cls: type, tag: str | None = None) -> None:
    """A codec for a dataclass whose init fields are all codable: fields by name.

    Fields named `_...` are derived caches rebuilt by `__post_init__` (a spline, an index)
    and are not written; the constructor is called with the others."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls.__qualname__} is not a dataclass")
    names = [f.name for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")]
    register_codec(cls, lambda v: {n: getattr(v, n) for n in names},
                   lambda d: cls(**d), tag)
    _FIELDS[cls] = tuple(names)


class _Arrays(list):  # type: ignore[type-arg]
    """The arrays of one encode/decode, plus its table of registered objects met so far."""

    def __init__(self, items: Any = ()):
        super().__init__(items)
        self.seen: dict[int, tuple[Any, int]] = {}  # id -> (object kept alive, number)
        self.made: dict[int, Any] = {}  # number -> decoded object


def encode(value: Any) -> tuple[Any, list[np.ndarray]]:
    """(JSON tree, arrays the tree refers to by index); Uncodable if anything is not codable."""
    arrays = _Arrays()
    return _enc(value, arrays, 0), list(arrays)


def decode(tree: Any, arrays: list[np.ndarray]) -> Any:
    return _dec(tree, _Arrays(arrays), 0)


def decode_part(tree: Any, arrays: list[np.ndarray], port: str,
                keys: list[int] | None = None) -> Any:
    """One entry of a stored dict of outputs, and of a keyed one only `keys` (a chunk's
    slice): decoding a long sequence's every key for a few would waste the chunk's time.
    Falls back to decoding the whole value when the part refers to an object written in
    a part left out (a shared object first written with another key)."""
    try:
        if not (isinstance(tree, dict) and tree.get("$") == "dict"):
            raise ValueError("not a dict of outputs")
        part = tree["v"][tree["k"].index(port)]
        if keys is not None and isinstance(part, dict) and part.get("$") == "keyed":
            wanted = set(keys)
            idx = [i for i, k in enumerate(part["k"]) if int(k) in wanted]
            part = {**part, **{f: [part[f][i] for i in idx] for f in ("k", "v", "h")}}
        if keys is not None and isinstance(part, dict) and part.get("$") == "keyedc":
            return _dec_keyed_columns(part, _Arrays(arrays), 0, set(keys))
        return decode(part, arrays)
    except ValueError:
        return decode(tree, arrays)[port]


_PLAIN = frozenset((bool, int, str, type(None)))
_STRUCTURED = frozenset((dict, list, tuple))


def _enc(v: Any, arrays: _Arrays, depth: int) -> Any:
    if depth > 200:
        raise Uncodable("nested too deeply")
    d = depth + 1
    # Exact types only: a subclass (an enum, a str subclass) must go through its own codec.
    # The common exact types first, by identity: `isinstance(v, Keyed)` (an ABC) on every
    # number and dict was half of encoding a long clip's per-key values.
    t = type(v)
    if t in _PLAIN:
        return v
    if t is float:
        return v if math.isfinite(v) else {"$": "float", "v": repr(v)}
    if t is dict:
        first = type(next(iter(v.values()))) if v else None
        if first is np.ndarray:
            packed = _enc_array_dict(v, arrays, d)
            if packed is not None:
                return packed
        elif len(v) >= COLUMN_MIN_ITEMS and (first in _STRUCTURED or first in _BY_CLASS):
            packed = _enc_dict_columns(v, arrays, d)
            if packed is not None:
                return packed
        elif _flat(v) and _flat(v.values()):  # what the per-item calls would give
            return {"$": "dict", "k": list(v), "v": list(v.values())}
        return {"$": "dict", "k": [_enc(k, arrays, d) for k in v],
                "v": [_enc(x, arrays, d) for x in v.values()]}
    if t is list:
        return list(v) if _flat(v) else [_enc(x, arrays, d) for x in v]
    if t is tuple and _flat(v):
        return {"$": "tuple", "v": list(v)}
    entry = _BY_CLASS.get(t)
    if entry is not None and t not in _SHADOWED:
        return _enc_object(v, entry, arrays, d)
    if isinstance(v, np.ndarray):
        if v.dtype.hasobject:
            raise Uncodable("numpy arrays of objects are not stored")
        if v.nbytes <= INLINE_BYTES:  # small arrays inline: one file per key would be slow
            a = np.ascontiguousarray(v)
            return {"$": "ndi", "dtype": a.dtype.str, "shape": list(a.shape),
                    "b": base64.b64encode(a.tobytes()).decode("ascii")}
        arrays.append(v)
        return {"$": "nd", "i": len(arrays) - 1}
    if isinstance(v, np.generic):
        if isinstance(v, np.object_):
            raise Uncodable("numpy object scalar")
        return {"$": "np", "dtype": v.dtype.str, "v": _enc(v.item(), arrays, d)}
    if isinstance(v, bytes):
        return {"$": "bytes", "v": base64.b64encode(v).decode("ascii")}
    if isinstance(v, Keyed):
        columns = _enc_keyed_columns(v, arrays, d)
        if columns is not None:
            return columns
        return {"$": "keyed", "k": list(v), "v": [_enc(v[k], arrays, d) for k in v],
                "h": [v.key_hash(k).hex() for k in v], "meta": _enc(v.meta, arrays, d)}
    if type(v) in (list, tuple):
        items = [_enc(x, arrays, d) for x in v]
        return items if type(v) is list else {"$": "tuple", "v": items}
    if type(v) in (set, frozenset):
        return {"$": type(v).__name__, "v": [_enc(x, arrays, d) for x in v]}
    if type(v) is dict:
        return {"$": "dict", "k": [_enc(k, arrays, d) for k in v],
                "v": [_enc(x, arrays, d) for x in v.values()]}
    if entry is None:
        raise Uncodable(f"no codec for {type(v).__qualname__} (register_codec)")
    return _enc_object(v, entry, arrays, d)


def _flat(items: Any) -> bool:
    """Whether every item is one `_enc` returns as it is (text, ints, bools, None, finite
    floats): a report's or a key's dict of numbers then needs no call per item."""
    plain, isfinite = _PLAIN, math.isfinite
    for x in items:
        tx = type(x)
        if tx is float:
            if not isfinite(x):
                return False
        elif tx not in plain:
            return False
    return True


def _enc_array_dict(v: dict[Any, Any], arrays: _Arrays, d: int) -> dict[str, Any] | None:
    """A dict of small arrays of one dtype and shape (a key's segments per link, points
    per joint) as one block of bytes, or None for any other dict. Per-array inline entries
    made a long clip's trace and segments most of a shot's store CPU (a base64 call, a
    JSON object and a decoder call per 2x2 array)."""
    if len(v) < 2 or not _flat(v):
        return None
    it = iter(v.values())
    first = next(it)
    if type(first) is not np.ndarray or first.dtype.kind not in "biufc" or \
            not 0 < first.nbytes * len(v) <= INLINE_BYTES * 4:
        return None
    dtype, shape = first.dtype, first.shape
    for a in it:
        if type(a) is not np.ndarray or a.dtype != dtype or a.shape != shape:
            return None
    raw = b"".join([a.tobytes() for a in v.values()])  # C order whatever the layout
    return {"$": "ndd", "k": list(v), "dtype": dtype.str,
            "shape": list(shape), "b": base64.b64encode(raw).decode("ascii")}


def _enc_object(v: Any, entry: tuple[str, Encode], arrays: _Arrays, d: int) -> Any:
    """A registered type's value: written once, referred to after."""
    seen = arrays.seen.get(id(v))
    if seen is not None:
        return {"$": "ref", "n": seen[1]}
    n = len(arrays.seen)
    arrays.seen[id(v)] = (v, n)
    tag, fn = entry
    return {"$": "obj", "t": tag, "n": n, "v": _enc(_plain(tag, fn, v), arrays, d)}


def _plain(tag: str, fn: Encode, v: Any) -> Any:
    """A registered type's value in plain data, by its codec."""
    try:
        return fn(v)
    except Uncodable:
        raise
    except Exception as exc:  # a codec that cannot take this value: do not store it
        raise Uncodable(f"{tag}: {type(exc).__name__}: {exc}") from None


_JSON_SCALARS = frozenset((bool, int, float, str, type(None)))


def _dec(t: Any, arrays: _Arrays, depth: int) -> Any:
    if depth > 200:
        raise ValueError("nested too deeply")
    d = depth + 1
    tt = type(t)  # what json.loads makes: exact types
    if tt in _JSON_SCALARS:
        return t
    if tt is list:
        return [_dec(x, arrays, d) for x in t]
    if tt is not dict:
        if isinstance(t, (bool, int, float, str)):
            return t
        if isinstance(t, list):
            return [_dec(x, arrays, d) for x in t]
        if not isinstance(t, dict):
            raise ValueError(f"unexpected {type(t).__name__} in a stored value")
    kind = t.get("$")
    if kind == "dict":
        keys = [_dec(k, arrays, d) for k in t["k"]]
        return dict(zip(keys, [_dec(x, arrays, d) for x in t["v"]], strict=True))
    if kind == "ndd":
        dtype = np.dtype(t["dtype"])
        if dtype.hasobject:
            raise ValueError("object arrays are never decoded")
        keys = [_dec(k, arrays, d) for k in t["k"]]
        block = np.frombuffer(base64.b64decode(t["b"]), dtype=dtype)
        block = block.reshape((len(keys), *t["shape"]))
        return dict(zip(keys, [a.copy() for a in block], strict=True))
    if kind == "float":
        return float(t["v"])
    if kind == "nd":
        return arrays[int(t["i"])]
    if kind == "ndi":
        dtype = np.dtype(t["dtype"])
        if dtype.hasobject:
            raise ValueError("object arrays are never decoded")
        raw = base64.b64decode(t["b"])
        return np.frombuffer(raw, dtype=dtype).reshape(t["shape"]).copy()
    if kind == "np":
        return np.dtype(t["dtype"]).type(_dec(t["v"], arrays, d))
    if kind == "bytes":
        return base64.b64decode(t["v"])
    if kind == "keyed":
        keys = [int(k) for k in t["k"]]
        values = [_dec(x, arrays, d) for x in t["v"]]
        hashes = {k: bytes.fromhex(h) for k, h in zip(keys, t["h"], strict=True)}
        return Keyed(dict(zip(keys, values, strict=True)), _dec(t["meta"], arrays, d), hashes)
    if kind == "keyedc":
        return _dec_keyed_columns(t, arrays, d)
    if kind == "dictc":
        return _dec_dict_columns(t, arrays, d)
    if kind == "tuple":
        return tuple(_dec(x, arrays, d) for x in t["v"])
    if kind in ("set", "frozenset"):
        items = [_dec(x, arrays, d) for x in t["v"]]
        return set(items) if kind == "set" else frozenset(items)
    if kind == "dict":
        keys = [_dec(k, arrays, d) for k in t["k"]]
        return dict(zip(keys, [_dec(x, arrays, d) for x in t["v"]], strict=True))
    if kind == "obj":
        fn = _BY_TAG.get(t["t"])
        if fn is None:
            raise ValueError(f"no codec registered for stored type {t['t']!r}")
        obj = fn(_dec(t["v"], arrays, d))
        if "n" in t:
            arrays.made[int(t["n"])] = obj
        return obj
    if kind == "ref":
        try:
            return arrays.made[int(t["n"])]
        except KeyError:
            raise ValueError(f"stored value refers to object {t['n']!r} before it") from None
    raise ValueError(f"unknown stored value kind {kind!r}")


# --- keyed values by column --------------------------------------------------------------
# A long clip's keyed values are thousands of values of one structure (a trace key, a
# key's 3D segments, a pose). Written per key, every array was a base64 string in a JSON
# object and every key a walk of the codec in Python, on encoding and on decoding: most of
# a shot's store cost and of the price of a key a chunk task moves. By column, each key's
# value is walked once into its *shape* (the structure: dict keys, types, array dtypes and
# shapes) and its leaves; keys of one shape are a group and each leaf of a group is one
# column (numbers and arrays stacked into one array, text a JSON list). Every numeric
# column of the value lies in one block of raw bytes (dtype, shape, offset in the JSON).
# Decoding rebuilds each key from its group's columns with a builder made once per shape.
# A registered object is written in its key's columns, unless one is met twice in the
# value (a skeleton every pose shares): then it is written once in the value's shared
# list and referred to by number (one skeleton again when decoded).
# What this form cannot take (a set, bytes, a Keyed in a key, a dict key that is not text
# or an int, too many shapes) is written per key, as before.

class _NotColumnar(Exception):
    """A key's value the columnar form does not take: the Keyed is written per key."""


_LEAF_KIND = {bool: "b", int: "i", float: "f", str: "s"}  # exact types (bool before int)
_NUMERIC = frozenset("biufc")
_KIND_NP = {"b": np.bool_, "i": np.int64, "f": np.float64}  # a numeric leaf's column type
_KIND_DTYPE = {k: np.dtype(t).str for k, t in _KIND_NP.items()}
BLOCK_ALIGN = 16  # each column starts on a 16-byte boundary of the block
MAX_SHAPES = 16  # more shapes than this (and than a quarter of the keys): per key
MAX_SHARED = 8  # more objects the keys share than this: per key


def _enc_keyed_columns(v: Keyed, arrays: _Arrays, d: int) -> dict[str, Any] | None:
    """The columnar form of `v`, or None (nothing written) when it does not take it."""
    keys = list(v)
    if not keys:
        return None

    def head(block: _Block) -> dict[str, Any]:
        hashes = [v.key_hash(k) for k in keys]
        if len({len(h) for h in hashes}) != 1:
            raise _NotColumnar
        return {"$": "keyedc", "k": block.add(np.array(keys, np.int64)),
                "h": block.add(np.frombuffer(b"".join(hashes), np.uint8)
                               .reshape(len(keys), -1))}

    out = _enc_columns([v[k] for k in keys], arrays, d, head)
    return None if out is None else {**out, "meta": _enc(v.meta, arrays, d)}


COLUMN_MIN_ITEMS = 32  # a plain dict of this many structured values is written by column


def _enc_dict_columns(v: dict[Any, Any], arrays: _Arrays, d: int) -> dict[str, Any] | None:
    """A long dict of structured values (a report's entry per keyframe) by column."""
    key_types = set(map(type, v))
    if key_types != {int} and key_types != {str}:
        return None

    def head(block: _Block) -> dict[str, Any]:
        keys = list(v)
        return {"$": "dictc", "k": block.add(np.array(keys, np.int64)) if key_types == {int}
                else ["j", keys]}

    return _enc_columns(list(v.values()), arrays, d, head)


class _Shared(Exception):
    """A registered object met twice in one columnar value: it is written once in the
    shared list (the columns are made again, knowing it)."""

    def __init__(self, obj: Any, *more: Any):
        super().__init__(type(obj).__qualname__)
        self.objs = [obj, *more]


@dataclasses.dataclass
class _Walk:
    """One columnar encoding's state: the shared list and which objects go there."""

    arrays: _Arrays
    shared_objects: dict[int, Any]  # id -> object (kept: an id is unique while it lives)
    shared: list[Any] = dataclasses.field(default_factory=list)
    inlined: dict[int, Any] = dataclasses.field(default_factory=dict)  # id -> object
    # By column (`_by_column`): the objects written before it, and the one column that
    # may write more (shared objects met first there, in the order the walk would).
    known: frozenset[int] = frozenset()
    writer: tuple[int, ...] | None = None
    pending: dict[int, tuple[Any, int]] = dataclasses.field(default_factory=dict)  # id ->
    # (object, its depth): met twice in a column of references, not yet shared


def _enc_columns(values: list[Any], arrays: _Arrays, d: int,
                 head: Callable[[_Block], dict[str, Any]]) -> dict[str, Any] | None:
    """`values` grouped by shape, a column per leaf; None (nothing written) when the
    columnar form does not take one of them. A registered object is written in its key's
    columns unless it is met twice (a skeleton every pose shares): then it is written
    once in the shared list and the columns refer to it."""
    n_arrays, seen = len(arrays), dict(arrays.seen)
    shared: dict[int, Any] = {}
    while True:
        walk = _Walk(arrays, shared)
        try:
            return _enc_columns_once(values, walk, d, head)
        except (_NotColumnar, OverflowError, _Shared) as exc:
            del arrays[n_arrays:]  # as if never tried: objects are numbered anew
            arrays.seen.clear()
            arrays.seen.update(seen)
            if not isinstance(exc, _Shared) or len(shared) + len(exc.objs) > MAX_SHARED:
                return None
            shared.update((id(x), x) for x in exc.objs)


def _enc_columns_once(values: list[Any], walk: _Walk, d: int,
                      head: Callable[[_Block], dict[str, Any]]) -> dict[str, Any]:
    groups: dict[Any, tuple[list[int], list[list[Any]]]] = {}
    for i, x in enumerate(values):
        if i == 1 and FAST_COLUMNS:  # the rest by column, against the first one's shape
            ((first, (_, (leaves0,))),) = groups.items()
            by_column = _by_column(values[1:], first, leaves0, walk, d)
            if by_column is not None:
                return _columns_out(walk, head, len(values), by_column)
        leaves: list[Any] = []
        shape = _shape(x, leaves, walk, d)
        group = groups.get(shape)
        if group is None:
            if len(groups) >= MAX_SHAPES and 4 * len(groups) >= len(values):
                raise _NotColumnar
            group = groups[shape] = ([], [])
        group[0].append(i)
        group[1].append(leaves)
    return _columns_out(walk, head, len(values), [
        [shape, None if len(groups) == 1 else np.array(pos, np.int64),
         list(zip(*rows, strict=True))] for shape, (pos, rows) in groups.items()])


def _columns_out(walk: _Walk, head: Callable[[_Block], dict[str, Any]], n: int,
                 groups: list[list[Any]]) -> dict[str, Any]:
    """The columnar form of `n` values: groups of [shape, positions or None, columns]."""
    block = _Block()
    out = {**head(block), "n": n, "sh": walk.shared}
    out["g"] = [[shape, None if pos is None else block.add(pos), _columns(shape, cols, block)]
                for shape, pos, cols in groups]
    out["b"] = block.encoded(walk.arrays)
    return out


def _shape(x: Any, leaves: list[Any], walk: _Walk, d: int) -> Any:
    """`x`'s shape (a leaf kind, or a tuple naming its structure); its leaves appended."""
    if d > 200:
        raise Uncodable("nested too deeply")
    t = type(x)
    kind = _LEAF_KIND.get(t)
    if kind is not None:
        leaves.append(x)
        return kind
    if x is None:
        return "n"
    if t is dict:
        if not set(map(type, x)) <= _KEY_TYPES:
            raise _NotColumnar
        values = list(x.values())
        run = _uniform(values)
        if run is not None:  # one leaf for all its values (a key's segments per link)
            leaves.append(values)
            return ("D", tuple(x), run)
        return ("d", tuple(x), tuple([_shape(c, leaves, walk, d + 1) for c in values]))
    if t is list or t is tuple:
        run = _uniform(x, arrays_too=False)
        if run is not None:  # numbers or text of one type (a confidence pair)
            leaves.append(x)
            return ("L" if t is list else "T", len(x), run)
        return ("l" if t is list else "t", tuple([_shape(c, leaves, walk, d + 1) for c in x]))
    if t is np.ndarray or (isinstance(x, np.generic) and t not in _BY_CLASS):
        if x.dtype.kind not in _NUMERIC:
            raise _NotColumnar  # text, dates, objects: per key
        leaves.append(x)
        return ("a", x.dtype.str, x.shape) if t is np.ndarray else ("g", x.dtype.str)
    entry = _BY_CLASS.get(t)
    if entry is None or t in _SHADOWED:
        raise _NotColumnar
    arrays = walk.arrays
    got = arrays.seen.get(id(x))
    if got is not None:  # written before in this value: referred to, one object again
        return ("r", got[1])
    if id(x) in walk.shared_objects:  # written once (a skeleton every pose shares)
        walk.shared.append(_enc_object(x, entry, arrays, d + 1))
        return ("r", arrays.seen[id(x)][1])
    if id(x) in walk.inlined:  # met before in this value: to the shared list
        raise _Shared(x)
    walk.inlined[id(x)] = x  # kept: an id is unique only while its object lives
    tag, fn = entry
    return ("o", tag, _shape(_plain(tag, fn, x), leaves, walk, d + 1))


_KEY_TYPES = frozenset((str, int))


# --- many values of one shape, by column --------------------------------------------------
# A long clip's keys nearly all have the first key's shape. Walking each with `_shape` (a
# call and a type dispatch per node) was most of a put's CPU; asked of a whole column at
# once (every key's field `frame`, every key's segments), the same questions are C loops
# (set(map(type, ...)) and the like). `_by_column` checks the values after the first
# against the first one's shape, node by node over all of them, and gives the leaves by
# column. A node where they differ and that holds no registered object (a provenance dict
# with other keys) is shaped value by value there (`_Variant`); the values are then
# grouped by those shapes, as the walk per value groups them. Anything else it cannot
# answer exactly as that walk would (a registered object met twice or already written,
# which go to the shared list) gives None having changed nothing, and the walk goes on
# per value. FAST_COLUMNS False: per value only (tests compare the two).
FAST_COLUMNS = True
_KIND_TYPE = {k: t for t, k in _LEAF_KIND.items()}
_EARLY = frozenset((bool, int, float, str, type(None), dict, list, tuple, np.ndarray))
_DTYPE = operator.attrgetter("dtype")
_SHAPE = operator.attrgetter("shape")


def _arrays_of(spec: Any, items: list[Any]) -> bool:
    """Whether every item is a numeric array of this ("a", dtype, shape): as `_uniform`
    asks, dtype by equality (a dtype's .str is made anew on each read: slow)."""
    return _types(items) == {np.ndarray} and set(map(_DTYPE, items)) == {np.dtype(spec[1])} \
        and set(map(_SHAPE, items)) == {spec[2]}


class _Differs(Exception):
    """Values the columns cannot take exactly as the walk per value would."""


@dataclasses.dataclass
class _Variant:
    """A node where the values' shapes differ: its path in the shape, each value's shape
    there (one object per distinct shape) and its leaves there, by parts of one shape
    (rows of the column, then each leaf's column over those rows)."""

    path: tuple[int, ...]
    shapes: list[Any]
    parts: list[tuple[list[int], list[list[Any]]]]

    def columns(self, rows: list[int]) -> list[list[Any]]:
        """The leaves' columns over `rows` (values of one shape here)."""
        for part_rows, cols in self.parts:
            if part_rows == rows:
                return cols
        where = {r: (cols, i) for part_rows, cols in self.parts
                 for i, r in enumerate(part_rows)}
        n = len(where[rows[0]][0])
        return [[where[r][0][j][where[r][1]] for r in rows] for j in range(n)]


def _by_column(values: list[Any], first: Any, leaves0: list[Any], walk: _Walk, d: int
               ) -> list[list[Any]] | None:
    """The groups [shape, positions or None, columns] of the first value (its shape and
    leaves given) and `values` after it, as the walk per value makes them; or None."""
    out: list[Any] = []
    objects: dict[int, Any] = {}  # the registered objects inlined, by id
    arrays = walk.arrays
    before = (len(arrays), dict(arrays.seen), len(walk.shared))
    walk.known, walk.writer = frozenset(arrays.seen), None
    try:
        _column_of(first, values, out, walk, objects, d, ())
        if not objects.keys().isdisjoint(arrays.seen):
            raise _Differs  # an object written by the column that writes: per value
        shared = _to_share(walk, objects)
    except Exception:  # _Differs, or a codec failing: the walk per value says how
        shared = []
    if shared is not None:
        del arrays[before[0]:]  # as if never tried
        arrays.seen.clear()
        arrays.seen.update(before[1])
        del walk.shared[before[2]:]
        walk.pending.clear()
        if shared:  # the walk per value would come to share these (one try each)
            raise _Shared(*shared)
        return None
    variants = [e for e in out if type(e) is _Variant]
    if not variants:
        walk.inlined.update(objects)
        return [[first, None, [[leaf, *col] for leaf, col in zip(leaves0, out, strict=True)]]]
    rows: dict[Any, list[int]] = {}  # shapes by id -> rows of `values`, by first sight
    for r, key in enumerate(zip(*[list(map(id, v.shapes)) for v in variants], strict=True)):
        rows.setdefault(key, []).append(r)
    groups: dict[Any, list[Any]] = {first: [[0], [[leaf] for leaf in leaves0]]}
    for rs in rows.values():
        shape = _substituted(first, variants, [v.shapes[rs[0]] for v in variants])
        cols = []
        for e in out:
            if type(e) is _Variant:
                cols.extend(e.columns(rs))
            else:
                cols.append([e[r] for r in rs])
        got = groups.get(shape)
        if got is None:
            groups[shape] = [[r + 1 for r in rs], cols]
        else:  # the first value's shape: after it
            got[0].extend(r + 1 for r in rs)
            got[1] = [[*a, *b] for a, b in zip(got[1], cols, strict=True)]
    if len(groups) - 1 >= MAX_SHAPES and 4 * (len(groups) - 1) >= len(values) + 1:
        raise _NotColumnar  # where the walk per value would have stopped
    walk.inlined.update(objects)
    if len(groups) == 1:
        return [[first, None, groups[first][1]]]
    return [[shape, np.array(pos, np.int64), cols] for shape, (pos, cols) in groups.items()]


def _to_share(walk: _Walk, objects: dict[int, Any]) -> list[Any] | None:
    """The objects a column of references meets twice (`walk.pending`: a keyed value from
    two chunks, each half's keys sharing its own skeleton), when the walk per value would
    come to share them whatever the order: nothing inside them is met anywhere else and
    the walk takes their insides as they are. None when there are none (the columns
    stand); _Differs when that is not sure."""
    if not walk.pending:
        return None
    if not walk.pending.keys().isdisjoint(objects):
        raise _Differs
    inside: set[int] = set()
    for x, d in walk.pending.values():
        tag, fn = _BY_CLASS[type(x)]
        own = _Walk(_Arrays(), {})
        _shape(_plain(tag, fn, x), [], own, d + 1)  # raises as the walk would there
        met = own.inlined.keys()
        if own.arrays.seen or not (met.isdisjoint(objects) and met.isdisjoint(inside) and
                                   met.isdisjoint(walk.pending) and
                                   met.isdisjoint(walk.inlined) and
                                   met.isdisjoint(walk.arrays.seen) and
                                   met.isdisjoint(walk.shared_objects)):
            raise _Differs
        inside.update(met)
    return [x for x, _ in walk.pending.values()]


def _substituted(shape: Any, variants: list[_Variant], key: list[Any]) -> Any:
    """`shape` with each variant node's path replaced by that value's shape there."""
    for v, sub in zip(variants, key, strict=True):
        shape = _replace_at(shape, v.path, sub)
    return shape


def _replace_at(shape: Any, path: tuple[int, ...], sub: Any) -> Any:
    if not path:
        return sub
    tag, i = shape[0], path[0]
    if tag == "o":
        return ("o", shape[1], _replace_at(shape[2], path[1:], sub))
    at = 2 if tag == "d" else 1
    kids = list(shape[at])
    kids[i] = _replace_at(kids[i], path[1:], sub)
    return (*shape[:at], tuple(kids))


def _types(col: list[Any]) -> set[type]:
    return set(map(type, col))


def _vary(col: list[Any], out: list[Any], d: int, path: tuple[int, ...], vary: bool) -> None:
    """Shape this node value by value, when none holds a registered object: the values of
    one outline (type, dict keys, length) by column against the first one's shape (and
    where those differ, value by value). `vary` False: _Differs."""
    if not vary:
        raise _Differs
    walk, objects = _Walk(_Arrays(), {}), {}  # a walk of its own: it must stay empty
    shapes: list[Any] = [None] * len(col)
    canon: dict[Any, Any] = {}  # one object per distinct shape (rows are grouped by id)
    parts: list[tuple[list[int], list[list[Any]]]] = []
    outlines: dict[Any, list[int]] = {}
    for r, outline in enumerate(map(_outline, col)):
        outlines.setdefault(outline, []).append(r)
    for rs in outlines.values():
        got: list[Any] = []
        shape = _shape(col[rs[0]], got, walk, d)
        proto = canon.setdefault(shape, shape)
        cols: list[Any] | None = []
        try:
            if len(rs) > 1:
                _column_of(proto, [col[r] for r in rs[1:]], cols, walk, objects, d, (), False)
        except _Differs:  # outlines alike, shapes not: per value
            cols = None
        if cols is not None:
            for r in rs:
                shapes[r] = proto
            parts.append((rs, [[leaf, *c] for leaf, c in zip(got, cols, strict=True)]))
            continue
        shapes[rs[0]] = proto
        parts.append(([rs[0]], [[leaf] for leaf in got]))
        for r in rs[1:]:
            got = []
            shape = _shape(col[r], got, walk, d)
            shapes[r] = canon.setdefault(shape, shape)
            parts.append(([r], [[leaf] for leaf in got]))
    if walk.inlined or walk.arrays.seen or walk.shared or objects:
        raise _Differs
    out.append(_Variant(path, shapes, parts))


def _runs(shape: Any) -> bool:
    """Whether an item of this shape may be part of a run (`_uniform`): a leaf, an array."""
    return (type(shape) is str and shape != "n") or shape[0] == "a"


def _outline(x: Any) -> Any:
    t = type(x)
    return (t, tuple(x)) if t is dict else (t, len(x)) if t is list or t is tuple else t


def _column_of(shape: Any, col: list[Any], out: list[Any], walk: _Walk,
               objects: dict[int, Any], d: int, path: tuple[int, ...], vary: bool = True
               ) -> None:
    """Check `col` (one node of every value) against `shape`; its leaves onto `out`.
    Where they differ: a `_Variant` (`vary`) or _Differs."""
    if type(col) is _Fields and not (type(shape) is tuple and shape[0] in ("d", "D") and
                                     shape[1] == col.names):
        col = col.plain()
    if type(shape) is str:
        if _types(col) != {_KIND_TYPE.get(shape, type(None))}:
            return _vary(col, out, d, path, vary)
        if shape != "n":
            out.append(col)
        return None
    tag = shape[0]
    given = col
    if type(col) is _Fields:  # dataclasses' fields: the dicts their codec makes, unmade
        col = list(col)
    elif tag in ("d", "D"):
        if not _dicts_of(shape[1], col):
            return _vary(col, out, d, path, vary)
        col = _dict_values(shape[1], col)
    elif tag in ("l", "t", "L", "T"):
        n = shape[1] if tag in ("L", "T") else len(shape[1])
        if _types(col) != {list if tag in ("l", "L") else tuple} or set(map(len, col)) != {n}:
            return _vary(col, out, d, path, vary)
    if tag in ("D", "L", "T"):  # runs: one leaf per value
        run = shape[2]
        items = list(chain.from_iterable(col))
        if not (_types(items) == {_KIND_TYPE[run]} if type(run) is str
                else _arrays_of(run, items)):
            return _vary(_given(given), out, d, path, vary)
        out.append(col)
    elif tag in ("d", "l", "t"):  # `_shape` made no run of these: nor of the same types
        subs = shape[2] if tag == "d" else shape[1]
        start = len(out)
        for i, (sub, sub_col) in enumerate(zip(subs, zip(*col, strict=True) if subs else (),
                                               strict=True)):
            _column_of(sub, list(sub_col), out, walk, objects, d + 1, (*path, i), vary)
        kids = {e.path[-1]: e.shapes for e in out[start:]
                if type(e) is _Variant and len(e.path) == len(path) + 1}
        if kids and not any(not any(map(_runs, kids.get(i, (sub,)))) for i, sub in
                            enumerate(subs)):
            del out[start:]  # items of other types: `_shape` may make a run of them
            return _vary(_given(given), out, d, path, vary)
    elif tag == "a":
        if not _arrays_of(shape, col):
            return _vary(col, out, d, path, vary)
        out.append(col)
    elif tag == "o":
        plain = _objects_of(shape[1], col, walk, objects)
        _column_of(shape[2], plain, out, walk, objects, d + 1, (*path, 0), vary)
    elif tag == "r":
        _refs(shape, col, out, walk, d, path, vary)
    else:  # "g": numpy scalars
        return _vary(col, out, d, path, vary)
    return None


def _refs(shape: Any, col: list[Any], out: list[Any], walk: _Walk, d: int,
          path: tuple[int, ...], vary: bool) -> None:
    """A column of references to written (shared) objects: the first value's object, or
    (a keyed value from two chunks: two skeletons) others, written in the shared list
    where the walk would first meet them."""
    seen = walk.arrays.seen
    ids = list(map(id, col))
    objs = dict(zip(ids, col, strict=True))  # in order of first sight
    if len(objs) == 1 and seen.get(next(iter(objs)), (None, None))[1] == shape[1]:
        return
    if not vary or walk.writer not in (None, path):
        raise _Differs
    for i, x in objs.items():
        entry = _BY_CLASS.get(type(x))
        if entry is None or type(x) in _SHADOWED or type(x) in _EARLY or \
                isinstance(x, np.generic):
            raise _Differs
        if i in seen:
            if i not in walk.known:
                raise _Differs  # written by another column meanwhile
        elif i in walk.shared_objects:
            walk.writer = path
            walk.shared.append(_enc_object(x, entry, walk.arrays, d + 1))
        elif i not in walk.inlined and ids.count(i) > 1:
            walk.pending[i] = (x, d)  # to be shared: the walk would meet it twice
        else:
            raise _Differs  # inlined where first met: per value
    if walk.pending:
        return
    refs = {n: shape if n == shape[1] else ("r", n) for n in {seen[i][1] for i in objs}}
    shapes = [refs[seen[id(x)][1]] for x in col]
    rows: dict[int, list[int]] = {}
    for r, ref in enumerate(shapes):
        rows.setdefault(id(ref), []).append(r)
    out.append(_Variant(path, shapes, [(rs, []) for rs in rows.values()]))


def _dict_values(names: tuple[Any, ...], col: list[Any]) -> list[Any]:
    """Each dict's values (all of these keys) as a tuple."""
    if len(names) == 1:
        return [(x[names[0]],) for x in col]
    return list(map(operator.itemgetter(*names), col)) if names else [()] * len(col)


def _dicts_of(names: tuple[Any, ...], col: list[Any]) -> bool:
    """Whether every item is a dict of exactly these keys in this order, of exact types."""
    return _types(col) == {dict} and set(map(tuple, col)) == {names} and \
        _types(list(chain.from_iterable(col))) <= _KEY_TYPES


def _objects_of(tag: str, col: list[Any], walk: _Walk, objects: dict[int, Any]) -> list[Any]:
    """The plain values of a column of registered objects, each met once (else the walk
    per value, which writes such an object in the shared list or refers to it)."""
    types = _types(col)
    t = next(iter(types))
    entry = _BY_CLASS.get(t)
    if len(types) != 1 or entry is None or entry[0] != tag or t in _SHADOWED or \
            t in _EARLY or issubclass(t, np.generic):
        raise _Differs
    ids = dict(zip(map(id, col), col, strict=True))
    if len(ids) != len(col) or not ids.keys().isdisjoint(objects) or \
            not ids.keys().isdisjoint(walk.inlined) or \
            not ids.keys().isdisjoint(walk.arrays.seen) or \
            not ids.keys().isdisjoint(walk.shared_objects):
        raise _Differs
    objects.update(ids)
    names = _FIELDS.get(t)
    if names is not None:
        return _Fields(col, names, entry)
    return [_plain(tag, entry[1], x) for x in col]


class _Fields(list):  # type: ignore[type-arg]
    """A column of dataclass objects as their fields' values (a tuple each), which is
    what their codec's dicts give by column; the dicts themselves made only if asked."""

    def __init__(self, col: list[Any], names: tuple[str, ...], entry: tuple[str, Encode]):
        if len(names) == 1:
            items: Any = [(getattr(x, names[0]),) for x in col]
        else:
            items = map(operator.attrgetter(*names), col) if names else [()] * len(col)
        super().__init__(items)
        self.objects, self.names, self.entry = col, names, entry

    def plain(self) -> list[Any]:
        return [_plain(self.entry[0], self.entry[1], x) for x in self.objects]


def _given(col: list[Any]) -> list[Any]:
    return col.plain() if type(col) is _Fields else col


def _uniform(values: Any, arrays_too: bool = True) -> Any:
    """The one leaf kind of 2+ values (exact numbers or text of one type; numeric arrays
    of one dtype and shape), or None: then they are one leaf, a run, not one each."""
    if len(values) < 2:
        return None
    first = values[0]
    t = type(first)
    kind = _LEAF_KIND.get(t)
    if kind is not None:
        return kind if set(map(type, values)) == {t} else None
    if not arrays_too or t is not np.ndarray or first.dtype.kind not in _NUMERIC:
        return None
    dt, sh = first.dtype, first.shape
    for a in values:
        if type(a) is not np.ndarray or a.dtype != dt or a.shape != sh:
            return None
    return ("a", dt.str, sh)


def _leaf_kinds(shape: Any, out: list[Any]) -> list[Any]:
    if type(shape) is str:
        if shape != "n":
            out.append(shape)
    elif shape[0] in ("a", "g", "D", "L", "T"):
        out.append(shape)
    elif shape[0] == "d":
        for c in shape[2]:
            _leaf_kinds(c, out)
    elif shape[0] in ("l", "t"):
        for c in shape[1]:
            _leaf_kinds(c, out)
    elif shape[0] == "o":
        _leaf_kinds(shape[2], out)
    return out


class _Block:
    """The numeric columns of one value as one block of bytes."""

    def __init__(self) -> None:
        self.parts: list[np.ndarray] = []
        self.size = 0

    def add(self, a: np.ndarray) -> list[Any]:
        a = np.ascontiguousarray(a)
        pad = -self.size % BLOCK_ALIGN
        if pad:
            self.parts.append(np.zeros(pad, np.uint8))
        offset = self.size + pad
        self.parts.append(a.reshape(-1).view(np.uint8))
        self.size = offset + a.nbytes
        return ["c", a.dtype.str, list(a.shape), offset]

    def encoded(self, arrays: _Arrays) -> dict[str, Any]:
        raw = np.concatenate(self.parts) if self.parts else np.zeros(0, np.uint8)
        if raw.nbytes <= INLINE_BYTES:
            return {"b64": base64.b64encode(raw.tobytes()).decode("ascii")}
        arrays.append(raw)
        return {"i": len(arrays) - 1}


def _columns(shape: Any, cols: list[Any], block: _Block) -> list[Any]:
    """One column per leaf of `shape` (`cols`: each leaf's values, key by key)."""
    kinds = _leaf_kinds(shape, [])
    out: list[Any] = []
    for kind, col in zip(kinds, cols, strict=True):
        if kind == "s":
            out.append(["j", list(col)])
        elif kind in _KIND_NP:
            try:
                out.append(block.add(np.array(col, _KIND_NP[kind])))
            except OverflowError:  # an int past 64 bits: as JSON
                out.append(["j", list(col)])
        elif kind[0] == "a":
            out.append(block.add(_stacked(col, (len(col),))))
        elif kind[0] in ("D", "L", "T"):  # runs: one row of n values per key
            out.append(_run_column(kind[2], col, block))
        else:  # "g": numpy scalars of one dtype
            out.append(block.add(np.array(col, np.dtype(kind[1]))))
    return out


def _run_column(inner: Any, col: tuple[Any, ...], block: _Block) -> list[Any]:
    if inner == "s":
        return ["j", [list(v) for v in col]]
    if type(inner) is str:
        try:
            return block.add(np.array(col, _KIND_NP[inner]))
        except OverflowError:  # an int past 64 bits: as JSON
            return ["j", [list(v) for v in col]]
    return block.add(_stacked(list(chain.from_iterable(col)), (len(col), len(col[0]))))


def _stacked(arrays: Any, lead: tuple[int, ...]) -> np.ndarray:
    """np.stack of arrays of one dtype and shape, as `lead` + their shape: one concatenate
    (np.stack itself is Python per array, and was called once per key for a run)."""
    first = arrays[0]
    flat = np.concatenate(arrays) if first.ndim else np.stack(arrays)
    return flat.reshape(*lead, *first.shape)


def _dec_keyed_columns(t: dict[str, Any], arrays: _Arrays, d: int,
                       wanted: set[int] | None = None) -> Keyed:
    """A columnar Keyed; of only the keys in `wanted` when given (a chunk's slice)."""
    block = _dec_block(t["b"], arrays)
    n = int(t["n"])
    keys = _column(block, t["k"], (n,))
    hashes = _column(block, t["h"], (n, None)).tobytes()
    width = len(hashes) // n if n else 0
    keep = None if wanted is None else np.isin(keys, list(wanted))
    values = _dec_columns(t, block, arrays, d, keep)
    meta = _dec(t["meta"], arrays, d + 1)
    key_list = keys.tolist()
    return Keyed({key_list[p]: values[p] for p in sorted(values)}, meta,
                 {key_list[p]: hashes[p * width:(p + 1) * width] for p in values})


def _dec_dict_columns(t: dict[str, Any], arrays: _Arrays, d: int) -> dict[Any, Any]:
    block = _dec_block(t["b"], arrays)
    n = int(t["n"])
    if t["k"][0] == "j":
        keys = list(t["k"][1])
        if len(keys) != n or not all(type(k) is str for k in keys):
            raise ValueError("stored dict: its keys do not match its values")
    else:
        keys = _column(block, t["k"], (n,)).tolist()
    values = _dec_columns(t, block, arrays, d, None)
    if len(values) != n:
        raise ValueError("stored dict: its keys do not match its values")
    return dict(zip(keys, [values[p] for p in range(n)], strict=True))


def _dec_columns(t: dict[str, Any], block: np.ndarray, arrays: _Arrays, d: int,
                 keep: np.ndarray | None) -> dict[int, Any]:
    """{position: value} of the columnar items (those where `keep`, when given)."""
    n = int(t["n"])
    for item in t["sh"]:  # the registered objects the items refer to, decoded once
        _dec(item, arrays, d + 1)
    values: dict[int, Any] = {}
    for shape, pos_desc, col_descs in t["g"]:
        pos = np.arange(n) if pos_desc is None else _column(block, pos_desc, (None,))
        if len(pos) and (pos.min() < 0 or pos.max() >= n):
            raise ValueError("stored value: a group's items are out of range")
        sel = np.arange(len(pos)) if keep is None else np.flatnonzero(keep[pos])
        if not len(sel):
            continue
        kinds = _leaf_kinds(shape, [])
        if len(col_descs) != len(kinds):
            raise ValueError("stored value: columns do not match the shape")
        cols = [_leaf_values(block, desc, kind, len(pos), sel)
                for kind, desc in zip(kinds, col_descs, strict=True)]
        values.update(zip(pos[sel].tolist(), _built(shape, iter(cols), len(sel), arrays),
                          strict=True))
    return values


def _built(shape: Any, cols: Iterator[list[Any]], n: int, arrays: _Arrays) -> list[Any]:
    """The `n` items of one group, by column: each node of the shape made for every item
    at once (a dict per item from its fields' columns) rather than an item at a time by
    a function per node. The same values as made one item at a time."""
    if type(shape) is str:
        if shape == "n":
            return [None] * n
        if shape not in ("b", "i", "f", "s"):
            raise ValueError(f"unknown stored leaf kind {shape!r}")
        return next(cols)
    tag = shape[0]
    if tag in ("a", "g"):
        return next(cols)
    if tag in ("D", "L", "T"):  # a run: one leaf holding every value
        col = next(cols)
        if shape[2][0] == "a" and not shape[2][2]:  # 0-d arrays: a row's items are scalars
            col = [list(map(np.array, v)) for v in col]
        if tag == "D":
            names = list(shape[1])
            return [dict(zip(names, v, strict=True)) for v in col]
        return [list(v) for v in col] if tag == "L" else [tuple(v) for v in col]
    if tag in ("d", "l", "t"):
        subs = shape[2] if tag == "d" else shape[1]
        if tag == "d" and len(shape[1]) != len(subs):
            raise ValueError("stored keyed value: a dict's keys do not match its values")
        kids = [_built(c, cols, n, arrays) for c in subs]
        rows = zip(*kids, strict=True) if kids else [()] * n
        if tag == "d":
            names = list(shape[1])
            return [dict(zip(names, r, strict=True)) for r in rows]
        return [list(r) for r in rows] if tag == "l" else list(rows)
    if tag == "o":
        fn = _BY_TAG.get(shape[1])
        if fn is None:
            raise ValueError(f"no codec registered for stored type {shape[1]!r}")
        return list(map(fn, _built(shape[2], cols, n, arrays)))
    if tag == "r":
        try:
            obj = arrays.made[int(shape[1])]
        except KeyError:
            raise ValueError(f"stored value refers to object {shape[1]!r} before it") from None
        return [obj] * n
    raise ValueError(f"unknown stored shape {tag!r}")


def _dec_block(t: dict[str, Any], arrays: _Arrays) -> np.ndarray:
    if "b64" in t:  # a bytearray: the columns' arrays are writable, as decoded ones were
        return np.frombuffer(bytearray(base64.b64decode(t["b64"])), np.uint8)
    block = arrays[int(t["i"])]
    if block.dtype != np.uint8 or block.ndim != 1:
        raise ValueError("stored keyed value: its block is not bytes")
    return block


def _column(block: np.ndarray, desc: list[Any], expect: tuple[int | None, ...] = ()
            ) -> np.ndarray:
    """A numeric column: a view of the block (dtype, shape, offset checked)."""
    tag, dtype, shape, offset = desc
    dt = np.dtype(dtype)
    if tag != "c" or dt.hasobject or dt.kind not in _NUMERIC:
        raise ValueError("stored keyed value: a column that is not numbers")
    shape = tuple(int(s) for s in shape)
    if expect and (len(shape) != len(expect) or any(
            e is not None and s != e for s, e in zip(shape, expect, strict=True))):
        raise ValueError("stored keyed value: a column of the wrong length")
    nbytes = dt.itemsize * math.prod(shape)
    offset = int(offset)
    if offset < 0 or offset + nbytes > block.nbytes:
        raise ValueError("stored keyed value: a column outside its block")
    return block[offset:offset + nbytes].view(dt).reshape(shape)


def _leaf_values(block: np.ndarray, desc: list[Any], kind: Any, n: int, sel: np.ndarray
                 ) -> list[Any]:
    """One leaf's values for the group rows `sel`, as the encoder met them."""
    whole = len(sel) == n
    if desc[0] == "j":
        col = desc[1]
        if len(col) != n:
            raise ValueError("stored keyed value: a column of the wrong length")
        return list(col) if whole else [col[i] for i in sel.tolist()]
    arr = _column(block, desc)
    if len(arr) != n or arr.dtype.str != _column_dtype(kind) or \
            list(arr.shape[1:]) != _row_shape(kind):
        raise ValueError("stored keyed value: a column does not match its shape")
    arr = arr if whole else arr[sel]
    if type(kind) is str or (kind[0] in ("D", "L", "T") and type(kind[2]) is str):
        return arr.tolist()  # Python numbers (bool, int, float), a run of them per key
    if kind[0] in ("D", "L", "T"):
        return list(arr)  # a run of arrays per key: iterated, its own rows
    if kind[0] == "g":
        return list(arr)  # numpy scalars of the column's dtype
    if arr.ndim == 1:  # 0-d arrays, one per key
        return [np.array(x) for x in arr]
    return list(arr)  # each key's array: its own rows of the column


def _column_dtype(kind: Any) -> str:
    if type(kind) is str:
        return _KIND_DTYPE[kind]
    if kind[0] in ("D", "L", "T"):
        return _column_dtype(kind[2])
    return np.dtype(kind[1]).str


def _row_shape(kind: Any) -> list[int]:
    """The shape of one key's part of a column of `kind`."""
    if type(kind) is str or kind[0] == "g":
        return []
    if kind[0] == "a":
        return [int(s) for s in kind[2]]
    n = len(kind[1]) if kind[0] == "D" else int(kind[1])
    return [n, *_row_shape(kind[2])]

