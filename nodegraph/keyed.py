"""Keyed values: {keyframe -> value} with per-key hashes, so downstream knows what changed."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Hashable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

_HASH: list[Callable[[Any], bytes]] = []


def _value_hash() -> Callable[[Any], bytes]:
    """hashing.value_hash (hashing imports this module: looked up once, not per key; an
    import statement per call cost ~1 us a key)."""
    if not _HASH:
        from .hashing import value_hash

        _HASH.append(value_hash)
    return _HASH[0]


class Keyed(Mapping[int, Any]):
    """An immutable mapping of keyframe -> value, sorted by key, with optional shared `meta`."""

    __slots__ = ("_items", "_meta", "_key_hashes", "_meta_hash")

    def __init__(self, items: Mapping[int, Any] | None = None, meta: Any = None,
                 key_hashes: Mapping[int, bytes] | None = None):
        items = items or {}
        self._items: dict[int, Any] = {int(k): items[k] for k in sorted(items)}
        self._meta = meta
        # Per-key hashes the engine already knows (reused keys); the rest are computed lazily.
        # Only this value's keys: a complete table is then one of the same length.
        self._key_hashes: dict[int, bytes] = {k: h for k, h in (key_hashes or {}).items()
                                              if k in self._items}
        self._meta_hash: bytes | None = None

    @classmethod
    def _sorted(cls, items: dict[int, Any], meta: Any, key_hashes: dict[int, bytes],
                like: Keyed | None = None) -> Keyed:
        """The engine's constructor: int keys already in order, hashes known (no copies);
        `like`: a value with the same meta object, whose meta hash this one shares."""
        self = cls.__new__(cls)
        self._items, self._meta, self._key_hashes = items, meta, key_hashes
        self._meta_hash = like._meta_hash if like is not None and like._meta is meta else None
        return self

    @property
    def meta(self) -> Any:
        """What every key shares (a trace's header, a pose set's skeleton); read-only, as
        its hash is kept (`meta_hash`)."""
        return self._meta

    def __getitem__(self, key: int) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[int]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        keys = list(self._items)
        shown = keys if len(keys) <= 8 else keys[:4] + ["…"] + keys[-2:]
        return f"Keyed({len(keys)} keys: {shown})"

    @property
    def keys_sorted(self) -> list[int]:
        return list(self._items)

    def key_hash(self, key: int) -> bytes:
        h = self._key_hashes.get(key)
        if h is None:
            h = self._key_hashes[key] = _value_hash()(self._items[key])
        return h

    def meta_hash(self) -> bytes:
        """`value_hash` of `meta`, made once per value (a Keyed is immutable, its meta with
        it: the engine hashes a node's output meta and every reader's input meta, a trace
        header ~40-90 us each). Raises `Unhashable` as value_hash does (nothing kept)."""
        h = self._meta_hash
        if h is None:
            h = self._meta_hash = _value_hash()(self._meta)
        return h

    def reuse_hashes(self, other: Keyed) -> int:
        """Take `other`'s known hashes of the keys whose value is the very same object
        here (values are immutable: the same object, the same hash); returns how many.
        A whole-document node that re-makes only an edit's keys (a trace) hands on the
        others' objects, whose hashes would otherwise be made again per key."""
        theirs, mine, hashes = other._items, self._key_hashes, other._key_hashes
        n = 0
        for k, v in self._items.items():
            if k not in mine and theirs.get(k, mine) is v:
                h = hashes.get(k)
                if h is not None:
                    mine[k] = h
                    n += 1
        return n

    def hash_table(self) -> dict[int, bytes]:
        """Every key's hash as {key: hash} (filled once; do not modify it). The engine
        compares two values' tables in C to find the keys an edit changed."""
        t = self._key_hashes
        if len(t) != len(self._items):
            for k in self._items:
                if k not in t:
                    self.key_hash(k)
        return t

    def replace(self, key: int, value: Any) -> Keyed:
        """A copy with one key set; the other keys keep their hashes."""
        items = dict(self._items)
        items[key] = value
        hashes = {k: h for k, h in self._key_hashes.items() if k != key}
        return Keyed(items, self.meta, hashes)

    def without(self, key: int) -> Keyed:
        items = {k: v for k, v in self._items.items() if k != key}
        hashes = {k: h for k, h in self._key_hashes.items() if k != key}
        return Keyed(items, self.meta, hashes)


# A key's part of a report: (entry, numbers, tally, note), or None to leave the key out.
Part = tuple[Any, Sequence[float], Hashable, Any] | None


