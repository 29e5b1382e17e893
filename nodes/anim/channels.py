"""Channel selection: which joints a user means, and a clip's channels as one flat table.

A clip's flat table has 3 + 3J columns, the root position then every joint's Euler angles
in that joint's own channel order (the layout of BVH MOTION lines)."""

from __future__ import annotations

from fnmatch import fnmatchcase

import numpy as np

from .motion import Clip
from .skeleton import Skeleton

ROOT_NAMES = ("Xposition", "Yposition", "Zposition")


def channel_names(skeleton: Skeleton) -> list[str]:
    """Names of the 3 + 3J columns of a flat table: root then joint.axis in channel order."""
    names = list(ROOT_NAMES)
    for j in skeleton.joints:
        names.extend(f"{j.name}.{a}" for a in j.order.upper())
    return names


def select_joints(skeleton: Skeleton, spec: str) -> list[int]:
    """Joint indices named by a comma-separated list of names or glob patterns ("" = all)."""
    pats = [p.strip() for p in spec.split(",") if p.strip()]
    if not pats:
        return list(range(len(skeleton)))
    out = [i for i, n in enumerate(skeleton.names) if any(fnmatchcase(n, p) for p in pats)]
    for p in pats:
        if not any(fnmatchcase(n, p) for n in skeleton.names):
            raise ValueError(f"no joint matches {p!r} (joints: {', '.join(skeleton.names)})")
    return out


def flat_channels(clip: Clip) -> np.ndarray:
    """(F, 3 + 3J): root position then each joint's angles, columns named by `channel_names`."""
    return np.concatenate([clip.root, clip.channels.reshape(clip.n_frames, -1)], axis=1)
