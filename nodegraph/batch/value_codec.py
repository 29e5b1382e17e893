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
        return decode(part, arrays)
    except ValueError:
        return decode(tree, arrays)[port]


_PLAIN = frozenset((bool, int, str, type(None)))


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
        if v and type(next(iter(v.values()))) is np.ndarray:
            packed = _enc_array_dict(v, arrays, d)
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
    try:
        plain = fn(v)
    except Uncodable:
        raise
    except Exception as exc:  # a codec that cannot take this value: do not store it
        raise Uncodable(f"{tag}: {type(exc).__name__}: {exc}") from None
    return {"$": "obj", "t": tag, "n": n, "v": _enc(plain, arrays, d)}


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