class KeyParts:
    """The per-key parts of a keyed node's `finish` report, kept between evaluations and
    re-made only for the keys the engine says changed (`ctx.changed`), with the clip-wide
    totals kept up to date as parts change: a one-key edit costs that key, not a pass
    over the clip.

    `make(keys)` gives those keys' parts, in order (one call, so a vectorised report
    makes them together). A key's part is its `entry` (e.g. its `per_key` report item), a fixed
    number of floats (NaN for none) that `total` sums and `top` maxes column-wise, a
    hashable `tally` counted over the keys (`tallies`), and a `note` (None for the usual
    key; `notes()` lists the others in key order). Totals are numpy sums over the parts
    in key order, so an edited report equals a fresh one bit for bit."""

    def __init__(self, columns: int = 0) -> None:
        self.columns = columns
        self._keys: list[int] | None = None
        self._pos: dict[int, int] = {}
        self._parts: dict[int, Part] = {}
        self._entries: dict[int, Any] = {}
        self._nums = np.zeros((0, columns))
        self._tally: Counter[Hashable] = Counter()
        self._notes: dict[int, Any] = {}

    @classmethod
    def kept(cls, ctx: Any, name: str, columns: int = 0) -> KeyParts:
        """The node's KeyParts called `name` (in ctx.memo), made on first use."""
        parts = ctx.memo.get(name)
        if not isinstance(parts, cls) or parts.columns != columns:
            parts = ctx.memo[name] = cls(columns)
        return parts

    def update(self, keys: Sequence[int], changed: Iterable[int] | None,
               make: Callable[[list[int]], Sequence[Part]]) -> KeyParts:
        """Bring the parts up to `keys`: re-make the `changed` keys' parts (every key's
        when None); keys added are made, keys gone dropped, the others kept."""
        keys = list(keys)
        if changed is not None and self._keys is not None and keys == self._keys:
            redo = [k for k in changed if k in self._pos]
            for k, part in zip(redo, make(redo), strict=True):
                self._set(k, part)
            return self
        old = self._parts if changed is not None and self._keys is not None else {}
        redo_set = set(changed or ())
        redo = [k for k in keys if k in redo_set or k not in old]
        made = dict(zip(redo, make(redo), strict=True))
        self._keys = keys
        self._parts = {k: made[k] if k in made else old[k] for k in keys}
        self._pos = {k: i for i, k in enumerate(self._keys)}
        present = [(k, p) for k, p in self._parts.items() if p is not None]
        self._entries = {k: p[0] for k, p in present}
        nums = np.full((len(self._keys), self.columns), np.nan)
        if present and self.columns:
            nums[[self._pos[k] for k, _ in present]] = [p[1] for _, p in present]
        self._nums = nums
        self._tally = Counter(p[2] for _, p in present)
        self._notes = {k: p[3] for k, p in present if p[3] is not None}
        return self

    def _set(self, k: int, part: Part) -> None:
        old = self._parts.get(k)
        if old is not None:
            self._tally[old[2]] -= 1
            if not self._tally[old[2]]:
                del self._tally[old[2]]
        self._parts[k] = part
        i = self._pos[k]
        if part is None:
            self._entries.pop(k, None)
            self._notes.pop(k, None)
            self._nums[i] = np.nan
            return
        if k in self._entries:
            self._entries[k] = part[0]
        else:  # keep the entries in key order
            self._entries = {j: p[0] for j, p in self._parts.items() if p is not None}
        if self.columns:
            self._nums[i] = part[1]
        self._tally[part[2]] += 1
        if part[3] is None:
            self._notes.pop(k, None)
        else:
            self._notes[k] = part[3]

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def keys(self) -> list[int]:
        """Every key the parts were brought up to (with a part or not), in order."""
        return list(self._keys or ())

    def part(self, key: int) -> Part:
        return self._parts.get(key)

    def column(self, column: int) -> np.ndarray:
        """The column's values by position in `keys` (NaN for a key without a part)."""
        return self._nums[:, column].copy()

    def entries(self) -> dict[int, Any]:
        """{key: entry} of the keys with a part, in key order (a copy)."""
        return dict(self._entries)

    def total(self, column: int) -> float:
        """The column's sum over the keys (NaN counts as 0)."""
        return float(np.nansum(self._nums[:, column])) if len(self._nums) else 0.0

    def top(self, column: int) -> float | None:
        """The column's largest value, None when every key's is NaN."""
        col = self._nums[:, column]
        if not len(col) or np.isnan(col).all():
            return None
        return float(np.nanmax(col))

    def tallies(self) -> Counter[Hashable]:
        return Counter(self._tally)

    def notes(self) -> dict[int, Any]:
        """{key: note} of the keys with a note, in key order."""
        return {k: self._notes[k] for k in sorted(self._notes)}
