"""The `segments3d` port value: one keyframe's triangulated 3D segments."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np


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
        h.update(repr((self.frame, self.units, sorted(self.twist.items()),
                       sorted(self.heading.items()),
                       sorted((v, tuple(ls)) for v, ls in self.missing.items()))).encode())
        names = sorted(self.segments)
        h.update("\0".join(names).encode() + b"\1")
        h.update(b"".join([np.ascontiguousarray(self.segments[n]).tobytes() for n in names]))
        if self.root is not None:
            h.update(np.ascontiguousarray(self.root).tobytes())
        h.update(np.ascontiguousarray(self.origin, float).tobytes())
        return h.digest()
