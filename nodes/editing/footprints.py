"""Footprints (thesis §4.4): where the feet touch the floor, and where they go through it.

Contact is looked for at every frame of the clip (keyframes are tagged) and, to catch
interpolation that pushes a foot through the floor between frames, at finer time steps
of the clip's channels interpolated by cubic splines. A footprint is one run of frames a
foot stays on the floor: where it was put down, its heading (from the path's tangent
when a path is given, else the foot's own toe direction) and left/right. The optional
fix locks planted feet by moving the root over the floor: each planted foot keeps the
spot it landed on. While two feet are down a translation alone cannot hold them if the
motion turns them apart (a tight curve), so the root is also yawed there by the rigid
turn that keeps them still, blended by a spline through single support; the remaining
translation is weighted toward the foot further from its lift-off or touch-down, so it
passes smoothly from one foot to the next.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim import (
    Clip,
    euler_to_quats,
    forward_kinematics,
    unwrap_degrees,
    world_rotations,
)
from nodes.anim.contacts import contact_runs
from nodes.anim.footprints import Footprint, Footprints, Penetration
from nodes.anim.trace import frame_numbers
from nodes.anim.velocity import DEFAULT_FEET, foot_contact, foot_indices

CONTACTS = ("height", "motion")


def side_of(name: str) -> str:
    low = name.lower()
    return "left" if low.startswith("left") else "right" if low.startswith("right") else ""


def _contacts(clip: Clip, fi: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankles (F, nf, 3), contact heights (F, nf) and toe tips (F, nf, 3) per frame."""
    pos, tips = forward_kinematics(clip.skeleton, clip.root, clip.quats, with_tips=True)
    ankles, h = foot_contact(clip.skeleton, pos, tips, fi)
    return ankles, h, tips[:, fi]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def fine_contact_heights(clip: Clip, fi: list[int], substeps: int) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """(fractional frames (S,), contact heights (S, nf)) at `substeps` per frame interval,
    the channels and root interpolated by cubic splines through the frames."""
    f = np.arange(clip.n_frames, dtype=np.float64)
    t = np.linspace(0.0, f[-1], (clip.n_frames - 1) * substeps + 1)
    if clip.n_frames < 3:
        return f, _contacts(clip, fi)[1]
    ch = CubicSpline(f, clip.channels, axis=0)(t)
    root = CubicSpline(f, clip.root, axis=0)(t)
    quats = euler_to_quats(clip.skeleton, ch)
    pos, tips = forward_kinematics(clip.skeleton, root, quats, with_tips=True)
    return t, foot_contact(clip.skeleton, pos, tips, fi)[1]


def find_penetrations(clip: Clip, feet: Sequence[str], fi: list[int], floor: float,
                      tol: float, substeps: int) -> list[Penetration]:
    t, h = fine_contact_heights(clip, fi, max(1, substeps))
    out = []
    for n, name in enumerate(feet):
        below = h[:, n] < floor - tol
        for a, b in _runs(below):
            k = a + int(np.argmin(h[a:b + 1, n]))
            on_frame = bool(np.any(np.abs(t[a:b + 1] - np.round(t[a:b + 1])) < 1e-9))
            out.append(Penetration(name, float(t[k]), float(t[k] / clip.fps),
                                   float(floor - h[k, n]), not on_frame))
    return sorted(out, key=lambda p: p.frame)


def _nearest_tangent_heading(path: Any, xz: np.ndarray) -> float:
    u = np.linspace(0.0, 1.0, 2048)
    q = path.evaluate(u)
    j = int(np.argmin(np.linalg.norm(q - xz, axis=1)))
    d = path.evaluate(u[j], derivative=1)
    return float(np.degrees(np.arctan2(d[0], d[1])))


def find_footprints(clip: Clip, *, feet: Sequence[str] = DEFAULT_FEET, floor: float = 0.0,
                    contact_tol: float = 0.005, penetration_tol: float = 0.001,
                    substeps: int = 4, keyframes: Sequence[int] | None = None,
                    path: Any = None, contact: str = "height") -> Footprints:
    """Footprints and penetration events of a clip; see the module docstring.

    `contact` "height": a foot within `contact_tol` of the floor is down (animation);
    "motion": heel strike to toe-off from how the foot moves (captured motion, whose feet
    never sit at one height; `nodes.anim.contacts`)."""
    if contact not in CONTACTS:
        raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
    fi = foot_indices(clip.skeleton, tuple(feet))
    ankles, h, toes = _contacts(clip, fi)
    keys = set(range(clip.n_frames)) if not keyframes else {int(k) for k in keyframes}
    prints = []
    moving = contact_runs(clip, feet) if contact == "motion" else None
    for n, name in enumerate(feet):
        runs = moving[name] if moving is not None else _runs(h[:, n] < floor + contact_tol)
        for a, b in runs:
            xz = ankles[a, n, [0, 2]]
            if path is not None:
                heading = _nearest_tangent_heading(path, xz)
            else:
                d = toes[a, n] - ankles[a, n]
                heading = float(np.degrees(np.arctan2(d[0], d[2])))
            prints.append(Footprint(name, side_of(name), int(a), int(b),
                                    (float(xz[0]), float(xz[1])), heading,
                                    any(k in keys for k in range(a, b + 1))))
    prints.sort(key=lambda p: (p.start, p.end, p.foot))  # put down first, lifted first
    pens = find_penetrations(clip, feet, fi, floor, penetration_tol, substeps)
    return Footprints(tuple(prints), tuple(pens), clip.fps, floor)


