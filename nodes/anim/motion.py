"""Poses and clips: the shared animation values every stage passes along.

A `Pose` is one keyframe (root position + local joint rotations); a `PoseSet` is the
keyed collection of them. A `Clip` is sampled motion at a frame rate whose editable
curves are Euler channels in degrees, per joint, in that joint's channel order,
unwrapped (no 359 -> 0 jumps).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from .rotations import compose
from .skeleton import Skeleton

# How a joint's rotation at a keyframe was obtained.
SOLVED, HAND_SET, CARRIED, REST = "solved", "hand-set", "carried", "rest"


def _digest(*arrays: np.ndarray, extra: bytes = b"") -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.asarray(a)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())  # C-order bytes of any layout
    h.update(extra)
    return h.digest()


_PROVENANCE_TEXT: dict[tuple[tuple[str, str], ...], bytes] = {}


def _provenance_text(prov: Mapping[str, str]) -> bytes:
    """A pose's provenance as sorted joint=kind text, kept per (items in order): a clip's
    poses share a few (every joint solved, a hand-set one), and sorting ~30 joints'
    items was half of a pose's content key."""
    items = tuple(prov.items())
    got = _PROVENANCE_TEXT.get(items)
    if got is None:
        got = "\0".join(map("=".join, sorted(items))).encode()
        if len(_PROVENANCE_TEXT) > 1024:  # edits make new mixes: never grow without bound
            _PROVENANCE_TEXT.clear()
        _PROVENANCE_TEXT[items] = got
    return got


@dataclass(frozen=True, eq=False)
class Pose:
    skeleton: Skeleton
    frame: int
    root: np.ndarray  # (3,) world position of the root joint, metres
    quats: np.ndarray  # (J, 4) local rotations, scipy (x, y, z, w)
    provenance: Mapping[str, str] = field(default_factory=dict)  # joint -> SOLVED/…

    @property
    def rotations(self) -> Rotation:
        return Rotation.from_quat(self.quats)

    def euler(self) -> np.ndarray:
        """(J, 3) degrees, each joint in its own channel order."""
        return quats_to_euler(self.skeleton, self.quats[None])[0]

    def content_key(self) -> bytes:
        return _digest(self.root, self.quats,
                       extra=self.skeleton.content_key() + str(self.frame).encode()
                       + _provenance_text(self.provenance))

    @staticmethod
    def rest(skeleton: Skeleton, frame: int = 0, root: np.ndarray | None = None) -> Pose:
        quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(skeleton), 1))
        r = skeleton.rest_positions[0] if root is None else np.asarray(root, float)
        return Pose(skeleton, frame, r.copy(), quats, {n: REST for n in skeleton.names})


class PoseSet(Mapping[int, Pose]):
    """Keyframes -> Pose, sorted by frame; wraps any mapping of poses (e.g. engine Keyed)."""

    def __init__(self, poses: Mapping[int, Pose], skeleton: Skeleton | None = None):
        self._poses = {int(k): poses[k] for k in sorted(poses)}
        if skeleton is None:
            if not self._poses:
                raise ValueError("an empty PoseSet needs its skeleton")
            skeleton = next(iter(self._poses.values())).skeleton
        self.skeleton = skeleton

    def __getitem__(self, k: int) -> Pose:
        return self._poses[k]

    def __iter__(self) -> Iterator[int]:
        return iter(self._poses)

    def __len__(self) -> int:
        return len(self._poses)

    @property
    def frames(self) -> np.ndarray:
        return np.array(list(self._poses), dtype=np.int64)

    def roots(self) -> np.ndarray:
        return np.array([p.root for p in self._poses.values()]).reshape(-1, 3)

    def quats(self) -> np.ndarray:
        return np.array([p.quats for p in self._poses.values()]).reshape(-1, len(self.skeleton), 4)

    def euler(self) -> np.ndarray:
        """(K, J, 3) degrees per keyframe, unwrapped along the keyframes."""
        return unwrap_degrees(quats_to_euler(self.skeleton, self.quats()))

    def quats_of(self, only: Sequence[int]) -> np.ndarray:
        """`quats` for `only` and their ancestors (NaN elsewhere; all of them when already
        made): the same bits, for a caller that reads a few joints of a long clip."""
        if "quats" in self.__dict__:
            return self.quats
        return euler_to_quats(self.skeleton, self.channels, only)

    def positions(self) -> np.ndarray:
        """(K, J, 3) world joint positions at every keyframe."""
        return forward_kinematics(self.skeleton, self.roots(), self.quats())

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        for p in self._poses.values():
            h.update(p.content_key())
        return h.digest()


