"""Feet on the floor — node `editing.floor_contact`: no foot through the floor, the stance
foot on it.

A foot's sole is the bottom of the default mannequin's foot (`nodes.anim.mannequin`:
capsules from the heel to the toe tips whose bottom is that line when the foot is flat,
and the leg's capsule round the ankle), lowered by `sole` for a thicker mesh. Capsules
give the lowest point exactly, so the check holds for the BVH's joints and for the glTF's
mesh alike. The lowest point of all feet is the figure's contact height h(f) at frame f.

The fix moves the root vertically, per frame: where h is within `contact_tol` of the
floor or below it, the lowest foot is put exactly on the floor (a stance foot neither
sinks nor floats); from `contact_tol` to twice that the shift fades to zero, so a foot
lifting off leaves the floor smoothly; higher (a jump, a flight phase) it is left alone.
Every other joint keeps its rotation, so the figure's shape and its horizontal path are
the clip's. What it did (largest depth before and after, largest shift) is reported and a
shift larger than `warn_shift` is a warning: it usually means a bad solve or a wrong floor.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim import Clip, forward_kinematics, world_rotations
from nodes.anim.mannequin import ankle_capsules, guess_feet, lowest_point


def sole_heights(clip: Clip, feet: Sequence[str], sole: float = 0.0) -> np.ndarray:
    """(F, n_feet) lowest point of each foot's mannequin capsules (and the leg's at the
    ankle) per frame, metres, less `sole`."""
    sk = clip.skeleton
    caps = [ankle_capsules(sk, [name]) for name in feet]
    # only the capsules' joints (and their ancestors) are placed: the same bits for them
    used = sorted({c.joint for cs in caps for c in cs})
    quats = clip.quats_of(used)
    world = world_rotations(sk, quats, used)
    pos = forward_kinematics(sk, clip.root, quats, world=world, only=used)
    out = np.empty((clip.n_frames, len(feet)))
    for n, cs in enumerate(caps):
        out[:, n] = lowest_point(cs, pos, world) - sole
    return out


def ground_shift(lowest: np.ndarray, floor: float, contact_tol: float) -> np.ndarray:
    """(F,) vertical root shift putting the lowest foot on the floor near contact."""
    gap = np.asarray(lowest, float) - floor
    tol = max(float(contact_tol), 1e-6)
    fade = -tol * np.clip((2 * tol - gap) / tol, 0.0, 1.0)
    return np.where(gap < tol, -gap, fade)


def ground_clip(clip: Clip, feet: Sequence[str], floor: float = 0.0,
                contact_tol: float = 0.01, sole: float = 0.0) -> tuple[Clip, dict[str, Any]]:
    """The clip with its feet on the floor (see the module doc) and what was done."""
    h = sole_heights(clip, feet, sole)
    lowest = h.min(axis=1)
    shift = ground_shift(lowest, floor, contact_tol)
    root = clip.root.copy()
    root[:, 1] += shift
    out = clip.replace(root=root)
    after = lowest + shift
    depth_before = float(max(0.0, floor - lowest.min()))
    depth_after = float(max(0.0, floor - after.min()))
    report = {"feet": list(feet), "floor": floor,
              "max_depth_before_mm": round(1000 * depth_before, 3),
              "max_depth_after_mm": round(1000 * depth_after, 3),
              "frames_below_before": int((lowest < floor - 1e-4).sum()),
              "max_shift_mm": round(1000 * float(np.abs(shift).max()), 3) if len(shift) else 0,
              "frames_in_contact": int((lowest - floor < contact_tol).sum())}
    return out, report


# --- node ------------------------------------------------------------------

def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    clip = inputs["clip"]
    sk = clip.skeleton
    feet = [f.strip() for f in params["feet"].split(",") if f.strip()] or guess_feet(sk)
    missing = [f for f in feet if f not in sk]
    if missing:
        raise NodeError(f"skeleton {sk.name!r} has no foot joint(s) {', '.join(missing)}")
    out, report = ground_clip(clip, feet, float(params["floor"]), float(params["contact_tol"]),
                              float(params["sole"]))
    if report["max_shift_mm"] > 1000 * float(params["warn_shift"]):
        ctx.warn(f"the figure was moved up to {report['max_shift_mm'] / 10:.1f} cm to keep "
                 f"its feet on the floor ({', '.join(feet)}): check the solve or the floor")
    if report["max_depth_after_mm"] > 2.0:
        ctx.warn(f"a foot is still {report['max_depth_after_mm']:.1f} mm below the floor")
    return {"clip": out if params["fix"] else clip, "report": report}


FLOOR_CONTACT = NodeType(
    name="editing.floor_contact", category="editing",
    doc="Feet on the floor: the lowest sole point (heel, toes) put on the floor wherever "
        "a foot is down or below it, by moving the root vertically (fading out as the "
        "foot lifts); reports the deepest penetration before and after.",
    inputs=(Input("clip", "clip"),),
    outputs=(Output("clip", "clip"), Output("report", "report")),
    params=(
        Param("floor", "float", 0.0, doc="floor height, metres"),
        Param("contact_tol", "float", 0.01, min=0.0, max=0.2,
              doc="a foot this close to the floor is down and is put on it, metres"),
        Param("sole", "float", 0.0, min=0.0, max=0.2,
              doc="mesh thickness below the sole points, metres (mannequin: 0)"),
        Param("feet", "str", "", doc="foot joints, comma-separated; empty = by name"),
        Param("fix", "bool", True, doc="off: only measure and report"),
        Param("warn_shift", "float", 0.05, min=0.0, max=10.0,
              doc="warn when the root is moved more than this, metres"),
    ),
    compute=_compute, bypass={"clip": "clip"},
)


NODE_TYPES = [FLOOR_CONTACT]
