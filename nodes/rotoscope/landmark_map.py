"""Which detected landmarks mark each link of a skeleton (joint end, tip end).

A link's segment runs from its joint to its tip (see nodes.anim.trace). Each end is given as
a *point spec*: a BlazePose landmark name, a list of names (their mean, e.g. the hand's end
between index and pinky knuckles), or a torso point `{"torso": t}`: the point a fraction t
of the way from the hips' midpoint to the shoulders' midpoint (t > 1 runs past the
shoulders). No landmark marks the spine, so humanoid17's Hips / Spine / Chest / Neck ends
are such torso points, placed where the figure's own rest proportions put its joints; they
are suggestions from geometry, and carry the lower confidence of the four landmarks.

For an imported skeleton the map is built from joint names (CMU's LeftArm / LeftForeArm,
DAZ's lShldr / lForeArm, Mixamo's LeftUpLeg, Blender's upperarm.L ...); links whose ends
cannot be named stay untraced and are listed in the report. A `map` param overrides or adds
links: {"LeftArm": ["left_shoulder", "left_elbow"], ...}.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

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
def _side_and_base(name: str) -> tuple[str | None, str]:
    """("left" / "right" / None, the rest of the name lower-cased)."""
    low = name.lower()
    for side in ("left", "right"):
        if low.startswith(side):
            return side, low[len(side):].strip("_.- ")
        for sep in "_.-":
            for tag in (side, side[0]):
                if low.endswith(sep + tag):
                    return side, low[:-len(tag) - 1].strip("_.- ")
    m = re.match(r"^([lr])(?:[A-Z]|[_.\-])", name)  # lShldr, r_knee
    if m:
        return ("left" if m.group(1) == "l" else "right"), name[1:].lower().strip("_.- ")
    return None, low


def landmark_for_joint(name: str) -> str | None:
    """The landmark at a joint named `name`, or None (spine, neck, fingers, ...)."""
    side, base = _side_and_base(name)
    if side is None:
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


def link_map(skeleton: Skeleton, override: Mapping[str, Any] | None = None
             ) -> tuple[dict[str, tuple[Any, Any]], dict[str, str]]:
    """(link -> (joint spec, tip spec), untraced link -> why) for a skeleton."""
    if skeleton.name == "humanoid17":
        out = {k: v for k, v in HUMANOID17_MAP.items() if k in skeleton.links}
    else:
        out = {}
        for link in skeleton.links:
            i = skeleton.index(link)
            a = landmark_for_joint(link)
            tip = skeleton.tip_index(i)
            b = landmark_for_joint(skeleton.joints[tip].name) if tip is not None \
                else (_end_site_point(a) if a else None)
            if a and b and a != b:
                out[link] = (a, b)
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
    for link in skeleton.links:
        if link not in out:
            why[link] = ("no landmark marks its tip (left untraced)" if link == "Head"
                         and skeleton.name == "humanoid17"
                         else "no landmark matches its joint names (left untraced; "
                              "give it in the map param)")
    return out, why


def check_spec(spec: Any, link: str = "?") -> None:
    if isinstance(spec, Mapping):
        if set(spec) != {"torso"} or not isinstance(spec["torso"], int | float):
            raise ValueError(f"map: {link!r}: a torso point is {{\"torso\": fraction}}, "
                             f"got {spec!r}")
        return
    names = [spec] if isinstance(spec, str) else list(spec)
    bad = [n for n in names if n not in INDEX]
    if bad or not names:
        raise ValueError(f"map: {link!r}: unknown landmark(s) {bad or spec!r}; BlazePose "
                         f"names: {', '.join(INDEX)}")


def evaluate_spec(spec: Any, points: np.ndarray, conf: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Spec at (..., 33, 2) points / (..., 33) confidences -> (..., 2) pixels, (...) conf."""
    if isinstance(spec, Mapping):
        t = float(spec["torso"])
        hips = [INDEX["left_hip"], INDEX["right_hip"]]
        sh = [INDEX["left_shoulder"], INDEX["right_shoulder"]]
        h, s = points[..., hips, :].mean(axis=-2), points[..., sh, :].mean(axis=-2)
        return h + t * (s - h), conf[..., hips + sh].min(axis=-1)
    idx = [INDEX[spec]] if isinstance(spec, str) else [INDEX[n] for n in spec]
    return points[..., idx, :].mean(axis=-2), conf[..., idx].min(axis=-1)


def spec_landmarks(spec: Any) -> list[str]:
    if isinstance(spec, Mapping):
        return ["left_hip", "right_hip", "left_shoulder", "right_shoulder"]
    return [spec] if isinstance(spec, str) else list(spec)
