"""Which way the actor's face looks, from the detected ears and nose of every view.

No landmark marks the head's crown, so the head link stays untraced and follows the link
that ends at the ears (humanoid17's Neck, CMU's Neck1, Daz's neck). That link's twist is
what turns the head left and right, and the traced points, all on its axis, cannot show
it. The face can: its paired landmarks (ears, eyes, mouth corners), triangulated, give
a left-right direction (the sum of left-minus-right vectors: long pairs weigh most, the
detector's noise averages out over five pairs) whose horizontal normal is the face's
forward, on the nose's side. That world heading about +Y is handed to the
solve as the link's `heading` (the same channel as a hand-entered heading), for the
keyframes whose ears and nose at least two views see confidently; between such keyframes
(an ear hidden as the actor turns) the heading is interpolated, never left to snap back
to the link's default and jump by tens of degrees.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from nodes.anim.rig import CameraRig

from .detections import Detections
from .lr_swaps import filmed
from .pose_detector import INDEX
from .triangulate import triangulate_points

PAIRS = ("ear", "eye_outer", "eye", "eye_inner", "mouth")
MIN_PAIRS = 2  # the ears alone are too few: a pixel of noise turns them by degrees


def _side(part: str, side: str) -> str:
    return f"mouth_{side}" if part == "mouth" else f"{side}_{part}"


FACE = ("nose", *(_side(p, s) for p in PAIRS for s in ("left", "right")))
MIN_EAR_SPAN_M = 0.06  # a real head's ears are ~15 cm apart; under this it is a bad fit
MAX_EAR_TILT_DEG = 60.0  # ears this far from level (a head on its side): no heading
MAX_GAP_KEYS = 12  # a longer run without a face is left open (the actor turned away)


def face_heading(nose: np.ndarray, lefts: np.ndarray, rights: np.ndarray) -> float | None:
    """World heading of the face about +Y, degrees (0 = facing +Z, 90 = facing +X), from
    the nose and (N, 3) left / right landmarks of N pairs, or None when they are too close
    or too far from level to say."""
    lefts, rights = np.atleast_2d(lefts), np.atleast_2d(rights)
    across = (lefts - rights).sum(axis=0)  # towards the figure's left
    span = float(np.linalg.norm(across))
    if span < MIN_EAR_SPAN_M:
        return None
    if abs(across[1]) > np.sin(np.deg2rad(MAX_EAR_TILT_DEG)) * span:
        return None
    fwd = np.cross(across, [0.0, 1.0, 0.0])  # left x up = forward
    fwd[1] = 0.0
    if float(fwd @ (nose - (lefts.mean(axis=0) + rights.mean(axis=0)) / 2)) < 0:
        return None  # the nose behind the pairs: their labels are swapped somewhere
    return float(np.degrees(np.arctan2(fwd[0], fwd[2])))


def face_headings(dets: Detections, rig: CameraRig, frames: Iterable[int],
                  min_confidence: float) -> dict[int, float]:
    """Sync frame -> face heading (degrees) where two or more views see the nose and, of
    at least MIN_PAIRS pairs (the ears among them), both sides with `min_confidence`."""
    rig, views = filmed(rig, dets)
    idx = [INDEX[n] for n in FACE]
    out: dict[int, float] = {}
    for f in frames:
        px = np.full((len(views), len(idx), 2), np.nan)
        seen = np.zeros((len(views), len(idx)), bool)
        for vi, v in enumerate(views):
            got = dets.at(v, f)
            if got is not None:
                px[vi], seen[vi] = got[0][idx], got[1][idx] >= min_confidence
        pts, _, _, ok = triangulate_points(rig, px, seen)
        ok &= seen.sum(axis=0) >= 2
        pair = ok[1::2] & ok[2::2]  # both sides of each pair
        if not (ok[0] and pair[0] and pair.sum() >= MIN_PAIRS):
            continue
        h = face_heading(pts[0], pts[1::2][pair], pts[2::2][pair])
        if h is not None:
            out[int(f)] = round(h, 2)
    return out


def fill_gaps(frames: list[int], seen: dict[int, float], max_gap: int = MAX_GAP_KEYS
              ) -> dict[int, float]:
    """Headings at every one of `frames` that lies between two seen ones at most
    `max_gap` keys apart, interpolated on the unwrapped angle; the seen ones as they are."""
    order = [f for f in frames if f in seen]
    if len(order) < 2:
        return dict(seen)
    pos = {f: i for i, f in enumerate(frames)}
    unwrapped = np.degrees(np.unwrap(np.radians([seen[f] for f in order])))
    out = dict(seen)
    for i in range(len(order) - 1):
        (a, ha), (b, hb) = (order[i], unwrapped[i]), (order[i + 1], unwrapped[i + 1])
        if pos[b] - pos[a] - 1 > max_gap:
            continue
        for f in frames[pos[a] + 1:pos[b]]:
            u = (f - a) / (b - a)
            h = (ha + u * (hb - ha) + 180.0) % 360.0 - 180.0
            out[f] = round(float(h), 2)
    return out
