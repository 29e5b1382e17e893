"""Keyed values: {keyframe -> value} with per-key hashes, so downstream knows what changed."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any


class Keyed(Mapping[int, Any]):
    """An immutable mapping of keyframe -> value, sorted by key, with optional shared `meta`."""

    __slots__ = ("_items", "meta", "_key_hashes", "_hash")

    def __init__(self, items: Mapping[int, Any] | None = None, meta: Any = None,
                 key_hashes: Mapping[int, bytes] | None = None):
        items = items or {}
        self._items: dict[int, Any] = {int(k): items[k] for k in sorted(items)}
        self.meta = meta
        # Per-key hashes the engine already knows (reused keys); the rest are computed lazily.
        self._key_hashes: dict[int, bytes] = dict(key_hashes or {})
        self._hash: bytes | None = None

    @classmethod
    def _sorted(cls, items: dict[int, Any], meta: Any, key_hashes: dict[int, bytes]) -> Keyed:
        """The engine's constructor: int keys already in order, hashes known (no copies)."""
        self = cls.__new__(cls)
        self._items, self.meta, self._key_hashes, self._hash = items, meta, key_hashes, None
        return self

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
            from .hashing import value_hash

            h = value_hash(self._items[key])
            self._key_hashes[key] = h
        return h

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