@dataclass(frozen=True, eq=False)
class Clip:
    skeleton: Skeleton
    fps: float
    root: np.ndarray  # (F, 3) world root position, metres
    channels: np.ndarray  # (F, J, 3) Euler degrees in each joint's order, unwrapped

    def __post_init__(self) -> None:
        F = self.root.shape[0]
        if self.root.shape != (F, 3) or self.channels.shape != (F, len(self.skeleton), 3):
            raise ValueError(
                f"clip shapes disagree: root {self.root.shape}, channels {self.channels.shape}, "
                f"{len(self.skeleton)} joints")
        if not self.fps > 0:
            raise ValueError(f"clip frame rate must be positive, got {self.fps}")

    @property
    def n_frames(self) -> int:
        return int(self.root.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return (self.n_frames - 1) / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    @cached_property
    def quats(self) -> np.ndarray:
        """(F, J, 4) local joint rotations, scipy (x, y, z, w)."""
        return euler_to_quats(self.skeleton, self.channels)

    def quats_of(self, only: Sequence[int]) -> np.ndarray:
        """`quats` for `only` and their ancestors (NaN elsewhere; all of them when already
        made): the same bits, for a caller that reads a few joints of a long clip."""
        if "quats" in self.__dict__:
            return self.quats
        return euler_to_quats(self.skeleton, self.channels, only)

    def positions(self) -> np.ndarray:
        """(F, J, 3) world joint positions."""
        return forward_kinematics(self.skeleton, self.root, self.quats)

    def replace(self, **changes) -> Clip:
        kw = dict(skeleton=self.skeleton, fps=self.fps, root=self.root, channels=self.channels)
        kw.update(changes)
        return Clip(**kw)

    def content_key(self) -> bytes:
        return _digest(self.root, self.channels,
                       extra=self.skeleton.content_key() + repr(float(self.fps)).encode())

    @staticmethod
    def from_quats(skeleton: Skeleton, fps: float, root: np.ndarray, quats: np.ndarray) -> Clip:
        ch = unwrap_degrees(quats_to_euler(skeleton, quats))
        return Clip(skeleton, float(fps), np.asarray(root, float), ch)


def _order_groups(skeleton: Skeleton) -> dict[str, np.ndarray]:
    groups: dict[str, list[int]] = {}
    for i, j in enumerate(skeleton.joints):
        groups.setdefault(j.order, []).append(i)
    return {o: np.array(ix) for o, ix in groups.items()}


def euler_to_quats(skeleton: Skeleton, channels: np.ndarray,
                   only: Sequence[int] | None = None) -> np.ndarray:
    """(..., J, 3) degrees in each joint's order -> (..., J, 4) quaternions. `only`: just
    these joints and their ancestors (the others NaN), the same bits for them."""
    channels = np.asarray(channels, float)
    out = np.empty(channels.shape[:-1] + (4,))
    groups = _order_groups(skeleton)
    if only is not None:
        out[:] = np.nan
        need = _ancestry(tuple(skeleton.parents), tuple(sorted(set(only))))
        groups = {o: ix[np.isin(ix, list(need))] for o, ix in groups.items()}
    for order, ix in groups.items():
        if not len(ix):
            continue
        sub = channels[..., ix, :]
        out[..., ix, :] = Rotation.from_euler(order, sub.reshape(-1, 3), degrees=True) \
            .as_quat().reshape(sub.shape[:-1] + (4,))
    return out


def quats_to_euler(skeleton: Skeleton, quats: np.ndarray) -> np.ndarray:
    """(..., J, 4) quaternions -> (..., J, 3) degrees in each joint's order (wrapped)."""
    quats = np.asarray(quats, float)
    out = np.empty(quats.shape[:-1] + (3,))
    for order, ix in _order_groups(skeleton).items():
        sub = quats[..., ix, :]
        out[..., ix, :] = Rotation.from_quat(sub.reshape(-1, 4)) \
            .as_euler(order, degrees=True).reshape(sub.shape[:-1] + (3,))
    return out


def unwrap_degrees(channels: np.ndarray, axis: int = 0) -> np.ndarray:
    """Remove 360° jumps along the time axis."""
    return np.rad2deg(np.unwrap(np.deg2rad(channels), axis=axis))


@lru_cache(maxsize=64)
def _depth_levels(parents: tuple[int, ...]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The non-root joints grouped by depth, with their parents: (joints, parents) per level."""
    depth = [0] * len(parents)
    for i, p in enumerate(parents):  # parents come before their children
        depth[i] = 0 if p < 0 else depth[p] + 1
    levels = []
    for d in range(1, max(depth, default=0) + 1):
        joints = [i for i in range(len(parents)) if depth[i] == d]
        levels.append((np.array(joints), np.array([parents[i] for i in joints])))
    return tuple(levels)


@lru_cache(maxsize=64)
def _ancestry(parents: tuple[int, ...], only: tuple[int, ...]) -> frozenset[int]:
    """`only` and every ancestor of theirs."""
    need: set[int] = set()
    for j in only:
        while j >= 0 and j not in need:
            need.add(j)
            j = parents[j]
    return frozenset(need)


@lru_cache(maxsize=64)
def _levels_of(parents: tuple[int, ...], only: tuple[int, ...]
               ) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """`_depth_levels` kept to `only` and their ancestors (levels left empty dropped)."""
    need = _ancestry(parents, only)
    out = []
    for joints, pars in _depth_levels(parents):
        keep = np.array([int(j) in need for j in joints], bool)
        if keep.any():
            out.append((joints[keep], pars[keep]))
    return tuple(out)


def world_rotations(skeleton: Skeleton, quats: np.ndarray,
                    only: Sequence[int] | None = None) -> np.ndarray:
    """(F, J, 4) local -> (F, J, 4) world rotations, vectorised over frames.

    One Rotation product per tree depth, not per joint: scipy's fixed cost per call is
    most of the time on a few frames (an edited keyframe's window); each element goes
    through the same operations either way, so the result is the same bit for bit.
    `only`: just these joints and their ancestors are made (the others are NaN): the
    same bits for them, for a caller that reads a few joints of a long skeleton."""
    quats = np.asarray(quats, float)
    world = np.empty_like(quats)
    levels = _depth_levels(tuple(skeleton.parents))
    if only is not None:
        world[:] = np.nan
        levels = _levels_of(tuple(skeleton.parents), tuple(sorted(set(only))))
    roots = [i for i, p in enumerate(skeleton.parents) if p < 0]
    world[:, roots] = quats[:, roots]
    n = quats.shape[0]
    for joints, parents in levels:
        parent = Rotation.from_quat(world[:, parents].reshape(-1, 4))
        local = Rotation.from_quat(quats[:, joints].reshape(-1, 4))
        world[:, joints] = compose(parent, local).as_quat().reshape(n, len(joints), 4)
    return world


def forward_kinematics(skeleton: Skeleton, root: np.ndarray, quats: np.ndarray,
                       with_tips: bool = False, world: np.ndarray | None = None,
                       only: Sequence[int] | None = None
                       ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """World joint positions for every frame: root (F, 3), quats (F, J, 4) -> (F, J, 3).

    With `with_tips`, also the (F, J, 3) tip of every joint's link (equal to the
    joint for joints that are not links). `world`: `world_rotations(skeleton, quats)` when
    already made (they are the same, bit for bit, made for one frame or many). `only`:
    just these joints and their ancestors are placed (the others NaN; tips only of
    `only`), the same bits for them: a foot check reads a few joints of a whole clip."""
    root = np.asarray(root, float).reshape(-1, 3)
    quats = np.asarray(quats, float).reshape(root.shape[0], len(skeleton), 4)
    if world is None:
        world = world_rotations(skeleton, quats, only)
    need = _ancestry(tuple(skeleton.parents), tuple(sorted(set(only)))) \
        if only is not None else None
    pos = np.empty(quats.shape[:-1] + (3,)) if need is None else \
        np.full(quats.shape[:-1] + (3,), np.nan)
    offsets = skeleton.offsets
    turns = _parent_matrices(skeleton, world, need)
    for i, p in enumerate(skeleton.parents):
        if need is not None and i not in need:
            continue
        if p < 0:
            pos[:, i] = root
        else:
            pos[:, i] = pos[:, p] + _turned(turns[:, p], offsets[i])
    if not with_tips:
        return pos
    if only is None:
        return pos, pos + np.einsum("fjab,jb->fja", turns, skeleton.tip_offsets)
    sel = sorted(set(only))
    tips = np.full_like(pos, np.nan)
    tips[:, sel] = pos[:, sel] + np.einsum("fjab,jb->fja", _matrices(world[:, sel]),
                                           skeleton.tip_offsets[sel])
    return pos, tips


def _parent_matrices(skeleton: Skeleton, world: np.ndarray, need: set[int] | None
                     ) -> np.ndarray:
    """(F, J, 3, 3) world rotation matrices of every joint, or (`need` given) of the
    parents of the joints in `need` (the others NaN), made in one call for every frame."""
    if need is None:
        return _matrices(world)
    parents = sorted({p for i, p in enumerate(skeleton.parents)
                      if p >= 0 and i in need})
    turns = np.full(world.shape[:-1] + (3, 3), np.nan)
    if parents:
        turns[:, parents] = _matrices(world[:, parents])
    return turns


def _turned(matrices: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(F, 3) `offset` turned by each of the (F, 3, 3) `matrices`. Written out term by
    term, not with `Rotation.apply` or a matrix product: a frame's result is then the
    same bits however many frames are turned together (scipy rounds differently for one
    rotation and for many, and BLAS sums in an order that depends on the shape), so a
    pose placed alone equals the same pose placed with its whole clip, as chunks of a
    split shot need, and a clip is placed in one pass instead of a rotation per joint
    and frame."""
    return matrices[..., 0] * offset[0] + matrices[..., 1] * offset[1] \
        + matrices[..., 2] * offset[2]


def _matrices(quats: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(quats.reshape(-1, 4)).as_matrix().reshape(quats.shape[:-1] + (3, 3))
