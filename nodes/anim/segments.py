"""The `segments3d` port value: one keyframe's triangulated 3D segments."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

_HEADERS: dict[tuple[str, ...], tuple[list[str], bytes]] = {}


def _names_header(links: tuple[str, ...]) -> tuple[list[str], bytes]:
    """The links sorted and their NUL-joined text, kept per link order (a clip's keys
    share a few)."""
    got = _HEADERS.get(links)
    if got is None:
        names = sorted(links)
        got = (names, "\0".join(names).encode() + b"\1")
        if len(_HEADERS) > 256:  # a stream of odd orders must not grow it
            _HEADERS.clear()
        _HEADERS[links] = got
    return got


@dataclass(frozen=True, eq=False)
class Segments3D:
    frame: int
    units: str  # "px" (orthogonal view frame, pixels) or "m"
    segments: dict[str, np.ndarray]  # link -> (2, 3): [joint, tip]
    reproj_px: dict[str, float]  # link -> RMS reprojection error, pixels
    reproj_mm: dict[str, float] | None  # link -> RMS ray distance, mm (metric methods)
    missing: dict[str, list[str]]  # view -> skeleton links not traced in that view
    root: np.ndarray | None = None  # (3,) triangulated root mark, if traced in enough views
    twist: dict[str, float] = field(default_factory=dict)  # hand-entered twist, degrees
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))  # world m of view (0,0,0)
    heading: dict[str, float] = field(default_factory=dict)  # hand-entered world heading, deg

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        # NUL-separated text, floats by repr (exact): a tenth of repr() of the tuples
        h.update("\0".join([
            str(self.frame), self.units,
            "\1".join([f"{k}={v!r}" for k, v in sorted(self.twist.items())]),
            "\1".join([f"{k}={v!r}" for k, v in sorted(self.heading.items())]),
            "\1".join([v + "\2" + "\3".join(ls) for v, ls in sorted(self.missing.items())]),
        ]).encode())
        segs = self.segments
        names, header = _names_header(tuple(segs))
        h.update(header)
        # tobytes() gives C-order bytes of any layout: no contiguous copy needed (the
        # engine hashes every key's segments; this is most of its per-key cost)
        h.update(b"".join([segs[n].tobytes() for n in names]))
        if self.root is not None:
            h.update(np.asarray(self.root).tobytes())
        h.update(np.asarray(self.origin, float).tobytes())
        return h.digest()
