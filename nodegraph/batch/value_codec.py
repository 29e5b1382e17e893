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
from collections.abc import Callable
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

    def __init__(self, obj: Any):
        super().__init__(type(obj).__qualname__)
        self.obj = obj


@dataclasses.dataclass
class _Walk:
    """One columnar encoding's state: the shared list and which objects go there."""

    arrays: _Arrays
    shared_objects: dict[int, Any]  # id -> object (kept: an id is unique while it lives)
    shared: list[Any] = dataclasses.field(default_factory=list)
    inlined: dict[int, Any] = dataclasses.field(default_factory=dict)  # id -> object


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
            if not isinstance(exc, _Shared) or len(shared) >= MAX_SHARED:
                return None
            shared[id(exc.obj)] = exc.obj


def _enc_columns_once(values: list[Any], walk: _Walk, d: int,
                      head: Callable[[_Block], dict[str, Any]]) -> dict[str, Any]:
    groups: dict[Any, tuple[list[int], list[list[Any]]]] = {}
    for i, x in enumerate(values):
        leaves: list[Any] = []
        shape = _shape(x, leaves, walk, d)
        group = groups.get(shape)
        if group is None:
            if len(groups) >= MAX_SHAPES and 4 * len(groups) >= len(values):
                raise _NotColumnar
            group = groups[shape] = ([], [])
        group[0].append(i)
        group[1].append(leaves)
    block = _Block()
    out = {**head(block), "n": len(values), "sh": walk.shared}
    out["g"] = [[shape, None if len(groups) == 1 else block.add(np.array(pos, np.int64)),
                 _columns(shape, rows, block)] for shape, (pos, rows) in groups.items()]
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


def _columns(shape: Any, rows: list[list[Any]], block: _Block) -> list[Any]:
    """One column per leaf of `shape` over `rows` (each key's leaves in order)."""
    kinds = _leaf_kinds(shape, [])
    cols = list(zip(*rows, strict=True)) if kinds else []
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
            out.append(block.add(np.stack(col)))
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
    return block.add(np.stack([np.stack(v) for v in col]))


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
        build = _builder(shape, arrays, [0])
        kinds = _leaf_kinds(shape, [])
        if len(col_descs) != len(kinds):
            raise ValueError("stored value: columns do not match the shape")
        cols = [_leaf_values(block, desc, kind, len(pos), sel)
                for kind, desc in zip(kinds, col_descs, strict=True)]
        rows = zip(*cols, strict=True) if cols else [()] * len(sel)
        for p, row in zip(pos[sel].tolist(), rows, strict=True):
            values[p] = build(row)
    return values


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


def _builder(shape: Any, arrays: _Arrays, at: list[int]) -> Callable[[tuple[Any, ...]], Any]:
    """A function of one key's leaves (a row) rebuilding its value; `at` counts leaves."""
    if type(shape) is str:
        if shape == "n":
            return lambda r: None
        if shape not in ("b", "i", "f", "s"):
            raise ValueError(f"unknown stored leaf kind {shape!r}")
        return _leaf(at)
    tag = shape[0]
    if tag in ("a", "g"):
        return _leaf(at)
    if tag in ("D", "L", "T"):  # a run: one leaf holding every value
        j = at[0]
        at[0] += 1
        if tag == "D":
            names = list(shape[1])
            return lambda r: dict(zip(names, r[j], strict=True))
        return (lambda r: list(r[j])) if tag == "L" else (lambda r: tuple(r[j]))
    if tag == "d":
        names = list(shape[1])
        if len(names) != len(shape[2]):
            raise ValueError("stored keyed value: a dict's keys do not match its values")
        if all(_is_leaf(c) for c in shape[2]):  # a dict of leaves: a slice of the row
            a = at[0]
            at[0] += len(names)
            return lambda r: dict(zip(names, r[a:a + len(names)], strict=True))
        fs = [_builder(c, arrays, at) for c in shape[2]]
        return lambda r: dict(zip(names, [f(r) for f in fs], strict=True))
    if tag in ("l", "t"):
        fs = [_builder(c, arrays, at) for c in shape[1]]
        if tag == "l":
            return lambda r: [f(r) for f in fs]
        return lambda r: tuple([f(r) for f in fs])
    if tag == "o":
        fn = _BY_TAG.get(shape[1])
        if fn is None:
            raise ValueError(f"no codec registered for stored type {shape[1]!r}")
        inner = _builder(shape[2], arrays, at)
        return lambda r: fn(inner(r))
    if tag == "r":
        try:
            obj = arrays.made[int(shape[1])]
        except KeyError:
            raise ValueError(f"stored value refers to object {shape[1]!r} before it") from None
        return lambda r: obj
    raise ValueError(f"unknown stored shape {tag!r}")


def _is_leaf(shape: Any) -> bool:
    return (type(shape) is str and shape != "n") or shape[0] in ("a", "g")


def _leaf(at: list[int]) -> Callable[[tuple[Any, ...]], Any]:
    j = at[0]
    at[0] += 1
    return lambda r: r[j]
