"""Content hashes of values, for cache keys and early cutoff.

Hand-written because no library hashes numpy arrays, dataclasses and identity-keyed
objects together with stable, cross-process results (pickle-based hashing is neither
stable nor allowed here)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import marshal
import operator
import os
import struct
from collections.abc import Callable
from itertools import chain
from typing import Any

import numpy as np

from .keyed import Keyed

_HASHERS: dict[type, Callable[[Any], bytes | str]] = {}


class Unhashable(TypeError):
    """A value the engine cannot hash; its node is then always recomputed downstream."""


def register_hasher(cls: type, fn: Callable[[Any], bytes | str]) -> None:
    """Teach the hasher a type: `fn(value)` returns stable bytes or str."""
    _HASHERS[cls] = fn



def value_hash(value: Any) -> bytes:
    """A 16-byte digest that is equal for equal values, across processes."""
    h = hashlib.blake2b(digest_size=16)
    _feed(h, value)
    return h.digest()


def keyed_hash(meta_hash: bytes, parts: bytes) -> bytes:
    """`value_hash` of a Keyed from its meta's hash (`Keyed.meta_hash`) and its joined
    per-key parts (b"<key>=<hash>" in key order): lets the engine keep the parts between
    evaluations."""
    return hashlib.blake2b(b"K" + meta_hash + parts, digest_size=16).digest()


# Types whose values were hashed by their content_key (the last resort of `_feed`, after
# a dozen isinstance tests): their prefix, so the next value of the type goes straight
# there (a keyed node's per-key outputs are such objects, one per key)
_BY_CONTENT_KEY: dict[type, bytes] = {}


def _feed(h: Any, v: Any) -> None:
    prefix = _BY_CONTENT_KEY.get(type(v))
    if prefix is not None:
        h.update(prefix)
        _feed(h, v.content_key())
        return
    if v is None:
        h.update(b"N")
    elif v is True or v is False:
        h.update(b"T" if v else b"F")
    elif isinstance(v, int) and not isinstance(v, bool):
        h.update(b"i" + str(v).encode() + b";")
    elif isinstance(v, float):
        h.update(b"f" + struct.pack("<d", v))
    elif isinstance(v, str):
        b = v.encode()
        h.update(b"s" + str(len(b)).encode() + b":" + b)
    elif isinstance(v, bytes):
        h.update(b"b" + str(len(v)).encode() + b":" + v)
    elif isinstance(v, np.ndarray):
        h.update(b"a" + v.dtype.str.encode() + str(v.shape).encode())
        if v.dtype == object:
            for item in v.ravel():
                _feed(h, item)
        else:
            h.update(v.tobytes())  # C-order bytes whatever the layout: no copy first
    elif isinstance(v, np.generic):
        _feed(h, v.item())
    elif isinstance(v, Keyed):
        kh = v.key_hash
        h.update(b"K" + v.meta_hash() + b"".join([b"%d=" % k + kh(k) for k in v]))
    elif isinstance(v, (list, tuple)):
        h.update(b"l" if isinstance(v, list) else b"t")
        h.update(str(len(v)).encode() + b"[")
        for item in v:
            _feed(h, item)
        h.update(b"]")
    elif isinstance(v, (set, frozenset)):
        h.update(b"S[")
        for d in sorted(value_hash(item) for item in v):
            h.update(d)
        h.update(b"]")
    elif isinstance(v, dict):
        # Plain-JSON dicts (reports, inline traces) as JSON sees them (keys as text, so
        # {1: x} and {'1': x} hash alike, tuples as lists, keys sorted), encoded by the C
        # `marshal` writer: binary floats, ~10x cheaper than the JSON text on a trace
        try:
            data = marshal.dumps(_plain(v), 2)
        except (_NotPlain, TypeError, ValueError):
            data = None
        if data is not None:
            h.update(b"m" + str(len(data)).encode() + b":" + data)
            return
        # else the C JSON encoder
        try:  # no circular check: a cycle recurses either way (the walk below too)
            text = json.dumps(v, sort_keys=True, allow_nan=True, check_circular=False)
        except (TypeError, ValueError):
            text = None
        if text is not None:
            h.update(b"j" + str(len(text)).encode() + b":" + text.encode())
            return
        h.update(b"d" + str(len(v)).encode() + b"{")
        for key in sorted(v, key=repr):
            _feed(h, key)
            _feed(h, v[key])
        h.update(b"}")
    else:
        _feed_object(h, v)


class _NotPlain(TypeError):
    """A value JSON would not take as it is (the JSON text path decides)."""


_LEAF = {float, int, str, bool, type(None)}
_LIST = {list}
_STR = {str}
_KEY_TEXT = {True: "true", False: "false", None: "null"}


def _plain(v: Any) -> Any:
    """`v` as a structure that JSON text tells apart exactly when this does: every
    sequence a list, every dict one with its keys as JSON spells them, in sorted key
    order (marshal writes a dict's items in order: equal dicts, equal bytes); _NotPlain
    for anything else (then the JSON text path). A dict already so (text keys in order,
    values plain as they are: a view's segments) is taken as it is, not copied."""
    t = type(v)
    if t is list or t is tuple:
        types = set(map(type, v))
        if types <= _LEAF:  # a leaf list (coordinates): no walk in Python
            return v if t is list else list(v)
        if t is list and types == _LIST and all(set(map(type, x)) <= _LEAF for x in v):
            return v  # lists of leaf lists (a segment's two points) as they are
        return [_plain(x) for x in v]
    if t is dict:
        keys = list(v)
        if set(map(type, keys)) <= _STR:
            order = sorted(keys)
            if _leafy(v.values()):
                return v if order == keys else {k: v[k] for k in order}
            return dict(zip(order, _plain_all([v[k] for k in order]), strict=True))
        if set(map(type, keys)) == _INT:  # a report's entry per key: by column
            order = sorted(keys)
            return dict(zip(map(int.__repr__, order), _plain_all([v[k] for k in order]),
                            strict=True))
        try:
            items = sorted(v.items())  # as the JSON encoder's sort_keys (mixed: TypeError)
        except TypeError:
            raise _NotPlain from None
        return {_json_key(k): _plain(x) for k, x in items}
    if t in _LEAF:
        return v
    raise _NotPlain(t.__qualname__)


_INT = {int}


def _plain_all(values: list[Any]) -> list[Any]:
    """[_plain(x) for x in values], by column where they are dicts of the same text keys
    (a report's entry per key, a joint's numbers): a sort and a type check per column,
    not per dict. The list itself when every value is plain as it is."""
    types = set(map(type, values))
    if types <= _LEAF:
        return values
    if types == _LIST and set(map(type, chain.from_iterable(values))) <= _LEAF:
        return values
    if types == {dict} and len(values) > 1:
        outlines = set(map(tuple, values))
        if len(outlines) == 1:
            keys = next(iter(outlines))
            if not keys:
                return values
            if set(map(type, keys)) <= _STR:
                order = sorted(keys)
                cols = [list(map(operator.itemgetter(k), values)) for k in order]
                done = [_plain_all(c) for c in cols]
                if list(keys) == order and all(map(operator.is_, done, cols)):
                    return values  # each as `_plain` leaves it (sorted, plain): as it is
                return [dict(zip(order, row, strict=True)) for row in zip(*done, strict=True)]
    return [_plain(x) for x in values]


def _leafy(values: Any) -> bool:
    """Whether every value is a leaf or lists of lists down to leaves, all at one depth
    (already plain as they are): checked a level at a time in C, not value by value."""
    level = list(values)
    while level:
        types = set(map(type, level))
        if types <= _LEAF:
            return True
        if types != _LIST:
            return False
        level = list(chain.from_iterable(level))
    return True


def _json_key(k: Any) -> str:
    t = type(k)
    if t is str:
        return k
    if t is bool or k is None:
        return _KEY_TEXT[k]
    if t is int:
        return int.__repr__(k)
    if t is float:
        return json.dumps(k)  # as JSON spells a float key (NaN, Infinity included)
    raise _NotPlain(t.__qualname__)


def _feed_object(h: Any, v: Any) -> None:
    key_fn = getattr(v, "content_key", None)
    if callable(key_fn):
        k = key_fn()
        prefix = b"c" + type(v).__qualname__.encode()
        if not isinstance(v, type) and callable(getattr(type(v), "content_key", None)):
            _BY_CONTENT_KEY[type(v)] = prefix  # a method of the type, not of this value
        h.update(prefix)
        _feed(h, k)
        return
    for cls in type(v).__mro__:
        fn = _HASHERS.get(cls)
        if fn is not None:
            h.update(b"r" + cls.__qualname__.encode())
            _feed(h, fn(v))
            return
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        h.update(b"D" + type(v).__qualname__.encode())
        for f in dataclasses.fields(v):
            h.update(f.name.encode())
            _feed(h, getattr(v, f.name))
        return
    raise Unhashable(f"cannot hash a {type(v).__qualname__}: give it a content_key() method")


def safe_hash(value: Any) -> bytes:
    """value_hash, or a per-object identity digest for unhashable values (no cutoff for them)."""
    try:
        return value_hash(value)
    except Unhashable:
        return os.urandom(16)  # never equal to anything: no false cache hits
