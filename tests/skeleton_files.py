"""Skeleton files other tools write, made in the tests: rest-only BVHs, Blender's Z-up
metres, a CMU ASF-style rig with zero-length rotating joints, a Daz/Poser-style hand."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim import Clip, Pose, Skeleton, forward_kinematics
from nodes.anim.bvh import bvh_text
from nodes.anim.segments import Segments3D


def rest_bvh(skeleton: Skeleton, frames: int = 1, unit: str | float = "cm") -> str:
    """The skeleton as a BVH rest file: `frames` frames of zeros (0 frames -> one)."""
    F = max(frames, 1)
    clip = Clip(skeleton, 30.0, np.tile(skeleton.rest_positions[0], (F, 1)),
                np.zeros((F, len(skeleton), 3)))
    return bvh_text(clip, unit)


def z_up(text: str) -> str:
    """A Y-up BVH's HIERARCHY rewritten as Blender writes it: Z up, figure facing -Y, in
    metres (OFFSETs only; the motion lines are left as they are, so pass a rest file)."""
    out = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("OFFSET"):
            x, y, z = (float(v) * 0.01 for v in s.split()[1:])  # cm -> m
            pad = line[: len(line) - len(line.lstrip())]
            line = f"{pad}OFFSET {x:.9f} {-z:.9f} {y:.9f}"
        out.append(line)
    return "\n".join(out) + "\n"


def asf_style() -> Skeleton:
    """A CMU ASF-converted rig: zero-length root, a zero-length `thorax` from which
    lowerneck and both clavicles start, zero-length wrists; Y-up metres."""
    spec = [
        ("root", None, (0, 0.95, 0)), ("lowerback", "root", (0, 0, 0)),
        ("upperback", "lowerback", (0, 0.12, 0.0)), ("thorax", "upperback", (0, 0.12, 0.01)),
        ("lowerneck", "thorax", (0, 0, 0)), ("upperneck", "lowerneck", (0, 0.1, 0.01)),
        ("head", "upperneck", (0, 0.08, 0.0)),
    ]
    for s, x in (("l", 1.0), ("r", -1.0)):
        spec += [
            (f"{s}clavicle", "thorax", (0, 0, 0)),
            (f"{s}humerus", f"{s}clavicle", (0.17 * x, 0.05, -0.01)),
            (f"{s}radius", f"{s}humerus", (0.28 * x, 0, 0)),
            (f"{s}wrist", f"{s}radius", (0.25 * x, 0, 0)),
            (f"{s}hand", f"{s}wrist", (0, 0, 0)),
            (f"{s}fingers", f"{s}hand", (0.09 * x, 0, 0.01)),
            (f"{s}thumb", f"{s}hand", (0.03 * x, -0.01, 0.04)),
            (f"{s}hipjoint", "root", (0, 0, 0)),
            (f"{s}femur", f"{s}hipjoint", (0.09 * x, -0.07, 0.02)),
            (f"{s}tibia", f"{s}femur", (0.0, -0.42, 0)),
            (f"{s}foot", f"{s}tibia", (0.0, -0.41, -0.02)),
            (f"{s}toes", f"{s}foot", (0.0, -0.05, 0.12)),
        ]
    ends = {"head": (0, 0.15, 0.02), "lfingers": (0.06, 0, 0), "rfingers": (-0.06, 0, 0),
            "lthumb": (0.02, 0, 0.03), "rthumb": (-0.02, 0, 0.03),
            "ltoes": (0, 0, 0.05), "rtoes": (0, 0, 0.05)}
    return _build("asf_style", spec, ends)


def daz_hand() -> Skeleton:
    """A Daz/Poser-style forearm and hand: thumb first, then index, middle, ring, pinky
    (the hand's first child is the thumb, 50 degrees off the hand's line)."""
    spec = [("lForeArm", None, (0, 1.4, 0)), ("lHand", "lForeArm", (0.26, 0, 0))]
    fingers = {"lThumb1": (0.025, -0.01, 0.03), "lIndex1": (0.085, 0.0, 0.025),
               "lMid1": (0.09, 0.0, 0.004), "lRing1": (0.085, 0.0, -0.015),
               "lPinky1": (0.075, 0.0, -0.032)}
    ends = {}
    for f, off in fingers.items():
        spec.append((f, "lHand", off))
        spec.append((f[:-1] + "2", f, tuple(0.4 * np.array(off))))
        ends[f[:-1] + "2"] = tuple(0.3 * np.array(off))
    return _build("daz_hand", spec, ends)


def _build(name: str, spec, ends) -> Skeleton:
    from nodes.anim import Joint
    from nodes.anim.skeleton import limb_tips

    names = [s[0] for s in spec]
    parents = [names.index(p) if p else -1 for _, p, _ in spec]
    offsets = np.array([o for _, _, o in spec], float)
    tips = limb_tips(np.array(parents), offsets)
    joints = tuple(Joint(n, parents[i], tuple(offsets[i]), tip=tips[i],
                         end_site=ends.get(n)) for i, n in enumerate(names))
    return Skeleton(name, joints)


def random_quats(skeleton: Skeleton, K: int, seed: int, deg: float = 60.0) -> np.ndarray:
    """(K, J, 4) random rotations on every joint (zero-length ones too), up to `deg`."""
    rng = np.random.default_rng(seed)
    rv = rng.normal(size=(K, len(skeleton), 3))
    rv *= np.deg2rad(deg) * rng.uniform(0, 1, (K, len(skeleton), 1)) / \
        np.linalg.norm(rv, axis=-1, keepdims=True)
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(K, len(skeleton), 4)


def noiseless_segments(skeleton: Skeleton, roots: np.ndarray, quats: np.ndarray,
                       links: list[str] | None = None) -> list[Segments3D]:
    """Metric 3D segments (joint -> tip) of every traced link, exactly as posed."""
    pos, tips = forward_kinematics(skeleton, roots, quats, with_tips=True)
    links = skeleton.links if links is None else links
    out = []
    for k in range(len(roots)):
        segs = {n: np.array([pos[k, skeleton.index(n)], tips[k, skeleton.index(n)]])
                for n in links}
        out.append(Segments3D(k, "m", segs, {n: 0.0 for n in segs}, {n: 0.0 for n in segs},
                              {}, root=pos[k, 0].copy()))
    return out


def link_direction_errors(skeleton: Skeleton, poses: list[Pose], roots: np.ndarray,
                          quats: np.ndarray) -> np.ndarray:
    """(K, L) degrees between solved and true world link directions."""
    K = len(poses)
    sq = np.array([p.quats for p in poses])
    sr = np.array([p.root for p in poses])
    ja, ta = forward_kinematics(skeleton, sr, sq, with_tips=True)
    jb, tb = forward_kinematics(skeleton, roots, quats, with_tips=True)
    idx = skeleton.link_indices
    a, b = (ta - ja)[:, idx], (tb - jb)[:, idx]
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    assert a.shape[0] == K
    return np.rad2deg(np.arctan2(cross, np.einsum("kli,kli->kl", a, b)))