def planted_mask(prints: Footprints, feet: Sequence[str], n_frames: int) -> np.ndarray:
    """(F, nf) True where a foot is inside one of its footprints' runs."""
    down = np.zeros((n_frames, len(feet)), dtype=bool)
    for n, name in enumerate(feet):
        for p in prints.of(name):
            down[p.start:p.end + 1, n] = True
    return down


def planar_turn(a: np.ndarray, b: np.ndarray) -> float:
    """Yaw (radians about +Y) of the best rigid fit taking points a onto b, both (k, 2) [x, z].

    The 2D Kabsch solution in closed form, written by hand because scipy's align_vectors
    is 3D and leaves the turn undetermined for two points (their centred vectors are
    collinear)."""
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    # yaw measured as atan2(x, z): sin from (a_z b_x - a_x b_z), cos from the dot product
    return float(np.arctan2(np.sum(a[:, 1] * b[:, 0] - a[:, 0] * b[:, 1]), np.sum(a * b)))


def support_yaw(ankles: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Root yaw correction (F,) radians that holds every planted foot while two or more
    are down; ankles (F, nf, 2) [x, z], down (F, nf).

    In multiple support the planted feet can only all stay put if the body stops turning
    relative to them, so the correction undoes, frame by frame, the rigid turn of the
    feet that stay planted; it is centred on zero over each double-support interval (the
    body faces its own heading midway). In single support one foot is held by a root
    translation whatever the yaw, so there the correction is free: a cubic spline
    through the double-support values blends it smoothly (C2) from one interval to the
    next."""
    F = len(down)
    multi = down.sum(axis=1) >= 2
    yaw = np.zeros(F)
    for a, b in _runs(multi):
        turn = np.zeros(b - a + 1)
        for f in range(a + 1, b + 1):
            both = down[f - 1] & down[f]
            if both.sum() >= 2:
                turn[f - a] = planar_turn(ankles[f - 1, both], ankles[f, both])
        held = -np.cumsum(turn)
        yaw[a:b + 1] = held - held.mean()
    known = np.flatnonzero(multi)
    if known.size < 2:
        return yaw
    inside = np.arange(known[0], known[-1] + 1)
    yaw[inside] = CubicSpline(known, yaw[known])(inside)
    yaw[:known[0]], yaw[known[-1] + 1:] = yaw[known[0]], yaw[known[-1]]  # hold at the ends
    return yaw


def _turn_about_root(points: np.ndarray, root: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Points (F, n, 3) turned by yaw (F,) radians about the vertical through root (F, 3)."""
    turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    rel = points - root[:, None, :]
    out = np.stack([turn.apply(rel[:, k]) for k in range(rel.shape[1])], axis=1)
    return out + root[:, None, :]


def _turn_in_world(clip: Clip, quats: np.ndarray, j: int, yaw: np.ndarray) -> np.ndarray:
    """Channels of `clip` with joint j's local rotation (from quats (F, J, 4)) turned by
    yaw (F,) radians about the world vertical through the joint, on the same 360° branch
    as the clip's channels."""
    turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0]))
    local = Rotation.from_quat(quats[:, j])
    parent = clip.skeleton.parents[j]
    if parent < 0:
        new = turn * local
    else:
        up = Rotation.from_quat(world_rotations(clip.skeleton, quats)[:, parent])
        new = up.inv() * turn * up * local  # the world turn expressed in the parent's frame
    ch = unwrap_degrees(new.as_euler(clip.skeleton.joints[j].order, degrees=True))
    ch -= 360.0 * np.round((ch[0] - clip.channels[0, j]) / 360.0)
    channels = clip.channels.copy()
    channels[:, j] = ch
    return channels


