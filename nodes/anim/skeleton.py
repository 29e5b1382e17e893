"""The articulated figure: joints, rest offsets, channel orders and traceable links.

Conventions (docs/design.md §5): +Y up, metres, rest pose faces +Z, the figure's left is +X.
A joint's rotation orients the link that runs from the joint to its *tip* (one named
child, or the joint's end site). Zero rotations everywhere is the rest pose.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

DEFAULT_ORDER = "ZXY"  # BVH "Zrotation Xrotation Yrotation": the vertical twist acts first


@dataclass(frozen=True)
class Joint:
    name: str
    parent: int  # index into Skeleton.joints, -1 for the root
    offset: tuple[float, float, float]  # rest offset from the parent joint, metres
    order: str = DEFAULT_ORDER  # Euler order, scipy intrinsic letters (BVH channel order)
    tip: int | None = None  # index of the child whose joint is this link's tip
    end_site: tuple[float, float, float] | None = None  # tip offset for leaves
    twist_link: bool = False  # near-vertical link whose twist is entered by hand
    default_twist: float = 0.0  # degrees about the link's own axis
    traceable: bool = True


@dataclass(frozen=True)
class Skeleton:
    name: str
    joints: tuple[Joint, ...]
    unit_scale: float = 1.0  # metres per file unit of the source it came from
    _index: dict[str, int] = field(default=None, compare=False, repr=False)  # type: ignore

    def __post_init__(self) -> None:
        index = {j.name: i for i, j in enumerate(self.joints)}
        if len(index) != len(self.joints):
            raise ValueError(f"skeleton {self.name!r} has duplicate joint names")
        for i, j in enumerate(self.joints):
            if j.parent >= i:
                raise ValueError(f"joint {j.name!r} must come after its parent")
        object.__setattr__(self, "_index", index)

    def __hash__(self) -> int:
        # the dataclass's field hash, made once: lru_caches keyed on the skeleton (the
        # solve plans) hashed all its joints on every call (~30 us on a 31-joint rig)
        h = self.__dict__.get("_field_hash")
        if h is None:
            h = self.__dict__["_field_hash"] = hash((self.name, self.joints, self.unit_scale))
        return h

    # --- lookup -----------------------------------------------------------
    def __len__(self) -> int:
        return len(self.joints)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"skeleton {self.name!r} has no joint {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @cached_property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @cached_property
    def offsets(self) -> np.ndarray:
        """(J, 3) rest offsets from each joint's parent."""
        return np.array([j.offset for j in self.joints], dtype=np.float64)

    def children(self, i: int) -> list[int]:
        return list(self.child_lists[i])

    @cached_property
    def child_lists(self) -> tuple[tuple[int, ...], ...]:
        """Children of every joint, built once (a scan per call is quadratic on big rigs)."""
        out: list[list[int]] = [[] for _ in self.joints]
        for k, j in enumerate(self.joints):
            if j.parent >= 0:
                out[j.parent].append(k)
        return tuple(tuple(c) for c in out)

    @cached_property
    def tip_offsets(self) -> np.ndarray:
        """(J, 3) vector from each joint to its link's tip, in the joint's rest frame.

        Zero where the joint has no tip (it is not a link)."""
        out = np.zeros((len(self.joints), 3))
        for i, j in enumerate(self.joints):
            if j.tip is not None:
                out[i] = self.joints[j.tip].offset
            elif j.end_site is not None:
                out[i] = j.end_site
        return out

    @cached_property
    def links(self) -> list[str]:
        """Joints that are traced: they have a tip at non-zero distance."""
        lengths = np.linalg.norm(self.tip_offsets, axis=1)
        return [j.name for i, j in enumerate(self.joints) if j.traceable and lengths[i] > 1e-9]

    @cached_property
    def link_indices(self) -> np.ndarray:
        return np.array([self.index(n) for n in self.links], dtype=np.int64)

    def path_to_root(self, i: int) -> list[int]:
        """Joint i and its ancestors up to the root, i first."""
        out = [int(i)]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out

    def tip_index(self, i: int) -> int | None:
        """Child index of link i's tip, None for an end site."""
        return self.joints[i].tip

    @cached_property
    def rest_positions(self) -> np.ndarray:
        """(J, 3) world joint positions in the rest pose, root at its offset."""
        pos = np.zeros((len(self.joints), 3))
        for i, j in enumerate(self.joints):
            pos[i] = j.offset if j.parent < 0 else pos[j.parent] + j.offset
        return pos

    @cached_property
    def rest_tips(self) -> np.ndarray:
        return self.rest_positions + self.tip_offsets

    def height(self) -> float:
        """Rest-pose vertical extent of joints and tips."""
        ys = np.concatenate([self.rest_positions[:, 1], self.rest_tips[:, 1]])
        return float(ys.max() - ys.min())

    def content_key(self) -> bytes:
        """Stable hash of the whole skeleton, for the engine's cache."""
        return self._digest

    @cached_property
    def _digest(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        h.update(repr((self.name, self.joints, self.unit_scale)).encode())
        return h.digest()


def limb_tips(parents: np.ndarray, offsets: np.ndarray, up=(0.0, 1.0, 0.0)) -> list[int | None]:
    """The tip child of every joint: the child that continues the limb.

    Candidates are the children at a non-zero offset. With one, it is the tip; with
    several, the one whose subtree (the child and everything below it, by mean rest
    position) lies most nearly straight on from the bone entering the joint: hand ->
    middle finger, chest -> neck. The bone entering the root (or a joint reached only
    through zero-length bones) is taken as straight up, so hips -> spine. A child whose
    few joints all lie on the bone to a larger sibling (a twist or helper bone: 3ds Max's
    UpArmTwist, Maya's and UE's upperarm_twist_01, placed along the arm, corrective
    children and all) is never the tip: straight on as well, it would halve the bone,
    and which of the two won was rounding. None: no child
    at a non-zero offset (the link's tip is then its end site, if any). Linear in joints;
    parents must come before their children."""
    parents = np.asarray(parents, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    J = len(parents)
    pos = np.zeros((J, 3))
    for i in range(J):
        pos[i] = offsets[i] if parents[i] < 0 else pos[parents[i]] + offsets[i]
    total, count = pos.copy(), np.ones(J)
    for i in range(J - 1, 0, -1):  # children after parents: sums flow up in one pass
        p = parents[i]
        if p >= 0:
            total[p] += total[i]
            count[p] += count[i]
    scale = max(float(np.abs(offsets).max()) if J else 0.0, 1e-300)
    nonzero = np.linalg.norm(offsets, axis=1) > 1e-9 * scale
    entering = np.zeros((J, 3))  # direction of the nearest non-zero bone above each joint
    up = np.asarray(up, float)
    for i in range(J):
        p = parents[i]
        if nonzero[i] and p >= 0:
            entering[i] = offsets[i] / np.linalg.norm(offsets[i])
        else:
            entering[i] = entering[p] if p >= 0 else up
    candidates: list[list[int]] = [[] for _ in range(J)]
    kids: list[list[int]] = [[] for _ in range(J)]
    for k in range(J):
        if parents[k] >= 0:
            kids[parents[k]].append(k)
            if nonzero[k]:
                candidates[parents[k]].append(k)
    tips: list[int | None] = []
    for i in range(J):
        c = candidates[i]
        if len(c) > 1:
            c = [k for k in c if not _helper_bone(k, c, pos, i, count, kids)]
        if len(c) <= 1:
            tips.append(c[0] if c else None)
            continue
        d = total[c] / count[c][:, None] - pos[i]
        n = np.linalg.norm(d, axis=1)
        cos = d @ entering[i] / np.where(n > 0, n, 1.0)
        tips.append(c[int(np.argmax(cos))])
    return tips


HELPER_OFF_LINE = 0.05  # of the bone's length: a twist bone this near its line is on it
HELPER_MAX = 4  # joints in a helper's subtree (a twist bone and its corrective children)


def _helper_bone(k: int, siblings: list[int], pos: np.ndarray, parent: int,
                 count: np.ndarray, kids: list[list[int]]) -> bool:
    """Whether child k is a twist or helper bone of `parent`: a few joints (itself and
    any corrective children) all on the bone from the parent to a larger sibling, short of
    its end."""
    if count[k] > HELPER_MAX:
        return False
    members, todo = [], [k]
    while todo:
        m = todo.pop()
        members.append(m)
        todo.extend(kids[m])
    rel = pos[members] - pos[parent]
    for s in siblings:
        if s == k or count[s] <= count[k]:
            continue
        bone = pos[s] - pos[parent]
        along = rel @ bone / float(bone @ bone)
        off = np.linalg.norm(rel - along[:, None] * bone, axis=1)
        if np.all((along > 0.0) & (along < 1.0)) and \
                np.all(off <= HELPER_OFF_LINE * np.linalg.norm(bone)):
            return True
    return False


def straight_on_ends(parents: np.ndarray, offsets: np.ndarray, tips: list[int | None],
                     ends: list, up=(0.0, 1.0, 0.0), cone_deg: float = 30.0) -> dict[int, tuple]:
    """End sites for joints whose children are all leaves none of which continues the
    limb (a head whose only children are the eyes): {joint: end site}, straight on from
    the bone entering the joint, as far as its farthest leaf reaches. Such a joint's
    link then runs where an animator draws it, not to one eye."""
    parents = np.asarray(parents, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    J = len(parents)
    kids: list[list[int]] = [[] for _ in range(J)]
    for k in range(J):
        if parents[k] >= 0:
            kids[parents[k]].append(k)
    out: dict[int, tuple] = {}
    for i in range(J):
        c = [k for k in kids[i] if np.linalg.norm(offsets[k]) > 0]
        if len(c) < 2 or any(kids[k] for k in c) or tips[i] is None:
            continue
        p, u = i, None
        while p >= 0 and u is None:  # the nearest non-zero bone above
            if parents[p] >= 0 and np.linalg.norm(offsets[p]) > 0:
                u = offsets[p] / np.linalg.norm(offsets[p])
            p = parents[p]
        u = np.asarray(up, float) if u is None else u
        t = offsets[tips[i]]
        if t @ u >= np.cos(np.deg2rad(cone_deg)) * np.linalg.norm(t):
            continue
        reach = max(float(np.linalg.norm(offsets[k] + (np.asarray(ends[k]) if ends[k] is not None
                                                        else 0.0))) for k in c)
        out[i] = tuple(float(v) for v in u * reach)
    return out


def _j(name: str, parent: str | None, offset, names: list[str], **kw) -> Joint:
    p = names.index(parent) if parent else -1
    names.append(name)
    return Joint(name=name, parent=p, offset=tuple(float(v) for v in offset), **kw)


def humanoid17() -> Skeleton:
    """The default 17-link figure (thesis: seventeen links), 1.70 m tall, T-pose at rest."""
    n: list[str] = []
    spec = [
        ("Hips", None, (0.0, 0.95, 0.0), dict(twist_link=True)),
        ("Spine", "Hips", (0.0, 0.10, 0.0), dict(twist_link=True)),
        ("Chest", "Spine", (0.0, 0.15, 0.0), dict(twist_link=True)),
        ("Neck", "Chest", (0.0, 0.22, 0.0), dict(twist_link=True)),
        ("Head", "Neck", (0.0, 0.10, 0.0), dict(twist_link=True, end_site=(0.0, 0.18, 0.0))),
        ("LeftArm", "Chest", (0.17, 0.19, 0.0), {}),
        ("LeftForeArm", "LeftArm", (0.28, 0.0, 0.0), {}),
        ("LeftHand", "LeftForeArm", (0.26, 0.0, 0.0), dict(end_site=(0.18, 0.0, 0.0))),
        ("RightArm", "Chest", (-0.17, 0.19, 0.0), {}),
        ("RightForeArm", "RightArm", (-0.28, 0.0, 0.0), {}),
        ("RightHand", "RightForeArm", (-0.26, 0.0, 0.0), dict(end_site=(-0.18, 0.0, 0.0))),
        ("LeftUpLeg", "Hips", (0.09, -0.04, 0.0), {}),
        ("LeftLeg", "LeftUpLeg", (0.0, -0.43, 0.0), {}),
        ("LeftFoot", "LeftLeg", (0.0, -0.42, 0.0), dict(end_site=(0.0, -0.06, 0.15))),
        ("RightUpLeg", "Hips", (-0.09, -0.04, 0.0), {}),
        ("RightLeg", "RightUpLeg", (0.0, -0.43, 0.0), {}),
        ("RightFoot", "RightLeg", (0.0, -0.42, 0.0), dict(end_site=(0.0, -0.06, 0.15))),
    ]
    tips = {"Hips": "Spine", "Spine": "Chest", "Chest": "Neck", "Neck": "Head",
            "LeftArm": "LeftForeArm", "LeftForeArm": "LeftHand",
            "RightArm": "RightForeArm", "RightForeArm": "RightHand",
            "LeftUpLeg": "LeftLeg", "LeftLeg": "LeftFoot",
            "RightUpLeg": "RightLeg", "RightLeg": "RightFoot"}
    order = [s[0] for s in spec]
    joints = [_j(name, parent, off, n, tip=(order.index(tips[name]) if name in tips else None),
                 **kw) for name, parent, off, kw in spec]
    return Skeleton(name="humanoid17", joints=tuple(joints))


SKELETONS = {"humanoid17": humanoid17}
