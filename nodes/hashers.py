"""Teach the engine's value hasher about library types the nodes pass around."""

from scipy.spatial.transform import Rotation


def install() -> None:
    from nodegraph.hashing import register_hasher

    register_hasher(Rotation, lambda r: r.as_quat().tobytes())
