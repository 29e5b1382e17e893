"""Which detected landmarks mark each link of a skeleton (joint end, tip end).

A link's segment runs from its joint to its tip (see nodes.anim.trace). Each end is given as
a *point spec*: a BlazePose landmark name, a list of names (their mean, e.g. the hand's end
between index and pinky knuckles), or a torso point `{"torso": t}`: the point a fraction t
of the way from the hips' midpoint to the shoulders' midpoint (t > 1 runs past the
shoulders). No landmark marks the spine, so humanoid17's Hips / Spine / Chest / Neck ends
are such torso points, placed where the figure's own rest proportions put its joints; they
are suggestions from geometry, and carry the lower confidence of the four landmarks.

For an imported skeleton the limbs are mapped from joint names (CMU's LeftArm / LeftForeArm,
DAZ's lShldr / lForeArm, Mixamo's LeftUpLeg, Blender's upperarm.L ...), and the spine and
neck from the rig's own rest geometry (`torso_map`): each joint on the chain from the root
up to the shoulders' common parent is the torso point at its rest height between the hips
and the shoulders, each joint above it up to the head joint a neck point `{"neck": s}`, a
fraction s of the way from the shoulders' midpoint to the ears' midpoint (the head joint
itself). Links whose ends cannot be placed stay untraced and are listed in the report. A
`map` param overrides or adds links: {"LeftArm": ["left_shoulder", "left_elbow"], ...}.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from nodes.anim.joint_names import side_and_base
from nodes.anim.skeleton import Skeleton

from .pose_detector import INDEX

# humanoid17: link -> (joint end, tip end). Torso fractions from the rest pose: hips'
# midpoint sits 0.04 m below Hips, shoulders 0.48 m above it, Neck 0.51 m.
HUMANOID17_MAP: dict[str, tuple[Any, Any]] = {
    "Hips": ({"torso": 0.04 / 0.48}, {"torso": 0.14 / 0.48}),
    "Spine": ({"torso": 0.14 / 0.48}, {"torso": 0.29 / 0.48}),
    "Chest": ({"torso": 0.29 / 0.48}, {"torso": 0.51 / 0.48}),
    "Neck": ({"torso": 0.51 / 0.48}, ["left_ear", "right_ear"]),
    "LeftArm": ("left_shoulder", "left_elbow"),
    "LeftForeArm": ("left_elbow", "left_wrist"),
    "LeftHand": ("left_wrist", ["left_index", "left_pinky"]),
    "RightArm": ("right_shoulder", "right_elbow"),
    "RightForeArm": ("right_elbow", "right_wrist"),
    "RightHand": ("right_wrist", ["right_index", "right_pinky"]),
    "LeftUpLeg": ("left_hip", "left_knee"),
    "LeftLeg": ("left_knee", "left_ankle"),
    "LeftFoot": ("left_ankle", "left_foot_index"),
    "RightUpLeg": ("right_hip", "right_knee"),
    "RightLeg": ("right_knee", "right_ankle"),
    "RightFoot": ("right_ankle", "right_foot_index"),
}
# Head (ears -> crown) has no landmark at its tip: left untraced rather than guessed.

# Joint-name patterns -> the landmark at that joint (side-free; "{s}" is left/right).
# Checked in order: the first pattern found in the lower-cased, side-stripped name wins.
_NAME_PATTERNS: list[tuple[str, str]] = [
    (r"forearm|lowerarm|elbow|lower_arm", "{s}_elbow"),
    (r"shldr|shoulder|upperarm|upper_arm|^arm$", "{s}_shoulder"),
    (r"hand|wrist", "{s}_wrist"),
    (r"upleg|thigh|upperleg|upper_leg|^hip$|femur", "{s}_hip"),
    (r"shin|calf|knee|lowerleg|lower_leg|^leg$|tibia", "{s}_knee"),
    (r"foot|ankle", "{s}_ankle"),
    (r"toe", "{s}_foot_index"),
]
_END_OF = {"{s}_wrist": ["{s}_index", "{s}_pinky"], "{s}_ankle": "{s}_foot_index"}
# A finger joint names its hand in Mixamo's rigs (LeftHandIndex1, LeftHandThumb2, CMU's
# LeftHandIndex1 too): it is no wrist. No landmark marks a finger's joints.
_FINGER = re.compile(r"index|middle|ring|pinky|little|thumb|finger|digit|carpal")


def landmark_for_joint(name: str) -> str | None:
    """The landmark at a joint named `name`, or None (spine, neck, fingers, ...)."""
    side, base = side_and_base(name)
    if side is None or _FINGER.search(base):
        return None
    for pat, lm in _NAME_PATTERNS:
        if re.search(pat, base):
            return lm.format(s=side)
    return None


def _end_site_point(joint_lm: str) -> Any:
    side = joint_lm.split("_")[0]
    for key, end in _END_OF.items():
        if key.format(s=side) == joint_lm:
            return [e.format(s=side) for e in end] if isinstance(end, list) \
                else end.format(s=side)
    return None


MIN_TORSO_LINK = 0.05  # a spine link shorter than this fraction of the torso is not traced


def _limb_map(skeleton: Skeleton) -> dict[str, tuple[Any, Any]]:
    out = {}
    for link in skeleton.links:
        i = skeleton.index(link)
        a = landmark_for_joint(link)
        tip = skeleton.tip_index(i)
        b = landmark_for_joint(skeleton.joints[tip].name) if tip is not None else None
        if a and b in (None, a):  # a hand's finger base, an end site: the limb's end point
            b = _end_site_point(a)
        if a and b and a != b:
            out[link] = (a, b)
    return out


def _joint_of(limbs: Mapping[str, tuple[Any, Any]], skeleton: Skeleton, landmark: str
              ) -> int | None:
    found = [skeleton.index(k) for k, (a, _) in limbs.items() if a == landmark]
    return found[0] if len(found) == 1 else None


def torso_map(skeleton: Skeleton, limbs: Mapping[str, tuple[Any, Any]]
              ) -> dict[str, tuple[Any, Any]]:
    """Spine and neck links of an imported skeleton as torso and neck points, placed by
    the rig's rest pose between its hip, shoulder and head joints (see the module doc);
    empty when the limbs do not name both hips and both shoulders."""
    ends = [_joint_of(limbs, skeleton, f"{s}_{j}") for j in ("hip", "shoulder")
            for s in ("left", "right")]
    if any(e is None for e in ends):
        return {}
    rest = skeleton.rest_positions
    hip_l, hip_r, sh_l, sh_r = ends
    h, sh = (rest[hip_l] + rest[hip_r]) / 2, (rest[sh_l] + rest[sh_r]) / 2
    axis = sh - h
    if float(axis @ axis) < 1e-12:
        return {}
    up_l, up_r = skeleton.path_to_root(sh_l), skeleton.path_to_root(sh_r)
    top = next(j for j in up_l if j in up_r)  # the shoulders' common parent
    spine = skeleton.path_to_root(top)
    heads = [j for j in range(len(skeleton)) if re.search(r"head", skeleton.names[j].lower())
             and side_and_base(skeleton.names[j])[0] is None
             and top in skeleton.path_to_root(j)[1:]]
    if not heads:  # no joint named head (Rigify's is spine.006): the top of the spine
        heads = _spine_top(skeleton, top, axis)
    neck: list[int] = []
    if heads:
        head = min(heads, key=lambda j: len(skeleton.path_to_root(j)))
        neck = skeleton.path_to_root(head)
        neck = neck[:neck.index(top)]  # above the shoulders' parent, the head joint first
    ears = rest[neck[0]] if neck else None
    def torso(j: int) -> dict[str, float]:
        return {"torso": round(float((rest[j] - h) @ axis / (axis @ axis)), 4)}

    spec: dict[int, Any] = {j: torso(j) for j in spine}
    for j in neck:
        up = ears - sh
        s = float((rest[j] - sh) @ up / (up @ up)) if float(up @ up) > 1e-12 else 1.0
        if j == neck[0]:
            spec[j] = ["left_ear", "right_ear"]
        elif s > 0:
            spec[j] = {"neck": round(s, 4)}
        else:  # a neck joint below the shoulders' line: still on the torso
            spec[j] = torso(j)
    out = {}
    for link in skeleton.links:
        i = skeleton.index(link)
        tip = skeleton.tip_index(i)
        if link in limbs or i not in spec or tip not in spec:
            continue
        span = np.linalg.norm(rest[tip] - rest[i]) / np.sqrt(axis @ axis)
        if span >= MIN_TORSO_LINK:
            out[link] = (spec[i], spec[tip])
    return out


def _spine_top(skeleton: Skeleton, top: int, axis: np.ndarray) -> list[int]:
    """The last joint of the chain going on up from the shoulders' parent through
    joints of no side (each a link's tip, each higher than the last by 1% of the torso):
    the head of a rig that names its neck and head as more spine (Rigify's spine.004 ..
    spine.006). Empty when nothing goes on up."""
    rest, chain, j = skeleton.rest_positions, [], top
    while (t := skeleton.tip_index(j)) is not None and t not in chain \
            and side_and_base(skeleton.names[t])[0] is None \
            and float((rest[t] - rest[j]) @ axis) > 0.01 * float(axis @ axis):
        chain.append(t)
        j = t
    return chain[-1:]


def link_map(skeleton: Skeleton, override: Mapping[str, Any] | None = None
             ) -> tuple[dict[str, tuple[Any, Any]], dict[str, str]]:
    """(link -> (joint spec, tip spec), untraced link -> why) for a skeleton."""
    if skeleton.name == "humanoid17":
        out = {k: v for k, v in HUMANOID17_MAP.items() if k in skeleton.links}
    else:
        out = _limb_map(skeleton)
        out.update(torso_map(skeleton, out))
    for link, spec in (override or {}).items():
        if link not in skeleton.links:
            raise ValueError(f"map: {link!r} is not a traceable link of {skeleton.name!r} "
                             f"(links: {', '.join(skeleton.links)})")
        if spec is None:
            out.pop(link, None)
            continue
        if not (isinstance(spec, list | tuple) and len(spec) == 2):
            raise ValueError(f"map: {link!r} needs [joint end, tip end], got {spec!r}")
        for end in spec:
            check_spec(end, link)
        out[link] = (spec[0], spec[1])
    why = {}
    heads = _heads(skeleton, out)
    for link in skeleton.links:
        if link not in out:
            why[link] = ("no landmark marks its tip (left untraced)" if link in heads
                         else "no landmark matches its joint names (left untraced; "
                              "give it in the map param)")
    return out, why


def _heads(skeleton: Skeleton, links: Mapping[str, tuple[Any, Any]]) -> set[str]:
    """The links that start at the ears (the head: no landmark marks its crown)."""
    ears = ["left_ear", "right_ear"]
    out = set()
    for link, (_, tip) in links.items():
        t = skeleton.tip_index(skeleton.index(link))
        if tip == ears and t is not None and skeleton.names[t] in skeleton.links:
            out.add(skeleton.names[t])
    return out


def check_spec(spec: Any, link: str = "?") -> None:
    if isinstance(spec, Mapping):
        if not (len(spec) == 1 and set(spec) <= {"torso", "neck"}
                and all(isinstance(v, int | float) and not isinstance(v, bool)
                        and np.isfinite(v) for v in spec.values())):
            raise ValueError(f"map: {link!r}: a torso point is {{\"torso\": fraction}} "
                             f"and a neck point {{\"neck\": fraction}}, got {spec!r}")
        return
    names = [spec] if isinstance(spec, str) else list(spec)
    bad = [n for n in names if n not in INDEX]
    if bad or not names:
        raise ValueError(f"map: {link!r}: unknown landmark(s) {bad or spec!r}; BlazePose "
                         f"names: {', '.join(INDEX)}")


# torso: hips' midpoint (0) -> shoulders' midpoint (1); neck: shoulders' -> ears' midpoint
_SPANS = {"torso": (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")),
          "neck": (("left_shoulder", "right_shoulder"), ("left_ear", "right_ear"))}


def evaluate_spec(spec: Any, points: np.ndarray, conf: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Spec at (..., 33, 2) points / (..., 33) confidences -> (..., 2) pixels, (...) conf."""
    if isinstance(spec, Mapping):
        (kind, t), = spec.items()
        a, b = _SPANS[kind]
        ia, ib = [INDEX[n] for n in a], [INDEX[n] for n in b]
        pa, pb = points[..., ia, :].mean(axis=-2), points[..., ib, :].mean(axis=-2)
        return pa + float(t) * (pb - pa), conf[..., ia + ib].min(axis=-1)
    idx = [INDEX[spec]] if isinstance(spec, str) else [INDEX[n] for n in spec]
    return points[..., idx, :].mean(axis=-2), conf[..., idx].min(axis=-1)


def spec_landmarks(spec: Any) -> list[str]:
    if isinstance(spec, Mapping):
        a, b = _SPANS[next(iter(spec))]
        return [*a, *b]
    return [spec] if isinstance(spec, str) else list(spec)