def stance_twist(heading: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Turn (F,) radians about the vertical that keeps a foot on the heading it landed with
    through each stance; heading (F,) is its toe's unwrapped yaw, down (F,) its stance.

    Between stances a monotone cubic (PCHIP: no overshoot, so the swinging foot does not
    flick past) carries the turn back to zero by the next touch-down."""
    twist = np.zeros(len(down))
    for a, b in _runs(down):
        twist[a:b + 1] = heading[a] - heading[a:b + 1]
    known = np.flatnonzero(down)
    if known.size < 2:
        return twist
    inside = np.arange(known[0], known[-1] + 1)
    twist[inside] = PchipInterpolator(known, twist[known])(inside)
    twist[known[-1] + 1:] = twist[known[-1]]
    return twist


def _toe_headings(clip: Clip, fi: list[int]) -> np.ndarray:
    """(F, nf) unwrapped yaw (radians, 0 = +Z) of each foot's ankle-to-toe direction."""
    ankles, _, toes = _contacts(clip, fi)
    d = toes - ankles
    return np.unwrap(np.arctan2(d[..., 0], d[..., 2]), axis=0)


def _lock_translation(ankles: np.ndarray, prints: Footprints,
                      feet: Sequence[str]) -> np.ndarray:
    """Root shift (F, 2) [x, z] that keeps each planted foot (ankles (F, nf, 2)) where it
    landed; while several are down it is weighted toward the foot further from its
    lift-off or touch-down, and frames with no foot down blend between neighbours."""
    F = len(ankles)
    runs = {name: [(p.start, p.end) for p in prints.of(name)] for name in feet}
    corr = np.zeros((F, 2))
    known = np.zeros(F, dtype=bool)
    anchor: dict[str, np.ndarray] = {}
    for f in range(F):
        down = [(n, name, run) for n, name in enumerate(feet)
                for run in runs[name] if run[0] <= f <= run[1]]
        num, den = np.zeros(2), 0.0
        for n, name, run in down:  # feet already planted set this frame's correction
            if f > run[0]:
                w = float(min(f - run[0], run[1] - f) + 1)  # fades in and out at the ends
                num += w * (anchor[name] - ankles[f, n])
                den += w
        here = num / den if den > 0 else (corr[f - 1] if f > 0 and known[f - 1] else
                                           np.zeros(2))
        for n, name, run in down:  # a foot touching down lands where that puts it
            if f == run[0]:
                anchor[name] = ankles[f, n] + here
        if down:
            corr[f], known[f] = here, True
    if known.any():
        idx = np.flatnonzero(known)
        for c in range(2):
            corr[:, c] = np.interp(np.arange(F), idx, corr[idx, c])
    return corr


def lock_feet(clip: Clip, prints: Footprints, feet: Sequence[str] = DEFAULT_FEET,
              turn: bool = True, hold_heading: bool = True) -> Clip:
    """Move the root over the floor so each planted foot stays where it landed.

    `turn`: also yaw the root during multiple support (see support_yaw), so feet that
    the motion turns apart while both are down (a tight curve) are held too; without it
    only a translation is used, which can hold one foot but not two turning apart.
    `hold_heading`: twist each planted foot at its ankle against the body's turn, so it
    keeps the heading it landed with and its toes do not pivot (see stance_twist)."""
    fi = foot_indices(clip.skeleton, tuple(feet))
    down = planted_mask(prints, feet, clip.n_frames)
    ankles = _contacts(clip, fi)[0]
    if turn:
        yaw = support_yaw(ankles[:, :, [0, 2]], down)
        if np.any(yaw != 0.0):
            ankles = _turn_about_root(ankles, clip.root, yaw)
            clip = clip.replace(channels=_turn_in_world(clip, clip.quats, 0, yaw))
    if hold_heading:
        heading = _toe_headings(clip, fi)
        for n, j in enumerate(fi):  # a turn at the ankle leaves the ankle where it is
            twist = stance_twist(heading[:, n], down[:, n])
            if np.any(twist != 0.0):
                clip = clip.replace(channels=_turn_in_world(clip, clip.quats, j, twist))
    corr = _lock_translation(ankles[:, :, [0, 2]], prints, feet)
    root = clip.root.copy()
    root[:, 0] += corr[:, 0]
    root[:, 2] += corr[:, 1]
    return clip.replace(root=root)


def plant_drift(clip: Clip, prints: Footprints, feet: Sequence[str] = DEFAULT_FEET,
                at: str = "ankle") -> float:
    """Largest distance (m) a planted foot's ankle (or, at="toe", its toe tip) moves over
    the floor from where it landed."""
    if at not in ("ankle", "toe"):
        raise ValueError(f"at must be 'ankle' or 'toe', got {at!r}")
    fi = foot_indices(clip.skeleton, tuple(feet))
    ankles, _, toes = _contacts(clip, fi)
    points = (ankles if at == "ankle" else toes)[:, :, [0, 2]]
    worst = 0.0
    for n, name in enumerate(feet):
        for p in prints.of(name):
            seg = points[p.start:p.end + 1, n]
            worst = max(worst, float(np.linalg.norm(seg - seg[0], axis=1).max()))
    return worst


def _keyframes(params: dict, n_frames: int) -> list[int] | None:
    keys = params["keyframes"]
    if keys:
        try:
            return frame_numbers(keys, "keyframes")
        except ValueError as exc:
            raise NodeError(str(exc)) from None
    step = int(params["key_step"])
    return list(range(0, n_frames, step)) if step > 0 else None


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    clip, path = inputs["clip"], inputs.get("path")
    feet = tuple(f.strip() for f in params["feet"].split(",") if f.strip()) or DEFAULT_FEET
    try:
        prints = find_footprints(
            clip, feet=feet, floor=float(params["floor"]),
            contact_tol=float(params["contact_tol"]),
            penetration_tol=float(params["penetration_tol"]), substeps=int(params["substeps"]),
            keyframes=_keyframes(params, clip.n_frames), path=path,
            contact=params["contact"])
        out = clip
        drift_before = plant_drift(clip, prints, feet)
        toe_before = plant_drift(clip, prints, feet, at="toe")
        if params["fix"]:
            out = lock_feet(clip, prints, feet)  # root shift + yaw, feet hold their heading
            prints = find_footprints(out, feet=feet, floor=float(params["floor"]),
                                     contact_tol=float(params["contact_tol"]),
                                     penetration_tol=float(params["penetration_tol"]),
                                     substeps=int(params["substeps"]),
                                     keyframes=_keyframes(params, clip.n_frames), path=path,
                                     contact=params["contact"])
    except ValueError as e:
        raise NodeError(str(e)) from None
    files: list[str] = []
    if params["png"]:
        with ctx.outputs(params["overwrite"]) as written:
            target = written.path(params["png"], ".png", (".png",))
            from .footprint_plots import plot_footprints  # matplotlib only when asked

            plot_footprints(prints, written.temp(target), path, out)
        files = written.files
    if prints.penetrations:
        ctx.warn(f"{len(prints.penetrations)} floor penetration(s), first at "
                 f"{prints.penetrations[0].time:.3f} s")
    report = {"footprints": len(prints.prints), "penetrations": len(prints.penetrations),
              "max_slide_before": drift_before, "max_slide_after": plant_drift(out, prints, feet),
              "max_toe_slide_before": toe_before,
              "max_toe_slide_after": plant_drift(out, prints, feet, at="toe"),
              "events": [p.__dict__ for p in prints.penetrations]}
    return {"footprints": prints, "clip": out, "files": files, "report": report}


FOOTPRINTS = NodeType(
    name="editing.footprints",
    category="editing",
    doc="Find where the feet touch the floor (at keyframes and finer time steps, catching "
        "interpolation through the floor), place footprints along the path, optionally "
        "lock planted feet, and draw a top-down PNG (thesis §4.4).",
    inputs=(Input("clip", "clip"),
            Input("path", "path", optional=True, doc="orients the footprints by its tangent")),
    outputs=(Output("footprints", "footprints"),
             Output("clip", "clip", doc="the clip, with planted feet locked when fix is on"),
             Output("files", "files", doc="the PNG written, if any"),
             Output("report", "report")),
    params=(
        Param("floor", "float", 0.0, doc="floor height, metres"),
        Param("contact_tol", "float", 0.005, min=0.0, max=0.2,
              doc="a foot within this height of the floor is planted"),
        Param("penetration_tol", "float", 0.001, min=0.0, max=0.2,
              doc="deeper than this below the floor is a penetration"),
        Param("substeps", "int", 4, min=1, max=64, doc="finer time steps per frame"),
        Param("keyframes", "json", [], doc="keyframe numbers (empty: key_step)"),
        Param("key_step", "int", 0, min=0, doc="every n-th frame is a keyframe (0 = all)"),
        Param("feet", "str", "LeftFoot,RightFoot", doc="foot joints, comma-separated"),
        Param("fix", "bool", False, doc="lock planted feet by moving the root"),
        Param("contact", "choice", "height", choices=CONTACTS,
              doc="height: a foot near the floor is down (animation); motion: heel strike "
                  "to toe-off from the foot's speed (captured motion)"),
        Param("png", "str", "", widget="file", suffixes=(".png",),
              doc="file name of a top-down plot in the output folder"),
        Param("overwrite", "bool", False,
              doc="replace a PNG that rotograph did not write (or that was edited)"),
    ),
    compute=_compute, writes_files=lambda p: bool(p["png"]),
    bypass={"clip": "clip"},
)

NODE_TYPES = [FOOTPRINTS]
