"""What a joint's name says: its words and its side (left / right), for any rig's naming.

Used where a rig from another tool is read by its names: the landmark map (which detected
point marks a joint) and the facing of an imported figure (its left joints on its left).
"""

from __future__ import annotations

import re

SIDES = {"left": "left", "l": "left", "right": "right", "r": "right"}


def name_tokens(name: str) -> list[str]:
    """A joint name's words: split at separators (`_ . - : |` and spaces, so namespaces
    such as Mixamo's `mixamorig:` fall away) and camel-case humps (LeftUpLeg, lShldr,
    LHipJoint)."""
    parts = re.split(r"[_.\-:| ]+", name)
    words = []
    for part in parts:
        words += re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+", part)
    return [w for w in words if w]


def side_and_base(name: str) -> tuple[str | None, str]:
    """("left" / "right" / None, the name's other words lower-cased and joined): the words
    after the side word (LeftUpLeg, Bip01 L UpperArm, J_Bip_L_UpperArm, mixamorig:LeftArm),
    or, when it ends the name, the words before it (upper_arm.L, thigh_r)."""
    words = name_tokens(name)
    for i, w in enumerate(words):
        side = SIDES.get(w.lower())
        if side is None:
            continue
        after, before = words[i + 1:], words[:i]
        rest = after if after else before
        if rest:
            return side, "".join(rest).lower()
    return None, name.lower()
